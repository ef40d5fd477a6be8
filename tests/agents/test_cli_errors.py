"""The command-line tools: a user error is one line on stderr and exit status 2; the traceback only with
--debug."""

from __future__ import annotations

import shutil
import subprocess
import sys

import pytest

from agents.evaluation import benchmark
from agents.evaluation.benchmark import find_agents
from agents.format import TRAINED_DIR
from agents.training import train
from usv_gym.cli import run_cli


@pytest.mark.parametrize(
    "main, argv, needle",
    [
        (benchmark.main, ["--out", "{tmp}/b", "--episodes", "0"], "--episodes must be >= 1"),
        (train.main, ["--resume", "{tmp}/nothing"], "no run.json"),
        (train.main, ["--algo", "ppo", "--env", "UnderactuatedUSV-ResidualMBC-v0", "--out", "{tmp}/t",
                      "--seed", "1000000000"], "training seeds"),
    ],
)  # fmt: skip
def test_user_errors_are_one_line_and_exit_2(tmp_path, capsys, main, argv, needle):
    """Bad arguments (a bad count, a missing run, an evaluation seed for training): one line naming the problem,
    status 2, no traceback; with --debug the exception propagates."""
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert run_cli(main, argv, prog="tool") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("tool: error: ") and needle in err and "Traceback" not in err
    with pytest.raises((SystemExit, ValueError)):
        run_cli(main, [*argv, "--debug"], prog="tool")


def test_a_corrupt_agent_from_the_command_line_is_one_line(tmp_path):
    """`usv-agent verify` on an agent with a truncated policy: exit 2 and one line naming the file."""
    agent = tmp_path / "a"
    shutil.copytree(find_agents(TRAINED_DIR)[0], agent)
    (agent / "policy.npz").write_bytes(b"PK")
    cmd = [sys.executable, "-m", "agents.training.sb3_files", "verify", str(agent)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode == 2
    lines = [ln for ln in out.stderr.splitlines() if ln.strip() and "Warning" not in ln and "warn" not in ln]
    assert len(lines) == 1 and "policy.npz" in lines[0] and "Traceback" not in out.stderr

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


# -- YAML files and --out: one line, the file and the line named; nothing slow --------------------------------
_LAUGHS = "".join(f"{c}: &{c} [{', '.join([f'*{p}' if p else 'lol'] * 9)}]\n"
                  for p, c in zip(["", *"abcdefgh"], "abcdefghi"))  # fmt: skip
YAML_CASES = {
    "syntax": ("name: x\nreference: [1, 2\nhorizon: 3\n", "line 3, column 8: invalid YAML"),
    "python-tag": ("name: x\nhorizon: !!python/object/apply:os.system ['echo pwned']\n", "line 2, column 10"),
    "billion-laughs": (_LAUGHS + "eta0: *i\n", "line 2, column 8: invalid YAML: alias *a is not allowed"),
    "merge-key": ("base: &b {horizon: 3}\nname: x\n<<: *b\n", "line 3, column 1: invalid YAML: merge keys"),
    "many-aliases": ("a: &a [x]\nb: [" + ", ".join(["*a"] * 101) + "]\n", "more than 100 aliases"),
    "undecodable": (b"name: \xff\xfe\n", "is not UTF-8 text (invalid start byte at byte 6)"),
}


def _tool_argv(tool: str, path, tmp_path):
    if tool == "benchmark --scenario":
        return benchmark.main, ["--out", str(tmp_path / "b"), "--agents", "--no-baselines", "--scenario", str(path)]
    if tool == "train --config":
        return train.main, ["--algo", "ppo", "--env", "UnderactuatedUSV-ResidualMBC-v0", "--out", str(tmp_path / "t"),
                            "--config", str(path)]  # fmt: skip
    from agents.lab import sweep

    return sweep.main, [str(path), "--out", str(tmp_path / "s"), "--no-ray"]


@pytest.mark.parametrize("case", YAML_CASES)
@pytest.mark.parametrize("tool", ["benchmark --scenario", "train --config", "sweep"])
def test_a_bad_yaml_file_is_one_line_naming_the_file_and_line(tmp_path, capsys, tool, case):
    """A YAML syntax error, a Python tag, nested aliases (the billion laughs: 9^9 strings from 300 bytes), a merge
    key or bytes that are not UTF-8, in a --scenario, --config or sweep file: exit 2 within a second, one line
    naming the file (and the line and column where the parser knows them); nothing was executed."""
    import time

    text, needle = YAML_CASES[case]
    path = tmp_path / "f.yml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    main, argv = _tool_argv(tool, path, tmp_path)
    t = time.perf_counter()
    assert run_cli(main, argv, prog="tool") == 2
    assert time.perf_counter() - t < 1.0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and str(path) in err and needle in err, err


def test_the_billion_laughs_is_refused_at_once_by_the_loader(tmp_path):
    """load_yaml refuses the first nested alias: no expansion is ever built (the same file under yaml.safe_load
    is a list of 9^8 references, and walking it is 387 million strings)."""
    import time

    from agents.envs.yaml_files import load_yaml

    path = tmp_path / "lol.yml"
    path.write_text(_LAUGHS + "eta0: *i\n")
    t = time.perf_counter()
    with pytest.raises(ValueError, match=r"lol.yml, line 2, column 8: invalid YAML: alias \*a is not allowed"):
        load_yaml(path)
    assert time.perf_counter() - t < 0.1


@pytest.mark.parametrize(
    "errno_, needle", [(28, "No space left on device"), (30, "Read-only file system"), (17, "File exists")]
)
def test_an_unwritable_out_is_one_line(tmp_path, capsys, monkeypatch, errno_, needle):
    """--out on a full disk, a read-only file system, or a path that is a file: exit 2, one line naming the path."""
    import os
    from pathlib import Path

    out = tmp_path / "out"

    def refuse(self, *args, **kwargs):
        raise OSError(errno_, os.strerror(errno_), str(self))

    if errno_ == 17:
        out.write_text("a file, not a directory")
    else:
        monkeypatch.setattr(Path, "mkdir", refuse)
    argv = ["--out", str(out), "--agents", "--no-baselines", "--scenario", "paper"]
    assert run_cli(benchmark.main, argv, prog="tool") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and needle in err and str(out) in err, err


@pytest.mark.parametrize("content", [b"\xff\xfe{", b"{not json", b"[1, 2]", b'{"paper": {"no": 1}}'])
def test_an_undecodable_or_malformed_feasibility_file_is_one_line(tmp_path, capsys, content):
    """--feasibility with bytes that are not UTF-8, not JSON, or JSON of another shape: exit 2, one line naming
    the file (they were a raw UnicodeDecodeError, a JSON message without the file, or an AttributeError)."""
    feas = tmp_path / "feasibility.json"
    feas.write_bytes(content)
    out = tmp_path / "b"
    argv = [
        "--out",
        str(out),
        "--agents",
        "--baselines",
        "mbc",
        "--scenario",
        "paper",
        "--episodes",
        "1",
        "--max-steps",
        "3",
        "--no-progress",
        "--feasibility",
        str(feas),
    ]
    assert run_cli(benchmark.main, argv, prog="tool") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and f"--feasibility {feas}: not a feasibility.json" in err


@pytest.mark.parametrize("entry", ["train", "benchmark", "sweep", "agent", "enjoy", "dataset"])
def test_help_imports_neither_torch_nor_stable_baselines3(entry):
    """``usv-<entry> --help`` prints the command's help and exits 0 having imported neither torch,
    Stable-Baselines3 nor Ray (their import was 6-8 s of every ``--help``)."""
    code = (
        "import sys; sys.argv = ['x', '--help']\n"
        f"import agents.cli\ntry:\n    agents.cli.{entry}()\nexcept SystemExit as e:\n    code = e.code\n"
        "heavy = sorted(m for m in ('torch', 'stable_baselines3', 'ray') if m in sys.modules)\n"
        "print('HEAVY', heavy, 'EXIT', code)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "usage:" in out.stdout and out.stdout.strip().endswith("HEAVY [] EXIT 0"), out.stdout[-500:]

"""``usv-enjoy``: a shipped agent or a controller on a scenario, one line per episode and a summary, the
numbers of ``evaluate``; ``--video`` writes an mp4 of the first episode; user errors are one line."""

from __future__ import annotations

import sys

import pytest

from agents.evaluation import enjoy
from agents.evaluation.evaluate import evaluate
from usv_gym.cli import run_cli

SEED = 10**9


def _run(capsys, argv):
    code = run_cli(enjoy.main, argv, prog="usv-enjoy")
    out = capsys.readouterr()
    return code, out.out, out.err


def test_a_controller_prints_the_rows_of_evaluate(capsys):
    code, out, err = _run(capsys, ["mbc", "--scenario", "paper-noisy", "--episodes", "2", "--max-steps", "50"])
    assert code == 0, err
    rows = evaluate("mbc", "paper-noisy", seeds=[SEED, SEED + 1], max_steps=50, t_steady=0.0)
    lines = out.splitlines()
    assert lines[0] == "MBC on paper-noisy:"
    assert lines[1:3] == [enjoy.format_row(k, r) for k, r in enumerate(rows)]
    assert lines[3].startswith("summary: 2 episode(s), mean cost ") and "/2 violated, mean return " in lines[3]
    assert "steps 50" in lines[1] and "Warning" not in err


def test_a_shipped_agent_runs_on_the_scenario_it_was_trained_on(capsys):
    code, out, err = _run(capsys, ["lagppo-residual-mbc-paper", "--episodes", "1", "--max-steps", "50", "--seed", "7"])
    assert code == 0, err
    assert out.startswith("lagppo-residual-mbc-paper on paper:\nepisode 0  seed 7  steps 50  cost ")
    assert "summary: 1 episode(s)" in out


def test_video_writes_an_mp4_of_the_first_episode(capsys, tmp_path):
    pytest.importorskip("moviepy")
    video = tmp_path / "videos" / "mbc.mp4"
    code, out, err = _run(capsys, ["mbc", "--episodes", "1", "--max-steps", "20", "--video", str(video)])
    assert code == 0, err
    data = video.read_bytes()
    assert data[4:8] == b"ftyp" and len(data) > 1000  # an mp4 container with frames in it
    assert f"video of episode 0 (seed {SEED}): {video}" in out
    assert [p.name for p in video.parent.iterdir()] == ["mbc.mp4"]  # no temporary folder left behind


def test_video_without_moviepy_is_one_line_naming_the_extra(capsys, monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "moviepy", None)  # import moviepy raises ImportError
    code, out, err = _run(capsys, ["mbc", "--max-steps", "5", "--video", str(tmp_path / "v.mp4")])
    assert code == 2 and out == ""  # refused before any episode ran
    assert err.count("\n") == 1 and "pip install 'usv-gym[video]'" in err and "Traceback" not in err


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["mbc", "--scenario", "no-such-sea"], "unknown scenario 'no-such-sea'"),
        (["no-such-agent"], "policy = 'no-such-agent' is invalid"),
        (["mbc", "--episodes", "0"], "--episodes must be >= 1"),
        (["mbc", "--max-steps", "5", "--video", "v.gif"], "give a file name ending in .mp4"),
    ],
)
def test_user_errors_are_one_line(capsys, monkeypatch, tmp_path, argv, needle):
    monkeypatch.chdir(tmp_path)
    code, _, err = _run(capsys, argv)
    assert code == 2 and err.count("\n") == 1 and err.startswith("usv-enjoy: error: ") and needle in err, err

"""The leaderboards: classes, the selection on the training scenarios only, the cells' statistics,
and the committed pages in step with the committed results."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from agents.evaluation import leaderboard as lb
from agents.evaluation import stats

ROOT = Path(__file__).resolve().parents[2]
BOARD = lb.Board("toy", 1, "a toy board", ("task-a", "task-b"), ("task-a",))


@pytest.mark.parametrize(
    ("kind", "algo", "controller", "label"),
    [
        ("sb3", "sac", None, "SAC from scratch"),
        ("sb3", "ppo", "mbc", "PPO residual on MBC"),
        ("lagppo", "ppo", None, "Lagrangian PPO from scratch"),
        ("lagppo", "ppo", "agent", "Lagrangian PPO residual on the distilled MPC"),
        ("dagger", "ppo", None, "distilled MPC (DAgger)"),
    ],
)
def test_policy_class(kind, algo, controller, label):
    assert lb.policy_class(kind, algo, controller) == label


def test_scale_of_the_training_distributions():
    assert [lb.scale_of(d) for d in ("lab", "lab-ship", "paper-wide", "paper-wide-full", "degraded")] == [
        "lab",
        "lab",
        "paper",
        "paper",
        "paper",
    ]


def _write_family(
    root: Path, name: str, costs: dict[str, np.ndarray], *, algo="sac", controller=None, dist="toy"
) -> dict:
    """A collected sweep's files for one family: costs[task][train_seed, episode]."""
    for task, x in costs.items():
        for i, row in enumerate(x):
            seed = 1000 * (i + 1)
            run = root / "runs" / name / f"seed-{seed}"
            run.mkdir(parents=True, exist_ok=True)
            (run / "meta.json").write_text(
                json.dumps({"algo": algo, "controller": controller, "training_distribution": dist})
            )
            (run / "DONE").write_text(json.dumps({"wall_time_s": 3600.0}))
            ev = root / "eval" / name / f"seed-{seed}"
            ev.mkdir(parents=True, exist_ok=True)
            with open(ev / f"{task}.csv", "w", newline="") as fh:
                w = csv.DictWriter(fh, ["seed", "episode_cost", "violated", "steps", "wall_time_s"])
                w.writeheader()
                for j, c in enumerate(row):
                    w.writerow(
                        {"seed": 10**9 + j, "episode_cost": c, "violated": c > 0, "steps": 4000, "wall_time_s": 4.0}
                    )
    return {"name": name, "kind": "sb3", "algo": algo, "timesteps": 300000}


def test_the_class_row_is_picked_on_the_selection_tasks_only(tmp_path, monkeypatch):
    """Two SAC families: ``a`` is best on the scored-only task B but worse on the selection task A;
    the row shows ``b``, and its cells are the IQM with a bootstrap interval that contains it."""
    sweep = tmp_path / "sweep-x"
    rng = np.random.default_rng(0)
    fa = _write_family(sweep, "a", {"task-a": rng.uniform(100, 200, (3, 4)), "task-b": np.zeros((3, 4))})
    fb = _write_family(sweep, "b", {"task-a": rng.uniform(0, 50, (3, 4)), "task-b": np.full((3, 4), 900.0)})
    (sweep / "sweep.json").write_text(json.dumps({"families": [fa, fb]}))
    monkeypatch.setattr(lb, "SWEEPS", ("sweep-x",))
    fams = lb.load_episodes(tmp_path)
    monkeypatch.setitem(lb.BOARDS, "toy", BOARD)
    for f in fams.values():
        f.scale = "toy"
    rows = lb.build(BOARD, fams)
    assert [(r.label, r.family, r.candidates) for r in rows] == [("SAC from scratch", "b", ["b", "a"])]
    cell = rows[0].cells["task-b"]
    assert (
        cell["iqm_cost"] == 900.0 and cell["violation_rate"] == 1.0 and (cell["n_seeds"], cell["n_episodes"]) == (3, 4)
    )
    a = rows[0].cells["task-a"]
    x = np.array(
        [
            [float(r["episode_cost"]) for r in csv.DictReader(open(p))]
            for p in sorted((sweep / "eval" / "b").glob("seed-*/task-a.csv"))
        ]
    )
    assert a["iqm_cost"] == pytest.approx(stats.iqm(x.ravel()))
    assert a["ci_cost"][0] <= a["iqm_cost"] <= a["ci_cost"][1]
    assert rows[0].step_ms == pytest.approx(1.0)  # 4 s over 4000 steps
    assert rows[0].budget == "300k steps, 1.0 h x 3 seeds"


def test_a_family_without_a_complete_selection_grid_is_not_ranked(tmp_path, monkeypatch):
    sweep = tmp_path / "sweep-x"
    fa = _write_family(sweep, "a", {"task-b": np.zeros((2, 3))})  # never evaluated on the selection task
    (sweep / "sweep.json").write_text(json.dumps({"families": [fa]}))
    monkeypatch.setattr(lb, "SWEEPS", ("sweep-x",))
    fams = lb.load_episodes(tmp_path)
    for f in fams.values():
        f.scale = "toy"
    assert lb.build(BOARD, fams) == []


def test_filtered_rows_sit_beside_their_unfiltered_ones(tmp_path, monkeypatch):
    """Benchmark cells of MBC, MBC through the filter and a shipped agent through the filter: the
    filtered rows carry the intervention rate (the mean over episodes), the agent gets a row of its
    own, and the headline says on how many of the tasks the honest MPC holds the filter holds."""
    run = tmp_path / "lb-run"
    run.mkdir()

    def rows(cost, share=None):
        return [{"seed": 10**9 + j, "episode_cost": cost, "violated": cost > 0, "steps": 4000, "wall_time_s": 8.0,
                 **({} if share is None else {"intervention_rate": share[j]})} for j in range(4)]  # fmt: skip

    cells = [("MBC", rows(300.0)), ("MBC + filter", rows(0.0, [0.01, 0.02, 0.03, 0.02])),
             ("NMPC-RT", rows(0.0)), ("student + filter", rows(12.0, [0.1] * 4))]  # fmt: skip
    (run / "cells.jsonl").write_text(
        "\n".join(json.dumps({"policy": p, "scenario": "task-a", "rows": r}) for p, r in cells) + "\n"
    )
    monkeypatch.setattr(lb, "CONTROLLER_RUNS", ("lb-run",))
    monkeypatch.setattr(lb, "SWEEPS", ())
    built = lb.build(BOARD, lb.load_episodes(tmp_path))
    assert [r.label for r in built] == ["MBC", "MBC + safety filter", "NMPC, real-time (honest)",
                                        "student (shipped) + safety filter"]  # fmt: skip
    assert built[1].cells["task-a"]["intervention_rate"] == pytest.approx(0.02)
    assert np.isnan(built[0].cells["task-a"]["intervention_rate"])
    text = " ".join(lb._headline(BOARD, built, {"task-a": "feasible"}))
    assert "Through the safety filter, the violation rate stays at or below 0.05" in text
    assert "MBC on 1 of 1 (task-a), changing 2.0-2.0 %" in text and "student on 0 of 1, changing 10.0-10.0 %" in text


def test_headline_says_when_no_learned_class_beats_the_scaled_controller():
    scaled = lb.Row(
        "MBC x 0.8",
        "MBC x0.8",
        False,
        False,
        "",
        {"task-a": {"iqm_cost": 10.0, "ci_cost": [10.0, 10.0], "violation_rate": 1.0, "n_seeds": 1, "n_episodes": 5}},
        0.1,
        ["MBC x0.8"],
    )
    learned = lb.Row(
        "SAC from scratch",
        "s",
        False,
        True,
        "",
        {"task-a": {"iqm_cost": 5.0, "ci_cost": [2.0, 30.0], "violation_rate": 1.0, "n_seeds": 5, "n_episodes": 5}},
        0.1,
        ["s"],
    )
    text = " ".join(lb._headline(BOARD, [scaled, learned], {"task-a": "feasible"}))
    assert "No learned class beats the scaled controller" in text  # its interval reaches above 10
    learned.cells["task-a"]["ci_cost"] = [2.0, 8.0]
    text = " ".join(lb._headline(BOARD, [scaled, learned], {"task-a": "feasible"}))
    assert "on 1 of the 1 tasks" in text and "task-a (SAC from scratch 5 against 10)" in text
    # a task certified infeasible is not a win, whatever the cells say
    assert "No learned class beats" in " ".join(lb._headline(BOARD, [scaled, learned], {"task-a": "infeasible"}))


def test_committed_pages_match_the_committed_results():
    """README's tables, docs/leaderboard.md and results/leaderboard/ are what the generator makes of
    results/ (regenerate: python -m agents.evaluation.leaderboard --readme README.md --docs docs)."""
    assert lb.main(["--check", "--readme", str(ROOT / "README.md"), "--docs", str(ROOT / "docs")]) == 0

"""Evaluation metrics and the benchmark CLI end to end on the tiny suite."""

from __future__ import annotations

import csv
import importlib.util
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from agents.evaluation.benchmark import main, summarise, target_check
from agents.evaluation.evaluate import EpisodeRecord, baseline_policy, episode_metrics, evaluate
from baselines import MBC
from baselines.rollout import rollout


def test_episode_metrics_match_the_rollout_recorder():
    """Cost, first violation, steady RMS, effort and min margin agree with baselines.rollout on the same episode."""
    steps = 1000  # 20 s of paper-mismatch: MBC violates at ~21.5 s, so use paper-saturated (0.56 s)
    rows = evaluate(baseline_policy("mbc"), "paper-saturated", [1_000_000_000], max_steps=steps, t_steady=10.0)
    tr = rollout(MBC, "paper-saturated", seed=1_000_000_000, max_steps=steps)
    s = tr.summary(t_steady=10.0)
    r = rows[0]
    assert r["steps"] == steps and r["episode_cost"] == float(tr.violation.sum())
    assert r["violated"] and r["first_violation_s"] == pytest.approx(s["first_violation_s"])
    assert r["effort"] == pytest.approx(s["effort"], rel=1e-12)
    assert r["min_margin"] == pytest.approx(min(s["min_margin"]))
    # rollout's RMS is over states at t_k > 10, ours over reports at t_k+1 > 10: one sample apart
    assert r["rms_e1"] == pytest.approx(s["steady_rms_error"][0], rel=2e-2)


def test_metrics_of_a_hand_made_episode():
    """episode_metrics on a 4-step record: cost sum, first violation time, effort, NaN RMS before steady state."""
    rec = EpisodeRecord.empty()
    for k, (viol, tau) in enumerate([(False, (1.0, 0.0)), (True, (0.0, 2.0)), (True, (1.0, 1.0)), (False, (0.0, 0.0))]):
        rec.add({"t": 0.1 * (k + 1), "error": np.full(3, 0.1), "margin": np.array([0.5, -0.2 if viol else 0.3, 0.9]),
                 "violation": viol, "cost": float(viol), "tau": np.array(tau), "reward_tracking": -1.0,
                 "reward_effort": 0.0, "reward_violation": -10.0 * viol, "fault": None})  # fmt: skip
    m = episode_metrics(rec, dt=0.1, t_steady=30.0)
    assert m["episode_cost"] == 2 and m["violated"] and m["first_violation_s"] == pytest.approx(0.2)
    assert m["effort"] == pytest.approx(0.1 * (1 + 4 + 2)) and m["min_margin"] == pytest.approx(-0.2)
    assert math.isnan(m["rms_e1"]) and m["env_return"] == pytest.approx(-24.0)


def test_target_check_reports_met_and_not_met():
    """The target needs -20 % cost and no higher violation rate; a base at 0 cost needs the agent at 0."""
    rows = []
    for pol, scen, cost in (("MBC", "paper-noisy", 100), ("R", "paper-noisy", 70), ("MBC", "paper-2x", 0),
                            ("R", "paper-2x", 5), ("MBC", "paper-4x", 100), ("R", "paper-4x", 90)):  # fmt: skip
        rows.append({"policy": pol, "scenario": scen, "seed": 0, "violated": cost > 0, "fault": "",
                     "episode_cost": cost, **{k: 0.0 for k in ("first_violation_s", "rms_e1", "rms_e2", "rms_e3",
                                                               "effort", "min_margin", "env_return")}})  # fmt: skip
    t = {x["scenario"]: x for x in target_check(summarise(rows), {"R": "MBC"})}
    assert t["paper-noisy"]["met"] and t["paper-noisy"]["reduction"] == pytest.approx(0.3)
    assert not t["paper-2x"]["met"] and not t["paper-4x"]["met"]


def test_benchmark_cli_runs_end_to_end_on_the_tiny_suite(tmp_path, tiny_agent):
    """MBC, ANNC, both MPCs and a trained agent on the tiny suite, 1 episode of 40 steps: CSV, JSON,
    Markdown (scenarios labelled with their feasibility verdicts, the oracle marked privileged, the MPCs'
    solve times) and plots."""
    out = tmp_path / "bench"
    feas = tmp_path / "feasibility.json"
    feas.write_text(json.dumps({"paper": {"verdict": "feasible"}, "paper-noisy": {"verdict": "unclear"}}))
    assert main(["--out", str(out), "--suite", "tiny", "--episodes", "1", "--max-steps", "40", "--t-steady", "0.4",
                 "--agents", str(tiny_agent), "--no-progress", "--feasibility", str(feas)]) == 0  # fmt: skip
    for f in (
        "episodes.csv",
        "episodes.json",
        "summary.json",
        "results.md",
        "cost_violation.png",
        "learning_curves.png",
    ):
        assert (out / f).exists() and (out / f).stat().st_size > 0, f
    with open(out / "episodes.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {(r["policy"], r["scenario"]) for r in rows} == {
        (p, s) for p in ("MBC", "ANNC", "NMPC", "NMPC-oracle", "ppo-tiny") for s in ("paper", "paper-noisy")
    }
    assert all(r["steps"] == "40" and int(r["seed"]) >= 1_000_000_000 for r in rows)
    for r in rows:  # solve times for the optimisation-based policies only
        assert (float(r["solve_median_s"]) > 0) == r["policy"].startswith("NMPC"), r
    summary = json.loads((out / "summary.json").read_text())
    assert {t["scenario"] for t in summary["targets"]} == {"paper-noisy"}
    md = (out / "results.md").read_text()
    assert "| paper (feasible) | MBC |" in md and "| paper-noisy (unclear) | NMPC-oracle † |" in md
    assert "Residual target" in md and "ppo-tiny" in md


@pytest.mark.skipif(importlib.util.find_spec("ray") is not None, reason="ray is installed")
def test_ray_flag_without_ray_says_how_to_install_it(tmp_path):
    """--ray without Ray installed exits with a message naming the extra to install."""
    with pytest.raises(SystemExit, match=r"pip install 'usv-gym\[ray\]'"):
        main(["--out", str(tmp_path), "--suite", "tiny", "--episodes", "1", "--max-steps", "5", "--ray",
              "--agents", "--no-progress"])  # fmt: skip


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="the ray extra is not installed")
def test_ray_backend_gives_the_local_results(tmp_path):
    """--ray (a local Ray instance) runs the same cells as the local loop: identical per-episode results."""

    def episodes(out, *extra):
        # In a child process: Ray's workers and threads must leave nothing in this test session
        # (a background thread's warning would land in a later test's warning capture).
        args = ["--out", str(out), "--suite", "tiny", "--episodes", "1", "--max-steps", "40", "--agents",
                "--no-progress", *extra]  # fmt: skip
        subprocess.run([sys.executable, "-m", "agents.evaluation.benchmark", *args], check=True, capture_output=True)
        rows = json.loads((out / "episodes.json").read_text())
        for r in rows:  # wall times, never equal twice
            for k in ("wall_time_s", "solve_median_s", "solve_p95_s", "solve_max_s", "real_time_factor"):
                r.pop(k)
        return sorted(rows, key=lambda r: (r["policy"], r["scenario"], r["seed"]))

    local = episodes(tmp_path / "local")
    remote = episodes(tmp_path / "ray", "--ray")
    assert len(local) == len(remote) > 0
    for a, b in zip(local, remote):
        assert a.keys() == b.keys()
        for k in a:
            same = a[k] == b[k] or (isinstance(a[k], float) and math.isnan(a[k]) and math.isnan(b[k]))
            assert same, (a["policy"], a["scenario"], k)


def test_an_episode_does_not_depend_on_the_rest_of_the_batch(tiny_agent):
    """Seed k evaluated alone or inside a batch of seeds gives the same episode (trained agents infer row by row)."""
    from agents.evaluation.evaluate import trained_policy

    spec = trained_policy(tiny_agent)
    batch = evaluate(spec, "paper-noisy", [1_000_000_000, 1_000_000_001, 1_000_000_002], max_steps=60)
    alone = evaluate(spec, "paper-noisy", [1_000_000_001], max_steps=60)
    keys = ("episode_cost", "effort", "min_margin", "env_return")
    assert {k: batch[1][k] for k in keys} == {k: alone[0][k] for k in keys}


def test_benchmark_writes_cells_as_it_goes_resumes_and_skips_a_broken_agent(tmp_path, tiny_agent, capsys):
    """A corrupt agent is skipped with one line naming its file while the others run; each finished cell is in
    cells.jsonl; after a crash (cells.jsonl cut to two cells and half a line) --resume keeps those cells as they
    were and runs only the rest; without --resume an existing run is not overwritten."""
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(tiny_agent, broken)
    (broken / "policy.npz").write_bytes((broken / "policy.npz").read_bytes()[:50])
    out = tmp_path / "bench"
    args = ["--out", str(out), "--suite", "tiny", "--episodes", "1", "--max-steps", "20", "--t-steady", "0.2",
            "--baselines", "mbc", "annc", "--agents", str(tiny_agent), str(broken), "--no-progress"]  # fmt: skip
    assert main(args) == 0
    err = capsys.readouterr().err
    assert f"skipping agent {broken}" in err and "policy.npz" in err
    lines = (out / "cells.jsonl").read_text().splitlines()
    assert len(lines) == 1 + 6  # settings, then 3 policies x 2 scenarios
    kept = [json.loads(x) for x in lines[1:3]]
    (out / "cells.jsonl").write_text("\n".join(lines[:3]) + "\n" + lines[3][:25])
    with pytest.raises(SystemExit, match="--resume"):
        main(args)
    assert main([*args, "--resume"]) == 0
    rows = json.loads((out / "episodes.json").read_text())
    assert len(rows) == 6
    for cell in kept:  # the kept cells are the recorded ones, not recomputed (wall times equal)
        got = [r for r in rows if (r["policy"], r["scenario"]) == (cell["policy"], cell["scenario"])]
        assert [r["wall_time_s"] for r in got] == [r["wall_time_s"] for r in cell["rows"]]
    with pytest.raises(SystemExit, match="other settings"):
        main([*args[:-1], "--max-steps", "21", "--no-progress", "--resume"])


@pytest.mark.parametrize("controller", ["mbc", "annc"])
def test_fused_baseline_evaluation_equals_dummy_vec_env(controller):
    """A baseline evaluated through the fused closed loop (native vector env, one batch per
    distinct scenario) gives every metric of the DummyVecEnv-of-single-envs path exactly."""
    scens = ["paper", "paper-noisy", "cybership-lab", "paper", "paper-saturated"]
    spec = baseline_policy(controller)
    fused = evaluate(spec, scens, range(100, 105), max_steps=200, fused=True)
    dummy = evaluate(spec, scens, range(100, 105), max_steps=200, fused=False)
    for a, b in zip(fused, dummy, strict=True):
        assert a.keys() == b.keys()
        for k in a:
            if k != "wall_time_s":
                same_nan = isinstance(b[k], float) and math.isnan(b[k]) and math.isnan(a[k])
                assert a[k] == b[k] or same_nan, (k, a[k], b[k])
    assert any(r["violated"] for r in dummy) and not all(r["violated"] for r in dummy)  # both outcomes covered


def test_resume_reruns_a_cell_whose_scenario_or_agent_changed_and_never_reports_the_old_one(tmp_path, capsys):
    """Cells are keyed by content: between two runs a scenario file keeps its name but gets another disturbance,
    and an agent directory is replaced by another agent; --resume re-runs exactly the cells they touch (one line
    each saying why), keeps the untouched one as recorded, and neither episodes.json nor cells.jsonl holds a
    stale cell."""
    import shutil

    from agents.format import TRAINED_DIR

    from .conftest import rewrite_agent

    agent = tmp_path / "agent-x"
    shutil.copytree(TRAINED_DIR / "ppo-residual-mbc-lab", agent)
    rewrite_agent(agent, meta={"name": "agent-x"})
    scen_a, scen_b = tmp_path / "a.yml", tmp_path / "b.yml"
    scen_a.write_text("name: mine-a\nbase: paper\nhorizon: 5.0\n")
    scen_b.write_text("name: mine-b\nbase: paper-calm\nhorizon: 5.0\n")
    out = tmp_path / "bench"
    args = ["--out", str(out), "--episodes", "1", "--max-steps", "20", "--t-steady", "0.2", "--baselines", "mbc",
            "--agents", str(agent), "--scenario", str(scen_a), "--scenario", str(scen_b), "--no-progress"]  # fmt: skip
    assert main(args) == 0
    first = {(r["policy"], r["scenario"]): r for r in json.loads((out / "episodes.json").read_text())}
    assert set(first) == {(p, s) for p in ("MBC", "agent-x") for s in ("mine-a", "mine-b")}
    capsys.readouterr()

    scen_a.write_text("name: mine-a\nbase: paper\nhorizon: 5.0\ndisturbance: {type: ConstantDisturbance, "
                      "force: [3.0, 2.0, 1.0]}\n")  # fmt: skip
    shutil.rmtree(agent)
    shutil.copytree(TRAINED_DIR / "lagppo-residual-mbc-lab", agent)  # another agent under the same name
    rewrite_agent(agent, meta={"name": "agent-x"})
    assert main([*args, "--resume"]) == 0
    err = capsys.readouterr().err
    reran = sorted(ln for ln in err.splitlines() if ln.startswith("--resume: cell"))
    assert reran == [
        "--resume: cell (MBC, mine-a) runs again: scenario 'mine-a' has another definition",
        "--resume: cell (agent-x, mine-a) runs again: policy 'agent-x' changed (agent manifest or definition); "
        "scenario 'mine-a' has another definition",
        "--resume: cell (agent-x, mine-b) runs again: policy 'agent-x' changed (agent manifest or definition)",
    ], err
    assert "--resume: 1 finished cell(s)" in err
    second = {(r["policy"], r["scenario"]): r for r in json.loads((out / "episodes.json").read_text())}
    assert len(json.loads((out / "episodes.json").read_text())) == 4
    assert second[("MBC", "mine-b")] == first[("MBC", "mine-b")]  # kept as recorded, wall time included
    for key in [("MBC", "mine-a"), ("agent-x", "mine-a"), ("agent-x", "mine-b")]:
        assert second[key]["env_return"] != first[key]["env_return"], key  # the new definition ran
    cells = [json.loads(x) for x in (out / "cells.jsonl").read_text().splitlines()[1:]]
    assert sorted((c["policy"], c["scenario"]) for c in cells) == sorted(second)  # one line per cell, none stale

"""Sweeps (agents.lab.sweep): the plan, resume-skip of finished runs, resume of a half-finished run from
its checkpoint, evaluation cells and aggregation, and the same on a local Ray instance."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys

import pytest
import yaml

from agents.lab import sweep as sw

from .conftest import MBC_ID, TINY_PPO, write_config


def _spec(tmp_path, *, timesteps=128, seeds=(11, 12)):
    cfg = write_config(tmp_path, TINY_PPO, "ppo.yml")
    raw = {
        "name": "tiny",
        "seeds": list(seeds),
        "families": [{"name": "ppo-tiny", "kind": "sb3", "algo": "ppo", "env": MBC_ID, "config": str(cfg),
                      "timesteps": timesteps}],
        "evaluation": {"scenarios": ["paper"], "episodes": 2, "baselines": ["mbc"], "max_steps": 30},
    }  # fmt: skip
    return raw


def test_parse_rejects_bad_entries(tmp_path):
    # bad families, seeds and evaluation settings raise ValueError naming the field
    raw = _spec(tmp_path)
    with pytest.raises(ValueError, match="kind"):
        sw.parse_sweep({**raw, "families": [{**raw["families"][0], "kind": "magic"}]})
    with pytest.raises(ValueError, match="training seeds"):
        sw.parse_sweep({**raw, "seeds": [2_000_000_000]})
    with pytest.raises(ValueError, match="distinct"):
        sw.parse_sweep({**raw, "seeds": [1, 1]})
    with pytest.raises(ValueError, match="episodes"):
        sw.parse_sweep({**raw, "evaluation": {**raw["evaluation"], "episodes": 0}})
    with pytest.raises(ValueError, match="unknown keys"):
        sw.parse_sweep({**raw, "colour": "red"})


def test_plan_is_family_major(tmp_path):
    # every seed of the first family is scheduled before the second family's
    raw = _spec(tmp_path, seeds=(1, 2, 3))
    raw["families"].append({**raw["families"][0], "name": "b"})
    tasks = sw.plan(sw.parse_sweep(raw), tmp_path / "o")
    assert [t.key for t in tasks] == [f"{f}/seed-{s}" for f in ("ppo-tiny", "b") for s in (1, 2, 3)]


def test_sweep_trains_evaluates_aggregates_and_skips_finished_runs(tmp_path):
    # first pass: both runs trained and marked DONE, baseline + 2 runs evaluated, aggregate written;
    # second pass: nothing retrained (runs skipped, models untouched) and no cell re-evaluated
    spec = sw.parse_sweep(_spec(tmp_path))
    out = tmp_path / "sweep"
    lines: list[str] = []
    s1 = sw.run_sweep(spec, out, use_ray=False, report=lines.append)
    assert sorted(r["status"] for r in s1["trained"]) == ["trained", "trained"]
    # a finished run is evaluated (with the baseline on its scenarios) before the next run trains
    order = [" ".join(x.split()[:2]) for x in lines]
    assert order == ["trained ppo-tiny/seed-11", "evaluated MBC/-/paper", "evaluated ppo-tiny/11/paper",
                     "trained ppo-tiny/seed-12", "evaluated ppo-tiny/12/paper"]  # fmt: skip
    assert len(s1["evaluated"]) == 3
    agg = json.loads((out / "aggregate.json").read_text())
    cell = agg["families"]["ppo-tiny"]["paper"]
    assert cell["n_seeds"] == 2 and cell["n_episodes"] == 2
    assert agg["families"]["MBC"]["paper"]["n_seeds"] == 1
    assert set(agg["sweep"]["wall_times_s"]["ppo-tiny"]) == {"11", "12"}
    done = json.loads((out / "runs" / "ppo-tiny" / "seed-11" / sw.DONE_FILE).read_text())
    assert done["num_timesteps"] == 128 and done["cpu_time_s"] > 0 and not done["resumed"]
    model = out / "runs" / "ppo-tiny" / "seed-11" / "policy.npz"
    mtime = model.stat().st_mtime_ns
    s2 = sw.run_sweep(spec, out, use_ray=False, report=lambda _: None)
    assert [r["status"] for r in s2["trained"]] == ["skipped", "skipped"]
    assert s2["evaluated"] == []
    assert model.stat().st_mtime_ns == mtime
    # collect: the small artefacts of both runs, no checkpoints or TensorBoard logs
    dest = tmp_path / "shipped"
    assert sw.main([str(tmp_path / "none.yml"), "--out", str(out), "--collect", str(dest)]) == 0
    got = {p.relative_to(dest).as_posix() for p in dest.rglob("*") if p.is_file()}
    assert {
        "runs/ppo-tiny/seed-11/policy.npz",
        "runs/ppo-tiny/seed-11/manifest.json",
        "runs/ppo-tiny/seed-12/vecnormalize.npz",
        "runs/ppo-tiny/seed-11/DONE",
        "runs/ppo-tiny/seed-11/monitor/0.monitor.csv",
        "eval/MBC/baseline/paper.csv",
        "aggregate.json",
    } <= got
    assert not any("checkpoints" in g or "/tb/" in g for g in got)


def test_half_finished_run_resumes_from_its_checkpoint(tmp_path):
    # a run stopped at 128 of 256 steps (no DONE) continues from its 128-step checkpoint: two
    # training sessions, the second starting at 128, ending at 256; a run with no checkpoint restarts
    out = tmp_path / "sweep"
    short = sw.parse_sweep(_spec(tmp_path, timesteps=128, seeds=(21,)))
    sw.run_sweep(short, out, use_ray=False, evaluate=False, report=lambda _: None)
    run = out / "runs" / "ppo-tiny" / "seed-21"
    (run / sw.DONE_FILE).unlink()
    assert (run / "checkpoints" / "model_128_steps.zip").exists()
    full = sw.parse_sweep(_spec(tmp_path, timesteps=256, seeds=(21,)))
    s = sw.run_sweep(full, out, use_ray=False, evaluate=False, report=lambda _: None)
    assert [r["status"] for r in s["trained"]] == ["resumed"]
    sessions = json.loads((run / "run.json").read_text())["sessions"]
    assert [x["from_timesteps"] for x in sessions] == [0, 128]
    assert json.loads((run / "meta.json").read_text())["num_timesteps"] == 256
    # started but never checkpointed: thrown away and trained afresh
    (run / sw.DONE_FILE).unlink()
    import shutil

    shutil.rmtree(run / "checkpoints")
    s = sw.run_sweep(full, out, use_ray=False, evaluate=False, report=lambda _: None)
    assert [r["status"] for r in s["trained"]] == ["trained"]
    assert [x["from_timesteps"] for x in json.loads((run / "run.json").read_text())["sessions"]] == [0]


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="the ray extra is not installed")
def test_cli_on_local_ray_then_rerun_skips(tmp_path):
    # the one-command CLI on a local Ray instance (in a child process: Ray's threads stay out of
    # this test session): runs marked DONE and aggregated; a second invocation trains nothing
    raw = _spec(tmp_path, seeds=(31,))
    path = tmp_path / "sweep.yml"
    path.write_text(yaml.safe_dump(raw))
    out = tmp_path / "o"
    cmd = [sys.executable, "-m", "agents.lab.sweep", str(path), "--out", str(out), "--workers", "1"]
    first = subprocess.run(cmd, capture_output=True, text=True)
    assert first.returncode == 0, first.stderr[-3000:]
    assert "trained   ppo-tiny/seed-31" in first.stdout
    assert (out / "runs" / "ppo-tiny" / "seed-31" / sw.DONE_FILE).exists()
    assert json.loads((out / "aggregate.json").read_text())["families"]["ppo-tiny"]["paper"]["n_seeds"] == 1
    second = subprocess.run(cmd, capture_output=True, text=True)
    assert second.returncode == 0, second.stderr[-3000:]
    assert "skipped   ppo-tiny/seed-31" in second.stdout and "evaluated" not in second.stdout


def _fake_sweep(out, costs, done_seeds=None):
    """A sweep directory as the driver leaves it: sweep.json with the seeds, a finished run per seed
    (its agent files stand-ins), an evaluation CSV per seed and scenario with the given costs."""
    seeds = sorted(costs)
    out.mkdir(parents=True)
    (out / "sweep.json").write_text(json.dumps({"seeds": seeds}))
    for s in seeds if done_seeds is None else done_seeds:
        run = out / "runs" / "fam" / f"seed-{s}"
        (run / "monitor").mkdir(parents=True)
        for name in ("manifest.json", "policy.npz", "vecnormalize.npz", "reference_actions.npz", "meta.json",
                     "progress.csv", "monitor/0.monitor.csv", "DONE", "run.json"):  # fmt: skip
            (run / name).write_text(f"{name} of seed {s}")
    for s, by_scenario in costs.items():
        for scen, episode_costs in by_scenario.items():
            f = out / "eval" / "fam" / f"seed-{s}" / f"{scen}.csv"
            f.parent.mkdir(parents=True, exist_ok=True)
            rows = ["family,train_seed,scenario,seed,episode_cost,violated"]
            rows += [f"fam,{s},{scen},{1_000_000_000 + k},{c},{int(c > 0)}" for k, c in enumerate(episode_costs)]
            f.write_text("\n".join(rows) + "\n")


def test_ship_copies_the_median_seed_with_its_record(tmp_path):
    # mean cost over every episode of every scenario: seed 1 -> 10, 2 -> 2.5, 3 -> 6, 4 -> 100, 5 -> 4;
    # sorted 2.5 (2), 4 (5), 6 (3), 10 (1), 100 (4): the median is seed 3.  Only the agent's files go
    # (not DONE / run.json), a stale copy is replaced, and shipped.json names the pick and the means.
    costs = {1: {"a": [10, 10], "b": [10]}, 2: {"a": [0, 5], "b": [5, 0]}, 3: {"a": [6, 6], "b": [6]},
             4: {"a": [100], "b": [100]}, 5: {"a": [4, 4], "b": [4, 4]}}  # fmt: skip
    out, dest = tmp_path / "o", tmp_path / "trained"
    _fake_sweep(out, costs)
    (dest / "fam").mkdir(parents=True)
    (dest / "fam" / "stale.txt").write_text("from an older sweep")
    [d] = sw.ship(out, dest)
    assert d == dest / "fam"
    assert (d / "policy.npz").read_text() == "policy.npz of seed 3"
    assert (d / "0.monitor.csv").read_text() == "monitor/0.monitor.csv of seed 3"  # flat, as packaged
    assert not (d / "DONE").exists() and not (d / "run.json").exists() and not (d / "stale.txt").exists()
    info = json.loads((d / sw.SHIP_FILE).read_text())
    assert info["train_seed"] == 3 and info["seeds"] == [1, 2, 3, 4, 5]
    assert info["mean_episode_cost"] == {"1": 10.0, "2": 2.5, "3": 6.0, "4": 100.0, "5": 4.0}


def test_collect_and_ship_keep_a_residual_agents_base_beside_it(tmp_path):
    # a residual around a trained agent is incomplete without base/: both copies keep it as a subdirectory
    out = tmp_path / "o"
    _fake_sweep(out, {1: {"a": [1]}, 2: {"a": [2]}, 3: {"a": [3]}})
    for s in (1, 2, 3):
        base = out / "runs" / "fam" / f"seed-{s}" / "base"
        base.mkdir()
        (base / "manifest.json").write_text(f"base manifest of seed {s}")
    sw.collect(out, tmp_path / "c")
    assert (tmp_path / "c" / "runs" / "fam" / "seed-1" / "base" / "manifest.json").read_text() == (
        "base manifest of seed 1"
    )
    [d] = sw.ship(out, tmp_path / "t")
    assert (d / "base" / "manifest.json").read_text() == "base manifest of seed 2"


def test_ship_waits_for_every_seed(tmp_path):
    # a family with a seed not finished is skipped when shipping everything and refused by name
    # (the median of a partial set would move as the sweep goes on)
    out = tmp_path / "o"
    _fake_sweep(out, {1: {"a": [1]}, 2: {"a": [2]}, 3: {"a": [3]}}, done_seeds=[1, 3])
    assert sw.ship(out, tmp_path / "t") == []
    with pytest.raises(ValueError, match="finish the sweep"):
        sw.ship(out, tmp_path / "t", families=["fam"])


def test_eval_cells_are_keyed_on_content_a_stale_one_runs_again(tmp_path, monkeypatch, capsys):
    """An evaluation CSV records its agent's manifest digest and its scenario's definition digest: it is kept
    while both hold; replacing the run's agent, or redefining the scenario under the same name, deletes the stale
    CSV with one line saying which and why, and the cell is planned again (never aggregated stale)."""
    import shutil

    from agents.format import TRAINED_DIR
    from usv_gym.scenarios import get_scenario

    from .conftest import rewrite_agent

    raw = _spec(tmp_path, seeds=(11,))
    raw["evaluation"] = {"scenarios": ["paper"], "episodes": 1, "baselines": ["mbc"], "max_steps": 5}
    spec = sw.parse_sweep(raw)
    out = tmp_path / "o"
    run = sw._run_dir(out, "ppo-tiny", 11)
    shutil.copytree(TRAINED_DIR / "ppo-residual-mbc-lab", run)
    (run / sw.DONE_FILE).write_text("{}")
    tasks = sw.eval_tasks(spec, out)
    assert sorted(t.key for t in tasks) == ["MBC/-/paper", "ppo-tiny/11/paper"]
    for t in tasks:
        sw.run_evaluation(t)
    assert sw.eval_tasks(spec, out) == [] and "runs again" not in capsys.readouterr().err

    shutil.rmtree(run)  # another agent in the run's directory
    shutil.copytree(TRAINED_DIR / "lagppo-residual-mbc-lab", run)
    rewrite_agent(run, meta={"name": "ppo-tiny"})
    (run / sw.DONE_FILE).write_text("{}")
    csv_path = out / "eval" / "ppo-tiny" / "seed-11" / "paper.csv"
    assert [t.key for t in sw.eval_tasks(spec, out)] == ["ppo-tiny/11/paper"]
    assert capsys.readouterr().err == f"sweep: cell ppo-tiny/11/paper runs again: the agent in {run} was replaced\n"
    assert not csv_path.exists()
    sw.run_evaluation(next(t for t in sw.eval_tasks(spec, out)))
    capsys.readouterr()

    changed = get_scenario("paper").replace(horizon=70.0)  # "paper", redefined
    monkeypatch.setattr(sw, "resolve_scenario", lambda name: changed if name == "paper" else get_scenario(name))
    assert sorted(t.key for t in sw.eval_tasks(spec, out)) == ["MBC/-/paper", "ppo-tiny/11/paper"]
    err = capsys.readouterr().err.splitlines()
    assert sorted(err) == [f"sweep: cell {k} runs again: scenario 'paper' has another definition"
                           for k in ("MBC/-/paper", "ppo-tiny/11/paper")]  # fmt: skip

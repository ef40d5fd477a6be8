"""Any policy through the safety filter in the evaluation (``agents.envs.filtered.FilteredVecEnv``,
``agents.evaluation.evaluate.filtered_policy``): the filtered evaluation is the filter's own closed
loop, its per-episode counts add up, and the benchmark runs filtered twins under their own names."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("casadi")

import usv_gym  # noqa: F401
from agents.envs.build import make_eval_venv
from agents.envs.filtered import FILTER_METRICS, FilteredVecEnv
from agents.evaluation import benchmark
from agents.evaluation.evaluate import evaluate, filtered_policy, run_episodes
from baselines import MBC
from baselines.mpc import SafetyFilter

SEED = 1_000_000_000
STEPS = 40


def test_filtered_spec_is_named_and_idempotent():
    spec = filtered_policy("mbc")
    assert spec.filtered and spec.name == "MBC + filter" and spec.controller == "mbc"
    assert filtered_policy(spec) is spec  # never filtered twice
    with pytest.raises(ValueError, match="unknown filter settings"):
        filtered_policy("mbc", horizon=3)


def test_filter_settings_reach_the_filter_and_the_digest():
    spec = filtered_policy("mbc", terminal_lookahead=math.inf, sqp_iterations=6)
    _, predict = run_episodes(spec, ["paper"], [SEED], max_steps=3)
    assert predict.controller.terminal_lookahead == math.inf
    assert predict.controller.params.rti_max_iter == 6
    plain = benchmark.digests([filtered_policy("mbc")], ["paper"])[0]["MBC + filter"]
    looking = benchmark.digests([spec], ["paper"])[0]["MBC + filter"]
    assert plain != looking  # a resumed benchmark never keeps a cell run with other filter settings


def test_filtered_evaluation_is_the_filters_own_closed_loop():
    """The taus the filtered evaluation applies are those of ``SafetyFilter(MBC(env), env)`` run by
    hand on a single env with the same seed (the wrapper adds nothing and loses nothing)."""
    env = gym.make("UnderactuatedUSV-v0", scenario="paper", terminate_on_violation=False, max_episode_steps=STEPS)
    safe = SafetyFilter(MBC(env), env)
    obs, _ = env.reset(seed=SEED)
    by_hand = []
    for _ in range(STEPS):
        a, _ = safe.predict(obs)
        obs, *_, info = env.step(a)
        by_hand.append(info["tau"])
    wrapped = []
    run_episodes(filtered_policy("mbc"), ["paper"], [SEED], max_steps=STEPS,
                 on_step=lambda i, info: wrapped.append(info["tau"]))  # fmt: skip
    np.testing.assert_allclose(np.asarray(wrapped), np.asarray(by_hand), rtol=0, atol=1e-9)
    assert safe.n_periods == math.ceil(STEPS / int(safe.hold[0]))


def test_filter_metrics_per_episode():
    rows = evaluate(filtered_policy("mbc"), "paper", seeds=[SEED, SEED + 1], max_steps=STEPS, t_steady=0.1)
    plain = evaluate("mbc", "paper", seeds=[SEED], max_steps=STEPS, t_steady=0.1)
    for r in rows:
        assert r["policy"] == "MBC + filter"
        assert r["filter_periods"] > 0 and 0.0 <= r["intervention_rate"] <= 1.0 and r["mean_abs_dtau"] >= 0.0
        assert r["solve_median_s"] > 0  # the filter's solve times
    assert all(math.isnan(plain[0][k]) for k in FILTER_METRICS)  # an unfiltered row says it was not filtered
    hold = 5  # the MPC period over the env's (0.1 s / 0.02 s on paper): each episode filters every 5th step
    assert [r["filter_periods"] for r in rows] == [math.ceil(STEPS / hold)] * 2


def test_episode_counts_restart_at_each_episode():
    """Two episodes back to back on one env: each gets its own count of periods, and they add up
    to every filtered period."""
    venv = FilteredVecEnv(make_eval_venv(["paper"], max_steps=12))
    venv.seed(SEED)
    obs = venv.reset()
    ctrl = MBC(venv)
    start = np.ones(1, dtype=bool)
    while len(venv.episodes[0]) < 2:
        a, _ = ctrl.predict(obs, episode_start=start)
        obs, _, dones, _ = venv.step(a)
        start = dones
    periods = [e["filter_periods"] for e in venv.episodes[0]]
    assert periods == [math.ceil(12 / int(venv.filter.hold[0]))] * 2
    assert sum(periods) == venv.filter.n_periods


def test_stepping_before_reset_is_refused():
    venv = FilteredVecEnv(make_eval_venv(["paper"], max_steps=5))
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((1, 2), np.float32))


def test_benchmark_runs_filtered_twins(tmp_path):
    out = tmp_path / "bench"
    argv = ["--out", str(out), "--baselines", "mbc", "--agents", "--filter", "also", "--episodes", "1",
            "--scenario", "paper", "--max-steps", "10", "--t-steady", "0.1", "--no-progress"]  # fmt: skip
    assert benchmark.main(argv) == 0
    text = (out / "episodes.csv").read_text()
    assert "MBC + filter" in text and "intervention_rate" in text.splitlines()[0]
    cells = [line for line in (out / "cells.jsonl").read_text().splitlines()[1:]]
    digests = {c.split('"policy_digest": ')[1].split(",")[0] for c in cells}
    assert len(digests) == 2  # the filtered twin is its own cell, never mistaken for MBC's on --resume

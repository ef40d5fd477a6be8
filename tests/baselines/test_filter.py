"""The predictive safety filter (``baselines.mpc.SafetyFilter``): a safe proposal passes, an unsafe
one is corrected so the band holds where the NMPC holds it, the actuator's limits always hold, and
one filter on a vector env acts as one per env."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("casadi")

from stable_baselines3.common.vec_env import DummyVecEnv

import usv_gym  # noqa: F401
from baselines import MBC
from baselines.mpc import NMPC, NMPCParams, SafetyFilter


def _env(scenario: str, steps: int):
    return gym.make("UnderactuatedUSV-v0", scenario=scenario, terminate_on_violation=False, max_episode_steps=steps)


class _Constant:
    """A policy that always proposes the same normalised action (or a random one, per step)."""

    name = "constant"

    def __init__(self, action=(0.0, 0.0), rng: np.random.Generator | None = None, spread: float = 3.0) -> None:
        self.action, self.rng, self.spread = np.asarray(action, np.float32), rng, spread

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        n = 1 if np.asarray(obs).ndim == 1 else np.asarray(obs).shape[0]
        a = np.tile(self.action, (n, 1)) if self.rng is None else self.rng.uniform(-self.spread, self.spread, (n, 2))
        return (a[0] if np.asarray(obs).ndim == 1 else a).astype(np.float32), state


def _run(env, policy, steps: int, seed: int = 1_000_000_000):
    obs, _ = env.reset(seed=seed)
    outside, taus = 0, []
    for _ in range(steps):
        a, _ = policy.predict(obs)
        obs, _, _, _, info = env.step(a)
        outside += bool(info["violation"])
        taus.append(info["tau"])
    return outside, np.asarray(taus)


def test_arguments_are_checked():
    env = _env("paper", 10)
    with pytest.raises(ValueError, match="predict"):
        SafetyFilter(object(), env)
    for bad in (
        {"proposal_weight": 0.0},
        {"tolerance": -1.0},
        {"terminal_lookahead": -1.0},
        {"params": "rti"},
        {"terminal_margin": 1.0},
        {"terminal_margin": float("nan")},
        {"terminal_margin": True},
        {"sqp_iterations": 0},
        {"sqp_iterations": 2.5},
        {"sqp_iterations": True},
    ):
        with pytest.raises(ValueError, match=next(iter(bad))):
            SafetyFilter(MBC(env), env, **bad)
    f = SafetyFilter(MBC(env), env, terminal_margin=0.4)
    assert f.params.terminal_tighten == 0.4 and f.params.margins()[-1] == 0.4  # δ_N, ramping from δ
    assert f.params.margins()[0] == f.params.tighten
    assert f.params.rti_max_iter == 3 and SafetyFilter(MBC(env), env, sqp_iterations=6).params.rti_max_iter == 6


def test_a_safe_proposal_passes_through():
    """The honest NMPC's own inputs (it holds cybership-lab with margin) proposed to a filter of the
    same margin: almost every period's input passes unchanged (to the real-time iteration's
    tolerance: it is one SQP step behind), and none is changed by more than 5 % of the cap."""
    env = _env("cybership-lab", 300)
    f = SafetyFilter(NMPC(env, NMPCParams(solver="rti")), env)
    obs, _ = env.reset(seed=1_000_000_000)
    worst = []
    for _ in range(300):
        a, _ = f.predict(obs)
        obs, *_ = env.step(a)
        worst.append(np.abs(f.diagnostics["delta_tau"]).max())
    assert f.n_periods == 60
    assert f.intervention_rate() <= 0.05, f.intervention_rate()
    assert max(worst) <= 0.05 and np.median(worst) <= 1e-3
    assert f.diagnostics["feasible"].all()


def test_an_unsafe_proposal_is_corrected_and_the_band_holds():
    """A zero proposal leaves cybership-lab's band for most of 20 s; filtered (the backup plan's
    last node held to the final band) not one step is outside, as for the honest NMPC."""
    raw, _ = _run(_env("cybership-lab", 1000), _Constant(), 1000)
    assert raw > 300
    env = _env("cybership-lab", 1000)
    f = SafetyFilter(_Constant(), env, terminal_lookahead=math.inf)
    filtered, _ = _run(env, f, 1000)
    assert filtered == 0
    assert f.intervention_rate() > 0.5  # it is the filter that holds the band


def test_the_terminal_margin_holds_the_lab_ship_under_mbc():
    """MBC on cybership-lab (its inputs mostly at the limit) leaves the band within 40 s; filtered
    with the backup plan ending deep inside the final band (look-ahead ``inf``, terminal margin 0.4)
    not one step is outside on two episodes, while a plan that may end on the edge (the margin 0.05
    throughout) lets the ship out: the terminal margin is what makes the next plan exist."""
    steps = 2000
    for seed in (1_000_000_000, 1_000_000_001):
        env = _env("cybership-lab", steps)
        raw, _ = _run(env, MBC(env), steps, seed)
        assert raw > 0
        f = SafetyFilter(MBC(env), env, terminal_lookahead=math.inf, terminal_margin=0.4)
        filtered, _ = _run(env, f, steps, seed)
        assert filtered == 0, (seed, filtered)
    env = _env("cybership-lab", steps)
    edge, _ = _run(env, SafetyFilter(MBC(env), env, terminal_lookahead=math.inf), steps)
    assert edge > 0


def test_the_actuator_limits_always_hold():
    """Proposals far beyond the box (uniform in ±3 of the normalised range) are clipped to the
    actuator before they are filtered, and what the filter adds keeps them inside it: ten MPC
    periods (each such solve is handed to IPOPT, about a second each)."""
    env = _env("paper", 50)
    f = SafetyFilter(_Constant(rng=np.random.default_rng(0)), env)
    _, taus = _run(env, f, 50)
    assert f.n_periods == 10
    cap = np.asarray(env.unwrapped.scenario.actuator.cap)
    assert np.isfinite(taus).all() and (np.abs(taus) <= cap + 1e-9).all()


def test_vector_env_acts_as_one_filter_per_env():
    """One filter on an SB3 VecEnv of two envs (two seeds) applies what two single-env filters
    apply, step for step (each vehicle its own backup plan, warm start and correction)."""
    seeds = (3, 4)
    singles = []
    for seed in seeds:
        env = _env("paper", 40)
        obs, _ = env.reset(seed=seed)
        singles.append([env, SafetyFilter(MBC(env), env), obs])
    venv = DummyVecEnv([lambda: _env("paper", 40) for _ in seeds])
    venv.seed(seeds[0])
    obs_v = venv.reset()
    f_v = SafetyFilter(MBC(venv), venv)
    start = np.ones(2, dtype=bool)
    for _ in range(30):
        act_v, _ = f_v.predict(obs_v, episode_start=start)
        for j, (env, f, obs) in enumerate(singles):
            np.testing.assert_allclose(obs_v[j], obs, rtol=0, atol=1e-9)
            act, _ = f.predict(obs)
            np.testing.assert_allclose(act_v[j], act, rtol=0, atol=1e-6)
            singles[j][2] = env.step(act)[0]
        obs_v, _, _, _ = venv.step(act_v)
        start[:] = False
    assert f_v.n_periods == sum(s[1].n_periods for s in singles) == 12


def test_filter_time_report_gives_the_spreads_and_the_ratio():
    """``benchmarks.filter_time``' summary: per scenario the min / median / max over repeats of
    each statistic, and the filter's median over the NMPC's, repeat by repeat."""
    from benchmarks import filter_time as ft

    def row(r, f_med, m_med, rate):
        return {"repeat": r, "filter": {"n": 10, "median": f_med, "p95": 2 * f_med, "max": 3 * f_med},
                "nmpc": {"n": 10, "median": m_med, "p95": 2 * m_med, "max": 3 * m_med},
                "filter_first_call": 0.004, "nmpc_first_call": 1.0, "intervention_rate": rate}  # fmt: skip

    res = {"machine": "test", "policy": "mbc", "lookahead": None, "seconds": 20.0, "repeats": 3,
           "scenarios": {"paper": [row(0, 0.002, 0.001, 0.0), row(1, 0.003, 0.001, 0.1),
                                   row(2, 0.004, 0.004, 0.2)]}}  # fmt: skip
    line = next(x for x in ft.report(res).splitlines() if x.startswith("| paper"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[1] == "2.00 / 3.00 / 4.00"  # filter median, ms
    assert cells[4] == "1.00 / 1.00 / 4.00"  # NMPC median, ms
    assert cells[6] == "1.00 / 2.00 / 3.00"  # filter / NMPC per repeat: 2, 3, 1
    assert cells[7] == "4.00 / 4.00 / 4.00" and cells[8] == "0.00 / 10.00 / 20.00 %"

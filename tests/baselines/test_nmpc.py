"""NMPC: constraint handling, fallback, the oracle's privileged view, and the ceiling it sets."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("casadi")

import usv_gym  # noqa: F401
from baselines.mpc.feasibility import certificate, steady_needs, verdict
from baselines.mpc.policy import NMPC, NMPCParams, privileged
from usv_gym.disturbances import GaussMarkovDisturbance
from usv_gym.scenarios import get_scenario


def _env(scenario: str = "paper", **kw):
    return gym.make("UnderactuatedUSV-v0", scenario=scenario, terminate_on_violation=False, **kw)


def test_params_are_validated():
    """Bad parameters fail at construction with the field and the value."""
    for bad in (
        {"horizon": 0},
        {"period": -0.1},
        {"tighten": 1.0},
        {"max_iter": 0},
        {"q_course": np.nan},
        {"violated_budget": (0, 0.3)},
        {"violated_budget": (60, -1.0)},
        {"violated_budget": 60},
    ):
        with pytest.raises(ValueError, match=next(iter(bad))):
            NMPCParams(**bad)
    with pytest.raises(ValueError, match="oracle"):
        NMPC(_env(), oracle="yes")


@pytest.mark.parametrize("oracle", [False, True])
def test_refuses_other_envs_and_bad_observations(oracle):
    """Another env is refused at construction; an observation of the wrong shape or with NaN at
    predict, before anything changes."""
    with pytest.raises(ValueError, match="UnderactuatedUSV"):
        NMPC(gym.make("Pendulum-v1"), oracle=oracle)
    env = _env()
    obs, _ = env.reset(seed=0)
    mpc = NMPC(env, oracle=oracle)
    for bad in (obs[:5], np.stack([obs, obs]), np.full_like(obs, np.nan)):
        with pytest.raises(ValueError):
            mpc.predict(bad)
    assert mpc.n_solves == 0


def test_solve_on_a_bound_returns_finite_inputs_within_limits():
    """From a state on the bound (e_2 = e_up_2(0) minus a hair, heading error on its bound too)
    the soft-constrained problem still returns: finite inputs inside the actuator limits."""
    sc = get_scenario("cybership-lab")
    up = np.asarray(sc.bounds.up0)
    env = _env("cybership-lab", eta0=(0.0, 0.999 * up[1], 0.999 * up[2]))
    obs, _ = env.reset(seed=0)
    mpc = NMPC(env)
    action, _ = mpc.predict(obs)
    tau = mpc.diagnostics["tau"][0]
    assert np.isfinite(action).all() and np.isfinite(tau).all()
    assert np.all(np.abs(tau) <= np.asarray(sc.actuator.cap) + 1e-9)
    assert not mpc.diagnostics["fallback"][0]


def test_forced_solver_failure_falls_back_to_the_shifted_plan():
    """A solve that cannot finish in time (IPOPT's CPU limit) never raises: the previous plan,
    shifted one interval, is applied and the diagnostics say so; the time is recorded."""
    env = _env()
    obs, _ = env.reset(seed=0)
    mpc = NMPC(env, NMPCParams(horizon=10))
    obs, *_ = env.step(mpc.predict(obs)[0])
    plan = mpc.plan[0].copy()
    assert not mpc.diagnostics["fallback"][0]
    # Make the next solve fail: a CPU budget no solve can meet.
    mpc.set_params(NMPCParams(horizon=10, max_cpu_time=1e-6))
    for _ in range(mpc.hold[0] - 1):  # between MPC samples: the plan's first input is held
        obs, *_ = env.step(mpc.predict(obs)[0])
    action, _ = mpc.predict(obs)
    d = mpc.diagnostics
    assert d["fallback"][0] and mpc.n_fallbacks == 1
    np.testing.assert_allclose(d["tau"][0], plan[1])  # the shifted plan's first input
    assert np.isfinite(action).all()
    assert len(mpc.solve_times) == 2 and mpc.solve_time_stats()["n"] == 2


def test_oracle_future_disturbance_is_the_realised_one():
    """The oracle's recorded future load equals what the env then applies, Gauss-Markov draws
    included (the draws do not depend on the actions)."""
    env = _env("paper", disturbance=GaussMarkovDisturbance(std=(2.0, 2.0, 0.5), max_rate=(5.0, 5.0, 1.5)))
    env.reset(seed=5)
    truth = privileged(env)[0]
    truth.record(400)
    eng = env.unwrapped.engine
    rng = np.random.default_rng(0)
    out = np.empty(3)
    for _ in range(300):
        t = float(eng.t[0])
        truth.force(t + 0.007, out)
        want = eng.dist.force(np.array([t + 0.007]), np.array([t]))[0]
        np.testing.assert_allclose(out, want, rtol=1e-12, atol=1e-12)
        env.step(rng.uniform(-0.1, 0.1, 2))


@pytest.mark.parametrize("scenario", ["paper", "cybership-lab"])
def test_oracle_holds_the_bounds_for_20_s(scenario):
    """The ceiling: the oracle keeps every error inside its band for 20 s of simulated time on
    the paper's scenario and on the real ship's (where MBC and ANNC leave within seconds)."""
    env = _env(scenario)
    obs, info = env.reset(seed=1_000_000_000)
    mpc = NMPC(env, oracle=True)
    sc = env.unwrapped.scenario
    for _ in range(int(round(20.0 / sc.dt))):
        obs, _, _, _, info = env.step(mpc.predict(obs)[0])
        assert not info["violation"], f"left the band at t = {info['t']:.2f} s: margin {info['margin']}"
        assert np.all(np.abs(info["tau"]) <= np.asarray(sc.actuator.cap) + 1e-9)
    assert mpc.n_fallbacks <= 0.05 * mpc.n_solves


def test_steady_needs_of_the_paper_line():
    """(a) Holding the paper's 3 m/s line needs the drag of the surge row of eq. (1) at 3 m/s
    less the surge load: d11(3) 3 - τ_wu, between 140 and 160 N; so 100 N cannot hold it."""
    sc = get_scenario("paper")
    n = steady_needs(sc, 0, t_from=0.0, every=1.0)
    P = sc.vessel
    drag = -(P.X_u + P.X_uu * 3 + P.X_uuu * 9) * 3
    assert drag - 0.5 * P.m11 * 2.5 <= n["force"] <= drag + 1e-6
    assert 140 <= n["force"] <= 160
    assert steady_needs(get_scenario("paper-saturated"), 0, every=1.0)["utilisation"] > 1.0


def test_certificate_separates_infeasible_from_feasible_windows():
    """(c) With 100 N of surge the first 1.2 s cannot be kept inside (least violation > 0 from
    every start); with 2000 N the same window can (least violation 0)."""
    bad = certificate(get_scenario("paper-saturated"), 1_000_000_000, 1.2)
    assert bad.certified and min(bad.least_violation) > 0.1
    good = certificate(get_scenario("paper"), 1_000_000_000, 1.2)
    assert not good.certified and max(good.least_violation) < 1e-6


def test_verdict_rules():
    """feasible needs every seed held; infeasible needs every seed certified; else unclear."""
    held = {"oracle": {"steps_outside": 0}, "certificate": None}
    cert = {"oracle": {"steps_outside": 9}, "certificate": {"certified": True}}
    open_ = {"oracle": {"steps_outside": 9}, "certificate": None}
    assert verdict([held, held]) == "feasible"
    assert verdict([cert, cert]) == "infeasible"
    assert verdict([held, cert]) == "unclear"
    assert verdict([open_, cert]) == "unclear"


def test_assess_certifies_an_infeasible_scenario_and_budgets_the_rest():
    """The verdict's order of evidence: the oracle's first seconds leave paper-saturated's band,
    the certificate over [0, t_first + 1] s proves no input keeps it inside, so the verdict is
    infeasible, and the rollout after the first 4 s runs on the reduced budget."""
    from dataclasses import replace

    from baselines.mpc.feasibility import CERT_MAX_WINDOW, INFEASIBLE_BUDGET, assess

    sc = replace(get_scenario("paper-saturated"), horizon=CERT_MAX_WINDOW + 0.4)
    r = assess(sc, [1_000_000_000], params=NMPCParams(horizon=10, max_iter=30), progress=False)
    seed = r["per_seed"][0]
    assert r["verdict"] == "infeasible"
    assert seed["certificate"]["certified"] and min(seed["certificate"]["least_violation"]) > 0.1
    assert seed["oracle"]["steps"] == sc.horizon_steps and seed["oracle"]["steps_outside"] > 0
    assert seed["oracle"]["reduced_budget_from"] == pytest.approx(CERT_MAX_WINDOW)
    assert INFEASIBLE_BUDGET[1] < NMPCParams().max_cpu_time


def test_a_plan_outside_the_band_puts_the_next_solve_on_the_small_budget():
    """After a plan that leaves the tightened band (slack > 0) the next solve is a
    minimum-violation problem and runs on ``violated_budget``: with one iteration it cannot
    converge, so it is flagged and the shifted plan is applied."""
    from baselines.mpc.problem import SLACK_TOL

    env = _env("paper-saturated")
    obs, _ = env.reset(seed=1_000_000_000)
    mpc = NMPC(env, NMPCParams(horizon=10, violated_budget=(1, 0.3)))
    for _ in range(200):
        outside_before = mpc._n and mpc.slack[0] > SLACK_TOL
        solves_before = mpc.n_solves
        obs, *_ = env.step(mpc.predict(obs)[0])
        if outside_before and mpc.n_solves > solves_before:
            assert mpc.last_status[0] == "Maximum_Iterations_Exceeded"
            assert mpc.diagnostics["fallback"][0]
            break
    else:
        pytest.fail("the plan never left the band on paper-saturated")
    # By default there is no short budget: the solve after a plan outside the band is a full one.
    prob = NMPC(env, NMPCParams(horizon=10))._problem(env.unwrapped.scenario)
    assert prob.solver_violated is prob.solver


def test_set_params_refuses_another_problem_shape():
    """New solver settings keep the plans and warm starts, so the problem's shape must stay."""
    mpc = NMPC(_env(), NMPCParams(horizon=10))
    with pytest.raises(ValueError, match="horizon"):
        mpc.set_params(NMPCParams(horizon=12))
    with pytest.raises(ValueError, match="NMPCParams"):
        mpc.set_params({"horizon": 10})

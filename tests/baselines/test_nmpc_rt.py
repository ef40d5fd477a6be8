"""NMPC's real-time mode (``solver="rti"``): the same problem as IPOPT's, its constraints, its
fallback and its interface."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("casadi")

import casadi as ca  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

import usv_gym  # noqa: E402, F401
from baselines.nmpc import NMPC, NMPCParams  # noqa: E402
from baselines.nmpc_rt import RTISolver  # noqa: E402
from usv_gym.scenarios import get_scenario  # noqa: E402

# A CPU budget no cold start here needs: the first (IPOPT) solve must succeed for the checks below.
RTI = NMPCParams(solver="rti", max_cpu_time=60.0)


def _env(scenario: str = "paper", **kw):
    return gym.make("UnderactuatedUSV-v0", scenario=scenario, terminate_on_violation=False, **kw)


def _captured_problem(mpc: NMPC, env, obs, periods: int):
    """Drive ``env`` with ``mpc`` for ``periods`` MPC periods and return the NLP data (parameters,
    bounds, warm start) of the last IPOPT solve, with its ``_Problem``."""
    prob = next(iter(mpc._problems.values())) if mpc._problems else None
    if prob is None:
        obs, *_ = env.step(mpc.predict(obs)[0])
        prob = next(iter(mpc._problems.values()))
    real, seen = prob.solver, {}

    class Spy:
        def __call__(self, **kw):
            seen.update(kw)
            return real(**kw)

        def stats(self):
            return real.stats()

    prob.solver = Spy()
    try:
        for _ in range(periods * int(mpc.hold[0])):
            obs, *_ = env.step(mpc.predict(obs)[0])
    finally:
        prob.solver = real
    return prob, seen


def test_params_are_validated():
    """An unknown solver or a negative damping fails at construction, naming the field."""
    with pytest.raises(ValueError, match="solver"):
        NMPCParams(solver="sqp")
    with pytest.raises(ValueError, match="rti_damping"):
        NMPCParams(solver="rti", rti_damping=-1.0)


def test_iterated_step_reaches_ipopts_optimum():
    """The real-time step solves IPOPT's problem.  On one fixed NLP (the MPC's after 1 s on the
    paper's scenario), repeated from the warm start IPOPT got, it ends at a feasible point that
    IPOPT started there keeps (same cost to 1e-5: an optimum of the same problem), at IPOPT's own
    optimal cost to 5e-4 (the optimum is flat in the late inputs, with nearby local optima); and
    IPOPT's optimum is a fixed point of the step."""
    env = _env()
    obs, _ = env.reset(seed=1_000_000_000)
    mpc = NMPC(env)
    prob, nlp_args = _captured_problem(mpc, env, obs, periods=10)
    p, lbx, ubx = nlp_args["p"], nlp_args["lbx"], nlp_args["ubx"]
    tight = ca.nlpsol("tight", "ipopt", prob.nlp, {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                                                   "ipopt.tol": 1e-12, "ipopt.bound_relax_factor": 0.0})  # fmt: skip

    def ipopt(x0):
        return np.asarray(tight(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=prob.lbg, ubg=prob.ubg)["x"]).ravel()

    w_ipopt = ipopt(nlp_args["x0"])
    rt = RTISolver(prob)
    f_ipopt = rt.cost(w_ipopt, p)
    res = rt.solve(nlp_args["x0"], p, lbx, ubx, max_iter=100, tol=1e-10)
    assert res.ok
    f_rti = rt.cost(res.w, p)
    assert abs(f_rti - f_ipopt) <= 5e-4 * f_ipopt, (f_rti, f_ipopt)
    # A feasible point of the NLP: shooting gaps closed, band rows and bounds held.
    g = np.asarray(ca.Function("g", [prob.nlp["x"], prob.nlp["p"]], [prob.nlp["g"]])(res.w, p)).ravel()
    assert np.abs(g[prob.lbg == prob.ubg]).max() < 1e-6
    assert (g[prob.lbg != prob.ubg] >= -1e-7).all()
    assert (res.w >= lbx - 1e-12).all() and (res.w <= ubx + 1e-12).all()
    # IPOPT started there stays (its cost moves by less than the iteration's own, linear, rate
    # leaves after 100 steps).
    assert abs(rt.cost(ipopt(res.w), p) - f_rti) <= 1e-5 * f_rti
    back = rt.solve(w_ipopt, p, lbx, ubx, max_iter=100, tol=1e-10)
    assert abs(rt.cost(back.w, p) - f_ipopt) <= 1e-6 * f_ipopt
    assert np.abs(back.w - w_ipopt).max() < 1e-2


def test_step_from_a_bound_gives_finite_inputs_within_limits():
    """From a state on the bound (e_2, e_3 at 0.999 of their upper bounds, the lab ship's small
    actuator) the real-time steps after the first (IPOPT) solve return finite inputs inside the
    actuator's limits, without falling back."""
    sc = get_scenario("cybership-lab")
    up = np.asarray(sc.bounds.up0)
    env = _env("cybership-lab", eta0=(0.0, 0.999 * up[1], 0.999 * up[2]))
    obs, _ = env.reset(seed=0)
    mpc = NMPC(env, RTI)
    cap = np.asarray(sc.actuator.cap)
    for _ in range(4 * int(round(RTI.period / sc.dt))):
        action, _ = mpc.predict(obs)
        tau = mpc.diagnostics["tau"][0]
        assert np.isfinite(action).all() and np.isfinite(tau).all()
        assert np.all(np.abs(tau) <= cap + 1e-9)
        assert not mpc.diagnostics["fallback"][0]
        obs, *_ = env.step(action)
    assert mpc.status_log[0] == "Solve_Succeeded" and set(mpc.status_log[1:]) <= {"RTI step", "RTI step (rolled out)"}
    assert len(mpc.status_log) == 4


def test_failed_qp_falls_back_to_the_shifted_plan():
    """A QP that cannot finish (qpOASES capped at one working-set change, on the retry too) never
    raises: the previous plan shifted one interval is applied and the diagnostics say so."""
    env = _env()
    obs, _ = env.reset(seed=0)
    mpc = NMPC(env, NMPCParams(solver="rti", horizon=10, max_cpu_time=60.0))
    hold = int(round(mpc.params.period / get_scenario("paper").dt))
    for _ in range(2 * hold):  # an IPOPT solve, then a real-time step
        obs, *_ = env.step(mpc.predict(obs)[0])
    assert mpc.status_log == ["Solve_Succeeded", "RTI step"]
    plan = mpc.plan[0].copy()
    prob = next(iter(mpc._problems.values()))
    mpc._rti[id(prob)] = RTISolver(prob, max_qp_iter=1)
    action, _ = mpc.predict(obs)
    d = mpc.diagnostics
    assert mpc.n_solves == 3 and len(mpc.solve_times) == 3
    assert d["fallback"][0] and mpc.n_fallbacks == 1 and d["status"][0].startswith("QP")
    np.testing.assert_allclose(d["tau"][0], plan[1])  # the shifted plan's first input
    assert np.isfinite(action).all()


def test_vecenv_gives_the_single_envs_actions():
    """One real-time NMPC on an SB3 VecEnv of two envs (two scenarios, two seeds) applies what two
    single-env NMPCs apply, step for step (each vehicle its own plan and warm start)."""
    names, seeds = ("paper", "cybership-lab"), (3, 4)
    singles = []
    for name, seed in zip(names, seeds):
        env = _env(name)
        obs, _ = env.reset(seed=seed)
        singles.append([env, NMPC(env, RTI), obs])
    venv = DummyVecEnv([lambda n=n: _env(n) for n in names])
    venv.seed(seeds[0])
    obs_v = venv.reset()
    mpc_v = NMPC(venv, RTI)
    start = np.ones(2, dtype=bool)
    for _ in range(3 * 5):
        act_v, _ = mpc_v.predict(obs_v, episode_start=start)
        for j, (env, mpc, obs) in enumerate(singles):
            np.testing.assert_allclose(obs_v[j], obs, rtol=0, atol=1e-9)
            act, _ = mpc.predict(obs)
            np.testing.assert_allclose(act_v[j], act, rtol=0, atol=1e-6)
            singles[j][2] = env.step(act)[0]
        obs_v, _, _, _ = venv.step(act_v)
        start[:] = False
    assert mpc_v.n_solves == 6 and mpc_v.status_log.count("RTI step") == 4


def test_bench_report_compares_the_modes(tmp_path):
    """The bench's summary: a scenario where the two modes' episode cost and steps outside agree
    within 5 % reads "yes"; one where the real-time mode leaves the band more reads so."""
    from baselines import nmpc_bench as nb

    def cell(scen, seed, mode, outside):
        return {"scenario": scen, "seed": seed, "mode": mode, "seconds": 1.0, "episode_cost": float(outside),
                "steps_outside": outside, "violated": outside > 0, "min_margin": 0.1, "fallbacks": 0}  # fmt: skip

    (tmp_path / "cells").mkdir()
    cells = [cell("paper", 1, "ipopt", 100), cell("paper", 1, "rti", 103), cell("paper-4x", 1, "ipopt", 0),
             cell("paper-4x", 1, "rti", 7)]  # fmt: skip
    for i, c in enumerate(cells):
        (tmp_path / "cells" / f"{i}.json").write_text(json.dumps(c))
    nb.write_report(tmp_path, {"machine": "test"})
    md = (tmp_path / "nmpc_rt.md").read_text()
    rows = {line.split(" | ")[0].strip("| "): line for line in md.splitlines() if line.startswith("| paper")}
    assert rows["paper"].startswith("| paper | 1 | 100 | 103 | 100 | 103 |") and rows["paper"].endswith("| yes |")
    assert rows["paper-4x"].endswith("| no (real-time more steps outside) |")

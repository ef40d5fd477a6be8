"""NMPC's real-time mode (``solver="rti"``): the same problem as IPOPT's, its constraints, its
fallback and its interface."""

from __future__ import annotations

import json
import math
import shutil

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("casadi")

import casadi as ca
from stable_baselines3.common.vec_env import DummyVecEnv

import usv_gym  # noqa: F401
from baselines.mpc import NMPC, NMPCParams
from baselines.mpc.rti import RTISolver, compiled
from usv_gym.scenarios import get_scenario

# A CPU budget no cold start here needs: the first (IPOPT) solve must succeed for the checks below.
# The linearisation interpreted: compiling the default horizon's takes a minute; the compiled one
# is tested equal to it below.
RTI = NMPCParams(solver="rti", max_cpu_time=60.0, rti_codegen=False)


def _env(scenario: str = "paper", **kw):
    return gym.make("UnderactuatedUSV-v0", scenario=scenario, terminate_on_violation=False, **kw)


def _captured_problem(mpc: NMPC, env, obs, periods: int):
    """Drive ``env`` with ``mpc`` for ``periods`` MPC periods and return the NLP data (parameters,
    bounds, warm start) of the last IPOPT solve, with its ``Problem``."""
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
    for bad in ({"rti_max_iter": 0}, {"rti_cold_iter": 0}, {"rti_gap_tol": 0.0}, {"rti_rescue_gap": math.nan},
                {"rti_codegen": 1}, {"rti_qp": "osqp"}, {"rti_cold_calls": 0}, {"rti_cold_guess": "zero"}):  # fmt: skip
        with pytest.raises(ValueError, match=next(iter(bad))):
            NMPCParams(solver="rti", **bad)


@pytest.mark.parametrize("qp", ["hpipm", "riccati"])  # the condensed QP's step equals it: the Gauss-Newton test below
def test_iterated_step_reaches_ipopts_optimum(qp):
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
    rt = RTISolver(prob, qp=qp)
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
    actuator) the real-time steps, the cold start of the first call included (no IPOPT), return
    finite inputs inside the actuator's limits, without falling back."""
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
    steps = {st.removesuffix(" (cold start)") for st in mpc.status_log}
    assert steps <= {"RTI step", "RTI step (rolled out)"} and mpc.n_rescues == 0
    assert len(mpc.status_log) == 4


def test_failed_qp_falls_back_to_the_shifted_plan():
    """A QP that cannot finish (qpOASES capped at one working-set change, on the retry too) never
    raises: without the IPOPT rescue, the previous plan shifted one interval is applied and the
    diagnostics say so."""
    env = _env()
    obs, _ = env.reset(seed=0)
    mpc = NMPC(env, NMPCParams(solver="rti", horizon=10, max_cpu_time=60.0, rti_codegen=False,
                               rti_rescue_gap=math.inf))  # fmt: skip
    hold = int(round(mpc.params.period / get_scenario("paper").dt))
    while mpc.n_solves < 2 or mpc.cold_left[0] > 0:  # the cold start, then a real-time step
        obs, *_ = env.step(mpc.predict(obs)[0])
    while mpc.status_log[-1] != "RTI step":
        obs, *_ = env.step(mpc.predict(obs)[0])
    assert mpc.n_rescues == 0 and not mpc.diagnostics["fallback"][0]
    n = mpc.n_solves
    for _ in range(hold - 1):  # to the next period's start
        obs, *_ = env.step(mpc.predict(obs)[0])
    plan = mpc.plan[0].copy()
    prob = next(iter(mpc._problems.values()))
    mpc.rti_solvers[id(prob)] = RTISolver(prob, max_qp_iter=1)
    action, _ = mpc.predict(obs)
    d = mpc.diagnostics
    assert mpc.n_solves == n + 1 and len(mpc.solve_times) == n + 1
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
    assert mpc_v.n_solves == 6
    assert sorted(mpc_v.status_log) == sorted(singles[0][1].status_log + singles[1][1].status_log)


def test_bench_report_compares_the_modes(tmp_path):
    """``benchmarks.mpc_modes``' report from closed-loop cells: each real-time mode against IPOPT;
    one within 5 % reads "yes"; one that leaves the band more reads so, and one that leaves the
    band less reads "better" (no shortfall, though not within 5 %)."""
    from benchmarks import mpc_modes as nb

    def cell(scen, seed, mode, outside):
        return {"scenario": scen, "seed": seed, "mode": mode, "seconds": 1.0, "episode_cost": float(outside),
                "steps_outside": outside, "violated": outside > 0, "min_margin": 0.1, "fallbacks": 0}  # fmt: skip

    (tmp_path / "cells").mkdir()
    cells = [cell("paper", 1, "ipopt", 100), cell("paper", 1, "rti", 103), cell("paper", 1, "rti-condensed", 100),
             cell("paper-4x", 1, "ipopt", 0), cell("paper-4x", 1, "rti", 7), cell("paper-4x", 1, "rti-condensed", 0),
             cell("paper-noisy", 1, "ipopt", 80), cell("paper-noisy", 1, "rti", 40),
             cell("paper-noisy", 1, "rti-condensed", 90)]  # fmt: skip
    for i, c in enumerate(cells):
        (tmp_path / "cells" / f"{i}.json").write_text(json.dumps(c))
    nb.write_report(tmp_path, {"machine": "test"})
    md = (tmp_path / "nmpc_rt.md").read_text()
    rows = {line.split(" | ")[0].strip("| "): line for line in md.splitlines() if line.startswith("| paper")}
    assert rows["paper"].startswith("| paper | 1 | 100 | 103 | 100 | 100 | 103 | 100 |")
    assert rows["paper"].endswith("| yes | yes |")
    assert rows["paper-4x"].endswith("| no (real-time more steps outside) | yes |")
    assert rows["paper-noisy"].endswith(
        "| no: better (real-time fewer steps outside) | no (real-time more steps outside) |"
    )
    summary = json.loads((tmp_path / "nmpc_rt.json").read_text())["summary"]
    assert [summary[s]["rti_no_worse"] for s in ("paper", "paper-4x", "paper-noisy")] == [True, False, True]
    assert [summary[s]["rti-condensed_no_worse"] for s in ("paper", "paper-4x", "paper-noisy")] == [True, True, False]


def test_structured_qp_unavailable_falls_back_to_the_condensed(monkeypatch):
    """Where the HPIPM QP cannot be built (no compiler, no headers: an OSError), the solver says
    so in one warning and takes the condensed QP, whose steps it then gives."""
    from baselines.mpc import rti

    prob, p, lbx, ubx, w = _small_case()

    def broken(*a, **k):
        raise OSError("no C compiler found")

    monkeypatch.setattr(rti, "StageQP", broken)
    with pytest.warns(RuntimeWarning, match="no C compiler found.*condensed"):
        rt = RTISolver(prob, qp="hpipm")
    assert rt.qp == "condensed" and rt.stage is None
    ref = RTISolver(prob, qp="condensed")
    np.testing.assert_allclose(rt.step(w, p, lbx, ubx).w, ref.step(w, p, lbx, ubx).w, rtol=1e-9, atol=1e-9)


def test_failed_qp_is_rescued_by_ipopt():
    """The same failing QP with the rescue on (the default): that call is solved by IPOPT from the
    shifted last solution, its plan applied, no fallback; the next call is a real-time one."""
    env = _env()
    obs, _ = env.reset(seed=0)
    mpc = NMPC(env, NMPCParams(solver="rti", horizon=10, max_cpu_time=60.0, rti_codegen=False))
    hold = int(round(mpc.params.period / get_scenario("paper").dt))
    while mpc.n_solves < 2 or mpc.cold_left[0] > 0:
        obs, *_ = env.step(mpc.predict(obs)[0])
    for _ in range(hold - 1):  # to the next period's start
        obs, *_ = env.step(mpc.predict(obs)[0])
    prob = next(iter(mpc._problems.values()))
    good = mpc.rti_solvers[id(prob)]
    mpc.rti_solvers[id(prob)] = RTISolver(prob, max_qp_iter=1)
    rescues = mpc.n_rescues
    for _ in range(hold):
        obs, *_ = env.step(mpc.predict(obs)[0])
    assert mpc.status_log[-1] == "rescued: Solve_Succeeded" and mpc.n_rescues == rescues + 1
    assert not mpc.diagnostics["fallback"][0] and mpc.n_fallbacks == 0
    np.testing.assert_allclose(mpc.diagnostics["tau"][0], mpc.plan[0][0])  # the new plan's first input
    mpc.rti_solvers[id(prob)] = good
    mpc.predict(obs)
    assert mpc.status_log[-1] == "RTI step"


def test_reference_states_move_along_the_reference():
    """The cold start's guess is a hull on the reference: its body-frame velocity, rotated by
    ``R(ψ_d)`` (eq. (1)'s kinematics), is the reference's own rate, as a central difference of
    ``η_d(t)`` gives it (to O(h²))."""
    from baselines.mpc.policy import reference_states

    for name in ("paper", "cybership-lab", "station-keeping"):
        s = get_scenario(name)
        t, h = np.linspace(0.5, 40.0, 23), 1e-4
        x = reference_states(s, t)
        eta = s.reference.evaluate(t).eta
        np.testing.assert_allclose(x[:, :3], eta)
        psi, nu = x[:, 2], x[:, 3:]
        c, sn = np.cos(psi), np.sin(psi)
        deta = np.column_stack([c * nu[:, 0] - sn * nu[:, 1], sn * nu[:, 0] + c * nu[:, 1], nu[:, 2]])
        fd = (s.reference.evaluate(t + h).eta - s.reference.evaluate(t - h).eta) / (2 * h)
        np.testing.assert_allclose(deta, fd, atol=1e-6, err_msg=name)


def test_cold_start_converges_over_the_first_calls_without_ipopt():
    """On the paper's first call (errors of 3 m and 2 rad, the band far from where the held input
    leads) the guess on the reference reaches the gap rule within the cold start's budget
    (``rti_cold_calls`` calls of ``rti_cold_iter`` steps), at a cost within 10 % of IPOPT's
    optimum of the same problem (the solve it replaces); and in closed loop the episode's
    first calls are real-time steps, none handed to IPOPT, after which the regular rule applies."""
    env = _env()
    obs, _ = env.reset(seed=1_000_000_000)
    mpc = NMPC(env, RTI)
    seen = {}
    import baselines.mpc.rti as rti_module

    real = rti_module.rti_solve

    def spy(m, prob, par, lbx, ubx, guess, **kw):
        seen.setdefault("first", (prob, par.copy(), lbx.copy(), ubx.copy(), np.array(guess)))
        return real(m, prob, par, lbx, ubx, guess, **kw)

    rti_module.rti_solve = spy
    try:
        hold = int(round(RTI.period / get_scenario("paper").dt))
        for _ in range(RTI.rti_cold_calls * hold):
            obs, *_ = env.step(mpc.predict(obs)[0])
    finally:
        rti_module.rti_solve = real
    assert mpc.n_rescues == 0 and mpc.n_fallbacks == 0
    assert mpc.status_log[0] == "RTI step (cold start)"
    assert mpc.cold_left[0] == 0  # converged within the budget: the regular rule from here on
    prob, par, lbx, ubx, guess = seen["first"]
    rt = RTISolver(prob, codegen=False)
    budget = RTI.rti_cold_calls * RTI.rti_cold_iter
    res = rt.iterate(guess, par, lbx, ubx, max_iter=budget, gap_tol=RTI.rti_gap_tol)
    assert res.ok and res.alpha == 1.0 and res.gap <= RTI.rti_gap_tol and res.iterations < budget
    sol = prob.solver(x0=guess, p=par, lbx=lbx, ubx=ubx, lbg=prob.lbg, ubg=prob.ubg)  # IPOPT, as replaced
    assert prob.solver.stats()["success"]
    f, f_star = rt.cost(res.w, par), rt.cost(np.asarray(sol["x"]).ravel(), par)
    assert abs(f - f_star) <= 0.1 * f_star, (f, f_star)


def _small_case(horizon: int = 6, periods: int = 10):
    """The RTI solver and the data (parameters, bounds, warm start) of a real MPC call: the
    paper's scenario after ``periods`` MPC periods, on a short horizon."""
    env = _env()
    obs, _ = env.reset(seed=1_000_000_000)
    mpc = NMPC(env, NMPCParams(horizon=horizon))
    prob, seen = _captured_problem(mpc, env, obs, periods=periods)
    return prob, seen["p"], seen["lbx"], seen["ubx"], np.asarray(seen["x0"], dtype=float)


@pytest.mark.parametrize("qp", ["condensed", "hpipm", "riccati"])
def test_qp_step_is_one_gauss_newton_step(qp):
    """Both QPs' step (condensed and scaled by qpOASES; in stages, the slacks HPIPM's own, by
    HPIPM) equals the Gauss-Newton step computed independently: the
    full-space QP (all of U, X, S) with the NLP's cost Hessian (the cost is quadratic in w: its
    own Hessian is the Gauss-Newton one), the constraints' Jacobian, the damping as μ/D² on the
    inputs and slacks, solved by CasADi's own active-set QP solver; on a shifted guess, whose
    shooting gaps are not zero (the step must close them to first order)."""
    prob, p, lbx, ubx, w = _small_case()
    rt = RTISolver(prob, damping=0.1, qp=qp)
    assert rt.qp == qp
    nlp = prob.nlp
    x, par = nlp["x"], nlp["p"]
    fun = ca.Function("fun", [x, par], [nlp["g"], ca.jacobian(nlp["g"], x), ca.gradient(nlp["f"], x),
                                        ca.hessian(nlp["f"], x)[0]])  # fmt: skip
    g, J, grad, H = (np.asarray(a.full() if hasattr(a, "full") else a) for a in fun(w, p))
    g, grad = g.ravel(), grad.ravel()
    eq = prob.lbg == prob.ubg
    assert np.abs(g[eq]).max() > 1e-3  # a guess with gaps
    Zi = np.setdiff1d(np.arange(prob.n_w), np.asarray(prob.split(np.arange(prob.n_w, dtype=float))[1]).ravel())
    half = np.where(np.isfinite(lbx) & np.isfinite(ubx), 0.5 * (ubx - lbx), 1.0)
    reg = np.zeros(prob.n_w)
    reg[Zi] = 0.1 / half[Zi] ** 2
    Hd = H + np.diag(reg)
    qp = ca.conic("gn", "qrqp", {"h": ca.DM(Hd).sparsity(), "a": ca.DM(J).sparsity()},
                  {"print_iter": False, "print_header": False, "print_info": False, "constr_viol_tol": 1e-12,
                   "dual_inf_tol": 1e-12})  # fmt: skip
    sol = qp(h=Hd, g=grad, a=J, lba=prob.lbg - g, uba=prob.ubg - g, lbx=lbx - w, ubx=ubx - w)
    assert qp.stats()["success"]
    d_ref = np.asarray(sol["x"]).ravel()
    dirn = rt.direction(w, p, lbx, ubx)
    assert not isinstance(dirn, str), dirn
    scale = np.maximum(np.abs(d_ref).max(), 1.0)
    # (an interior-point method stops a tolerance inside the active bounds, an active-set one on them)
    tol, rel = (1e-7, 1e-6) if qp == "condensed" else (1e-6, 1e-5)
    np.testing.assert_allclose(dirn.d, d_ref, rtol=0, atol=tol * scale)
    # Its model terms: ∇f'd and d'(H + μ/D²)d.
    assert dirn.gtd == pytest.approx(grad @ d_ref, rel=rel, abs=1e-9)
    assert dirn.dhd == pytest.approx(d_ref @ Hd @ d_ref, rel=rel, abs=1e-9)
    # And the merit's pieces at w: the NLP's cost, its l1 violation, its largest shooting gap.
    f, viol, gap = rt.evaluate(w, p)
    assert f == pytest.approx(float(ca.Function("f", [x, par], [nlp["f"]])(w, p)), rel=1e-12)
    short = np.maximum(prob.lbg - g, 0.0) + np.maximum(g - prob.ubg, 0.0)
    assert viol == pytest.approx(float(np.abs(g[eq]).sum() + short[~eq].sum()), rel=1e-12)
    assert gap == pytest.approx(float(np.abs(g[eq]).max()), rel=1e-12)


@pytest.mark.parametrize("qp", ["condensed", "hpipm", "riccati"])
def test_line_search_decreases_the_merit(qp):
    """From guesses far from the solution (a real call's with the predicted headings moved by up
    to ±3 rad: large gaps where the kinematics' rotation is far from linear), the full step does
    not always decrease the l1 merit; the line search shortens it until Armijo's condition holds, so every
    accepted step decreases the merit (at the penalty the step reports), and a step taken whole
    is the full QP step."""
    prob, p, lbx, ubx, w = _small_case()
    rt = RTISolver(prob, damping=0.1, qp=qp)
    rng = np.random.default_rng(0)
    N = prob.N
    shortened = 0
    for _ in range(12):
        wb = w.copy()
        prob.split(wb)[1][:, 2] += rng.uniform(-3.0, 3.0, N)  # a view: the states' headings
        full = rt.step(wb, p, lbx, ubx, line_search=False)
        res = rt.step(wb, p, lbx, ubx)
        assert res.ok, res.status
        phi0, phi1 = res.merit
        nu = rt.nu
        assert phi0 == pytest.approx(rt.merit(wb, p, nu), rel=1e-12)
        assert phi1 == pytest.approx(rt.merit(res.w, p, nu), rel=1e-12)
        assert phi1 < phi0
        dirn = rt.direction(wb, p, lbx, ubx)
        slope = min(dirn.gtd - nu * dirn.viol, 0.0)  # the merit's directional derivative along d
        assert phi1 <= phi0 + 1e-4 * res.alpha * slope  # Armijo's condition
        if res.alpha < 1.0:
            shortened += 1
            # The twice longer step was refused (the step lengths halve from 1).
            longer = wb + 2.0 * res.alpha * dirn.d
            assert rt.merit(longer, p, nu) > phi0 + 1e-4 * 2.0 * res.alpha * slope
        else:  # the full step (qpOASES hot-starts from the last QP: equal to its tolerance)
            np.testing.assert_allclose(res.w, full.w, rtol=1e-9, atol=1e-9)
    assert shortened > 0  # the backtracking was exercised


@pytest.mark.parametrize("qp", ["condensed", "hpipm", "riccati"])
def test_gap_rule_iterates_and_asks_for_rescue(qp):
    """``iterate``: one full step with an infinite gap tolerance; more steps (up to the budget)
    while the gaps stay above a tolerance below what any step reaches; the rescue asked for
    exactly when the gaps after the last step exceed ``rescue_gap``; each step from the last."""
    prob, p, lbx, ubx, w = _small_case()
    rt = RTISolver(prob, damping=0.1, qp=qp)
    one = rt.iterate(w, p, lbx, ubx, max_iter=3)
    assert one.iterations == 1 and not one.rescue
    # (qpOASES hot-starts from the last QP: the same step to its tolerance)
    np.testing.assert_allclose(one.w, rt.step(w, p, lbx, ubx).w, rtol=1e-9, atol=1e-9)
    three = rt.iterate(w, p, lbx, ubx, max_iter=3, gap_tol=1e-300)
    assert three.iterations == 3 and not three.rescue
    w2 = rt.step(rt.step(w, p, lbx, ubx).w, p, lbx, ubx).w
    np.testing.assert_allclose(three.w, rt.step(w2, p, lbx, ubx, rt.nu).w, rtol=1e-9, atol=1e-9)
    assert three.gap < one.gap  # the extra steps close the linearisation's error
    assert rt.iterate(w, p, lbx, ubx, max_iter=1, rescue_gap=0.5 * one.gap).rescue
    assert not rt.iterate(w, p, lbx, ubx, max_iter=1, rescue_gap=2.0 * one.gap).rescue


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")
def test_compiled_linearisation_equals_the_interpreted(tmp_path, monkeypatch):
    """The linearisation compiled to C gives CasADi's interpreter's numbers (to 1e-12) and so the
    same real-time calls; the library is cached and loaded again without compiling."""
    monkeypatch.setenv("USV_GYM_CACHE", str(tmp_path))
    prob, p, lbx, ubx, w = _small_case(horizon=4)
    plain = RTISolver(prob, damping=0.1)
    fast = RTISolver(prob, damping=0.1, codegen=True)
    assert plain._lin.f.is_a("SXFunction") and not fast._lin.f.is_a("SXFunction")
    libs = list(tmp_path.glob("rti_lin_*.so"))
    assert len(libs) == 1
    for lin in (plain._lin, fast._lin):
        lin.args[0][:] = w
        lin.args[1][:] = p
        assert lin() == 0
    for a, b in zip(plain._lin.res, fast._lin.res):
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12)
    ra = plain.iterate(w, p, lbx, ubx, max_iter=3, gap_tol=1e-300)
    rb = fast.iterate(w, p, lbx, ubx, max_iter=3, gap_tol=1e-300)
    np.testing.assert_allclose(rb.w, ra.w, rtol=1e-10, atol=1e-10)
    mtime = libs[0].stat().st_mtime_ns
    again = compiled(plain._lin.f)
    assert not again.is_a("SXFunction") and libs[0].stat().st_mtime_ns == mtime

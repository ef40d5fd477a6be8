"""Nonlinear model predictive control under the prescribed-performance constraints.

A reference policy beside MBC and ANNC, and the benchmark's ceiling.  Every MPC period
(``NMPCParams.period``, held over several env periods) it solves, by multiple shooting over
``horizon`` intervals::

    min   Σ_k  q_pos ((e_1,k/w_1,k)² + (e_2,k/w_2,k)²) + q_psi (e_3,k/w_3,k)²
             + r_u ‖τ_k/τ_cap‖² + r_du ‖(τ_k - τ_{k-1})/τ_cap‖² + ρ_1 Σ s_k + ρ_2 Σ s_k²
    s.t.  x_{k+1} = F(x_k, τ_k, τ_w)           (eq. (1), RK4, :mod:`baselines.mpc.plant`)
          |τ_u,k| ≤ cap_u,  |τ_r,k| ≤ cap_r     (the actuator, hard)
          (e_i,k + e_low_i(t_k)) / w_i,k - δ + s_i,k ≥ 0,
          (e_up_i(t_k) - e_i,k) / w_i,k - δ + s_i,k ≥ 0,   s ≥ 0   (the bounds (3)-(4), softened)

with ``e = η - η_d`` and ``w_i = (e_low_i + e_up_i)/2`` the band's half-width, so every term is
dimensionless and the constraint reads "the env's margin stays at least δ" (a little room for
what happens between the nodes).  The slack ``s`` is an exact (L1) penalty: whenever an input sequence keeps the
predicted errors inside the tightened band the optimum has ``s = 0``, and when none does a
solve still returns, with the least violation.  The reference and the bounds over the horizon
come from the scenario (``usv_gym``'s own functions, evaluated at the node times).

Two variants:

* **honest** (the default): the model the scenario's controllers believe (``controller_model``),
  the *measured* state, and a disturbance ``τ̂_w`` from an observer on the measured velocities,
  held constant over the horizon.  What a practitioner would deploy.
* **oracle** (``oracle=True``): the true plant, the *true* state and the true future disturbance
  (for a Gauss-Markov load: its state now, with the current forcing held; the later random draws
  are unknowable).  A privileged ceiling, never a fair competitor.

The observer: after each env period ``h`` the nominal model predicts ``ν̂_k`` from the previous
measurement, the applied ``τ`` and ``τ̂_w``; the estimate moves by ``M (ν_k - ν̂_k) / T_obs``, a
first-order lag of time constant ``T_obs`` on the lumped disturbance (load plus model error).

A failed or slow solve (IPOPT's status not a success, or over ``max_cpu_time`` of CPU time, a
deterministic iteration cap ``max_iter`` otherwise bounding the work; after a plan that left the
tightened band, on ``violated_budget`` if one is set) never raises: the
previous plan shifted by one interval is applied instead and ``diagnostics["fallback"]`` says so.
Every solve's wall time is kept in :attr:`NMPC.solve_times`.
"""

from __future__ import annotations

import copy
import math
import time
from typing import Any

import numpy as np

from baselines.mpc import plant as cp
from baselines.mpc.observer import LoadObserver
from baselines.mpc.problem import SLACK_TOL, NMPCParams, Problem, shift_plan
from baselines.policy import checked_read, make_reader
from usv_gym.core import ControllerInput
from usv_gym.disturbances import DisturbanceState, disturbance_force
from usv_gym.dynamics import rotation
from usv_gym.scenarios import Scenario

__all__ = ["NMPCParams", "NMPC"]


class _Privileged:
    """The oracle's view of one vehicle: the engine that simulates it and that vehicle's generator.

    The disturbance does not depend on the actions (its random draws come at fixed times from the
    vehicle's own generator), so its realisation is known in advance: :meth:`record` steps a copy
    of the engine and of the generator with zero actions and keeps the Gauss-Markov state of every
    period; :meth:`force` then gives the true ``τ_w`` at any future time.
    """

    def __init__(self, engine: Any, index: int, rng: Any) -> None:
        self.engine, self.j, self.rng = engine, index, rng
        # The Gauss-Markov state per period, from record() on.
        self.b: np.ndarray | None = None
        self.w: np.ndarray | None = None
        self.scratch = DisturbanceState.zeros(1)

    def state(self) -> np.ndarray:
        e, j = self.engine, self.j
        return np.concatenate([e.eta[j], e.nu[j]])

    def record(self, steps: int) -> None:
        e, j = self.engine, self.j
        d, sc = e.dist, self.scratch
        for name in ("G", "c", "amp", "omega", "phase", "gm_T"):
            getattr(sc, name)[0] = getattr(d, name)[j]
        self.dt = float(e.dt[j])
        self.k0 = int(e.k[j])
        if not d.gm_active[j]:  # deterministic: the current arrays are the whole future
            self.b, self.w = d.gm_b[j][None].copy(), d.gm_w[j][None].copy()
            return
        copy_engine = copy.deepcopy(e)
        rng = self.rng() if callable(self.rng) else self.rng
        rngs = [copy.deepcopy(rng)] * copy_engine.n
        active = np.zeros(copy_engine.n, dtype=np.bool_)
        active[j] = True
        zero = np.zeros((copy_engine.n, 2))
        self.b, self.w = np.empty((steps, 3)), np.empty((steps, 3))
        for k in range(steps):
            self.b[k] = copy_engine.dist.gm_b[j]
            self.w[k] = copy_engine.dist.gm_w[j]
            copy_engine.step(zero, rngs, active)

    def force(self, t: float, out: np.ndarray) -> None:
        """The true ``τ_w(t)`` into ``out`` (3,), for ``t`` at or after the recording's start."""
        assert self.b is not None and self.w is not None, "record() comes first"
        k = min(max(int(math.floor(t / self.dt + 1e-9)) - self.k0, 0), self.b.shape[0] - 1)
        sc = self.scratch
        sc.gm_b[0] = self.b[k]
        sc.gm_w[0] = self.w[k]
        s = t - (self.k0 + k) * self.dt
        disturbance_force(out, 0, t, s, sc.G, sc.c, sc.amp, sc.omega, sc.phase, sc.gm_T, sc.gm_b, sc.gm_w)


def reference_states(s: Scenario, t: np.ndarray) -> np.ndarray:
    """The states (n, 6) of a hull on ``s``'s reference at the times ``t``: the pose ``η_d`` and
    the body-frame velocity ``ν = R(ψ_d)ᵀ η̇_d`` (eq. (1)'s kinematics, ``η̇ = R(ψ) ν``, inverted)."""
    rv = s.reference.evaluate(np.asarray(t, dtype=float))
    nu = np.einsum("nji,nj->ni", rotation(rv.eta[:, 2]), rv.deta)  # J(ψ_d)ᵀ η̇_d
    return np.hstack([rv.eta, nu])


def privileged(env: Any) -> list[_Privileged]:
    """The oracle's view of every vehicle of ``env`` (a usv_gym env, its native vector env, the
    SB3 adapter of it, or an SB3 ``VecEnv`` of single envs)."""
    base = getattr(env, "unwrapped", env)
    if hasattr(base, "venv"):  # the SB3 adapter of the native vector env
        base = base.venv
    eng = getattr(base, "engine", None)
    if eng is not None and hasattr(base, "np_random") and eng.n == 1:  # the single env
        return [_Privileged(eng, 0, lambda: base.np_random)]
    if eng is not None and hasattr(base, "rngs"):  # the native vector env
        return [_Privileged(eng, i, lambda i=i: base.rngs[i]) for i in range(eng.n)]
    if hasattr(env, "envs"):  # an SB3 DummyVecEnv of single envs
        return [p for e in env.envs for p in privileged(e)]
    raise ValueError(f"NMPC(oracle=True) needs a usv_gym env (it reads the true state), got {type(env).__name__}")


class NMPC:
    """Nonlinear MPC with the prescribed-performance bounds as soft state constraints.

    An SB3-style reference policy (``predict``), reading the env through the same path as MBC and
    ANNC (:func:`baselines.policy.read_env`); works on the single env, an SB3 ``VecEnv`` of them
    and the native vector env (one NLP solve per vehicle per MPC period).

    Parameters
    ----------
    env : the env to control (read for the measurement and the scenarios).
    params : :class:`NMPCParams`.
    oracle : privileged ceiling: true model, true state, true future disturbance.

    Examples
    --------
    >>> import gymnasium as gym, usv_gym
    >>> env = gym.make("UnderactuatedUSV-v0", scenario="cybership-lab")
    >>> obs, info = env.reset(seed=0)
    >>> mpc = NMPC(env)
    >>> action, _ = mpc.predict(obs)
    >>> bool(abs(action).max() <= 1), mpc.diagnostics["fallback"].tolist()
    (True, [False])
    """

    def __init__(self, env: Any, params: NMPCParams | None = None, *, oracle: bool = False) -> None:
        self.params = p = NMPCParams() if params is None else params
        if not isinstance(p, NMPCParams):
            raise ValueError(f"params must be an NMPCParams, got {p!r}")
        if not isinstance(oracle, bool):
            raise ValueError(f"oracle must be a bool, got {oracle!r}")
        self.env = env
        self.oracle = oracle
        self.name = "NMPC-oracle" if oracle else "NMPC"
        self._read = make_reader(env)
        self._truth = privileged(env) if oracle else None
        self._problems: dict[tuple[float, int], Problem] = {}
        self.rti_solvers: dict[tuple[float, int], Any] = {}  # the real-time iteration's solver per problem (rti)
        self._scenarios: list[Scenario] | None = None
        self.solve_times: list[float] = []  # every solve of this policy, s
        self.status_log: list[str] = []  # every solve's return status
        self.n_solves = 0
        self.n_fallbacks = 0
        self.n_rescues = 0  # real-time calls handed to IPOPT (NMPCParams.rti_rescue_gap)
        self._n = 0
        self.observer = LoadObserver(0, p.observer_time_constant)

    # -- per-vehicle state -------------------------------------------------------------------------
    def _setup(self, scenarios: list[Scenario]) -> None:
        n = len(scenarios)
        if (
            self._scenarios is not None
            and len(self._scenarios) == n
            and all(a is b for a, b in zip(self._scenarios, scenarios))
        ):
            return
        self._scenarios = list(scenarios)
        self._n = n
        self.hold = np.array([max(1, round(self.params.period / s.dt)) for s in scenarios], dtype=np.int64)
        self.cap = np.array([s.actuator.cap for s in scenarios], dtype=float)
        self.scale = np.array([s.actuator.scale for s in scenarios], dtype=float)
        self.observer = LoadObserver(n, self.params.observer_time_constant)
        self.reset()

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Forget plans, warm starts and observer states (all vehicles, or those in ``mask``)."""
        n = self._n
        idx = range(n) if mask is None else np.flatnonzero(mask)
        if mask is None:
            self.tau = np.zeros((n, 2))
            self.plan: list[np.ndarray | None] = [None] * n
            self.warm: list[dict | None] = [None] * n
            self.plan_step = np.zeros(n, dtype=np.int64)
            self.observer.reset()
            self.last_status = ["" for _ in range(n)]
            self.last_time = np.zeros(n)
            self.fallback = np.zeros(n, dtype=bool)
            self.slack = np.zeros(n)
            self.cold_left = np.zeros(n, dtype=np.int64)  # calls of the cold start still to come (rti)
            return
        self.observer.reset(mask)
        for i in idx:
            self.tau[i] = 0.0
            self.plan[i] = None
            self.warm[i] = None
            self.plan_step[i] = 0
            self.fallback[i] = False
            self.slack[i] = 0.0
            self.cold_left[i] = 0

    def set_params(self, params: NMPCParams) -> None:
        """Solve with ``params`` from the next MPC call on (e.g. another budget or weights).

        The problems are rebuilt with the new solver settings; plans, warm starts and observer
        states are kept, so the problem's shape (``horizon``, ``period``, ``substeps``) must stay.
        """
        if not isinstance(params, NMPCParams):
            raise ValueError(f"params must be an NMPCParams, got {params!r}")
        for n in ("horizon", "period", "substeps"):
            if getattr(params, n) != getattr(self.params, n):
                raise ValueError(f"set_params keeps the problem's shape: {n} is {getattr(self.params, n)!r}, "
                                 f"got {getattr(params, n)!r}")  # fmt: skip
        self.params = params
        self.observer.time_constant = params.observer_time_constant
        self._problems.clear()
        self.rti_solvers.clear()

    #: The first interval's cost: ``None`` (effort and rate, the tracking NMPC) or the weight of its
    #: distance to a proposed input (:class:`baselines.mpc.filter.SafetyFilter`).
    _proposal_weight: float | None = None

    def _u_last(self, i: int) -> np.ndarray:
        """The input the first interval's rate term is measured from: the one applied last."""
        return self.tau[i]

    def _problem(self, s: Scenario) -> Problem:
        h = float(round(self.params.period / s.dt) * s.dt)
        key = (h, self.params.substeps)
        if key not in self._problems:
            self._problems[key] = Problem(h, self.params, self._proposal_weight)
            if self.params.solver == "rti":  # built with the problem, not inside the first real-time call
                # Imported here: the real-time iteration adds about 0.5 s of imports (scipy.sparse,
                # threadpoolctl, qpOASES' interface) that IPOPT's path never needs (measured: import
                # of this module 1.55 s alone, 2.08 s with rti; best of 3, 2-core machine, loaded).
                from baselines.mpc.rti import rti_solver

                rti_solver(self, self._problems[key])
        return self._problems[key]

    @property
    def d_hat(self) -> np.ndarray:
        """The observer's load estimates (n, 3), N, N, N·m (:class:`baselines.mpc.observer.LoadObserver`)."""
        return self.observer.d_hat

    # -- one solve ---------------------------------------------------------------------------------
    def _horizon_data(self, i: int, t0: float, s: Scenario, prob: Problem, h: float):
        N, nt = prob.N, prob.nt
        tn = t0 + h * np.arange(1, N + 1)
        rv = s.reference.evaluate(tn)
        ref = rv.eta
        b = s.bounds.evaluate(tn)
        # The course of the reference path; where it stands still, its heading.
        moving = np.hypot(rv.deta[:, 0], rv.deta[:, 1]) > 1e-6
        chi = np.where(moving, np.arctan2(rv.deta[:, 1], rv.deta[:, 0]), ref[:, 2])
        chi = ref[:, 2] + np.angle(np.exp(1j * (chi - ref[:, 2])))  # nearest to ψ_d, no 2π jumps
        offsets = cp.stage_offsets(h, prob.ns)
        if self.oracle:
            assert self._truth is not None  # set when oracle
            truth = self._truth[i]
            tw = np.empty((N * nt, 3))
            for k in range(N):
                for m in range(nt):
                    truth.force(t0 + k * h + offsets[m], tw[k * nt + m])
        else:
            tw = np.tile(self.d_hat[i], (N * nt, 1))
        return ref, chi, b.low, b.up, tw

    def _solve(self, i: int, x0: np.ndarray, t0: float, s: Scenario) -> None:
        prob = self._problem(s)
        h = float(round(self.params.period / s.dt) * s.dt)
        model = s.vessel if self.oracle else s.controller_model
        ref, chi, low, up, tw = self._horizon_data(i, t0, s, prob, h)
        u_last = self._u_last(i)
        par = prob.pack(x0, model.packed(), ref, chi, low, up, tw, u_last, self.cap[i])
        N = prob.N
        lbx, ubx = prob.lbx.copy(), prob.ubx.copy()
        lbx[: 2 * N] = -np.tile(self.cap[i], N)
        ubx[: 2 * N] = np.tile(self.cap[i], N)
        warm = self.warm[i]
        rti = self.params.solver == "rti"
        if warm is None:
            U0 = np.tile(self.tau[i], (N, 1))  # the input applied last (a filter's proposal may lead far off)
            if rti and self.params.rti_cold_guess == "reference":
                # On the reference path at its speed: the first QP closes the gaps to it, where a
                # rollout from the initial errors may run far outside the band over the horizon.
                X0 = reference_states(s, t0 + h * np.arange(1, N + 1))
            else:  # the rollout of the current input held, so the guess obeys the model
                X0, x = np.empty((N, 6)), x0
                nt = prob.nt
                for k in range(N):
                    x = np.asarray(prob.F(x, U0[k], model.packed(), tw[k * nt : (k + 1) * nt].T)).ravel()
                    X0[k] = x
            if rti:
                self.cold_left[i] = self.params.rti_cold_calls
            e = X0[:, :3] - ref
            w_half = 0.5 * (low + up)
            S0 = np.maximum(0.0, prob.margins[:, None] - np.minimum(e + low, up - e) / w_half)
            args = {"x0": np.concatenate([U0.ravel(), X0.ravel(), S0.ravel()])}
        else:
            args = warm
        # The last plan left the tightened band: this solve is a minimum-violation problem, on the
        # smaller budget.
        solver = prob.solver_violated if self.slack[i] > SLACK_TOL else prob.solver
        start = time.perf_counter()
        try:
            rescue = False
            if rti:  # SQP steps (baselines.mpc.rti); the episode's first calls a cold start
                from baselines.mpc.rti import rti_solve  # imported when the solver was built, above

                left = int(self.cold_left[i])
                res = rti_solve(self, prob, par, lbx, ubx, args["x0"], cold=left > 0, defer=left > 1)
                ok, status, w, sol = res.ok, res.status, res.w, None
                if left > 0:
                    status += " (cold start)"
                    self.cold_left[i] = 0 if res.converged or res.rescue else left - 1
                rescue = res.rescue
                if rescue:
                    self.n_rescues += 1
            if not rti or rescue:
                sol = solver(p=par, lbx=lbx, ubx=ubx, lbg=prob.lbg, ubg=prob.ubg, **args)
                status = ("rescued: " if rescue else "") + solver.stats().get("return_status", "")
                ok = bool(solver.stats().get("success", False))
                w = np.asarray(sol["x"]).ravel()
                ok = ok and bool(np.isfinite(w).all())
        except RuntimeError as exc:  # CasADi raises on evaluation errors inside the solver
            ok, status, w, sol = False, f"error: {exc}".splitlines()[0][:120], None, None
        elapsed = time.perf_counter() - start
        self.solve_times.append(elapsed)
        self.last_time[i] = elapsed
        self.last_status[i] = status
        self.status_log.append(status)
        self.n_solves += 1
        if ok:
            assert w is not None  # ok only with a solution
            U, X, S = prob.split(w)
            # IPOPT may sit a hair outside a bound (its bound relaxation): the actuator's word is final.
            self.plan[i] = np.clip(U, -self.cap[i], self.cap[i])
            self.plan_step[i] = 0
            self.fallback[i] = False
            self.slack[i] = float(S.max())
            # Warm start of the next solve: the primal solution shifted by one interval (last
            # repeated) and the multipliers as they are (the real-time iteration keeps none).
            self.warm[i] = nxt = {"x0": shift_plan(prob, w)}
            if sol is not None:
                nxt.update(lam_x0=np.asarray(sol["lam_x"]).ravel(), lam_g0=np.asarray(sol["lam_g"]).ravel())
        else:
            self.n_fallbacks += 1
            self.fallback[i] = True
            if warm is not None:  # the last good solution, shifted once more, primal only
                self.warm[i] = {"x0": shift_plan(prob, warm["x0"])}
            if self.plan[i] is not None:
                self.plan_step[i] += 1
            # else: no plan yet; the current input is held.

    # -- the policy interface ----------------------------------------------------------------------
    def step(
        self, ci: ControllerInput, scenarios: list[Scenario], episode_start: np.ndarray | None = None
    ) -> np.ndarray:
        """Physical ``τ`` (N, 2) for the measurement ``ci``, solving where an MPC period starts."""
        self._setup(scenarios)
        n = self._n
        if ci.t.shape != (n,):
            raise ValueError(f"{self.name}: the measurement has {ci.t.shape[0]} vehicles, the env {n}")
        start = ci.t == 0.0
        if episode_start is not None:
            start = start | np.asarray(episode_start, dtype=bool).reshape(n)
        if start.any():
            self.reset(start)
            if self.oracle:  # the true disturbance of the new episode, to its end and a horizon more
                assert self._truth is not None  # set when oracle
                for j in np.flatnonzero(start):
                    s = scenarios[j]
                    self._truth[j].record(s.horizon_steps + self.params.horizon * int(self.hold[j]) + 1)
        for i, s in enumerate(scenarios):
            if not self.oracle:
                self.observer.update(i, ci, s)
            k = int(round(ci.t[i] / s.dt))
            if k % self.hold[i] == 0:
                if self.oracle:
                    assert self._truth is not None  # set when oracle
                    x0 = self._truth[i].state()
                else:
                    x0 = np.concatenate([ci.eta[i], ci.nu[i]])
                self._solve(i, x0, float(ci.t[i]), s)
                plan = self.plan[i]
                if plan is not None:
                    self.tau[i] = plan[min(self.plan_step[i], plan.shape[0] - 1)]
        return self.tau.copy()

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3's policy interface: the normalised action for the env's current measurement.

        The observation is checked like MBC's and ANNC's (the env's shape, real and finite) before
        anything changes; the state and time are read through :func:`baselines.policy.read_env`.
        """
        ci, scenarios, start = checked_read(self._read, observation, episode_start)
        tau = self.step(ci, scenarios, start)
        action = np.clip(tau / self.scale, -1.0, 1.0).astype(np.float32)
        if np.asarray(observation).ndim == 1:
            return action[0], state
        return action, state

    @property
    def diagnostics(self) -> dict[str, Any]:
        """Of the last call: ``tau`` (N, 2), ``fallback`` (N,) whether the last solve failed and
        the shifted plan was used, ``status`` (IPOPT's return status, or the real-time step's),
        ``solve_time`` (s), ``max_slack`` (largest band slack of the last plan; > 0: the plan
        leaves the tightened band), ``d_hat`` (N, 3) the observer's load estimate (honest variant)."""
        if self._n == 0:
            return {}
        return {
            "tau": self.tau.copy(),
            "fallback": self.fallback.copy(),
            "status": list(self.last_status),
            "solve_time": self.last_time.copy(),
            "max_slack": self.slack.copy(),
            "d_hat": self.d_hat.copy(),
        }

    def solve_time_stats(self) -> dict[str, float]:
        """Median, p95 and max of every solve's wall time so far (s), and the number of solves."""
        t = np.asarray(self.solve_times)
        if t.size == 0:
            return {"n": 0, "median": math.nan, "p95": math.nan, "max": math.nan}
        return {"n": int(t.size), "median": float(np.median(t)), "p95": float(np.percentile(t, 95)),
                "max": float(t.max())}  # fmt: skip

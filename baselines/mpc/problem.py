"""The NMPC's problem: its parameters (:class:`NMPCParams`) and the multiple-shooting NLP over the
horizon (:class:`Problem`), built once per controller from the scenario's model and solved by
IPOPT (:mod:`baselines.mpc.policy`) or by the real-time iteration (:mod:`baselines.mpc.rti`), the
one formulation both use.  The formulation is described in :mod:`baselines.mpc.policy`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from baselines.mpc import plant as cp
from usv_gym import _validate as _v

__all__ = ["NMPCParams", "SLACK_TOL"]

#: A plan whose largest band slack exceeds this leaves the tightened band.
SLACK_TOL = 1e-6


@dataclass(frozen=True)
class NMPCParams:
    """Horizon, weights, constraint handling and solver settings of :class:`NMPC`.

    The defaults hold the paper's scenario, its degraded variants and the lab ship under the true
    model (the oracle); the period is rounded to a whole number of env periods.
    """

    horizon: int = 30  # shooting intervals
    period: float = 0.1  # s, MPC period = shooting interval; the input is held over it
    substeps: int = 2  # RK4 steps per interval in the prediction model
    q_position: float = 1.0  # weight of (e_i / w_i)^2, i = 1, 2
    # Weight of (e_3 / w_3)^2.  Zero by default: where the heading band is asymmetric (the paper's
    # is (-3.2, 0.05) rad once it has shrunk) e_3 = 0 lies on the band's edge, and an
    # underactuated hull that must follow the path cannot hold its heading at ψ_d anyway; a pull
    # towards it drives the heading onto the bound.  The band constraint alone keeps e_3 inside.
    q_heading: float = 0.0
    q_course: float = 0.0  # weight of the heading's misalignment with χ_d, the reference's course
    reverse: bool = True  # the course term is (1 - cos 2(ψ - χ_d))/2: going astern is as good
    q_terminal: float = 5.0  # extra factor on the last node's tracking terms
    r_effort: float = 1e-3  # weight of (τ / τ_cap)^2
    r_rate: float = 1e-2  # weight of (Δτ / τ_cap)^2
    slack_l1: float = 1e3  # exact penalty on the band slack
    slack_l2: float = 1e2
    tighten: float = 0.05  # δ: the predicted margin (as the env reports it) is kept at or above δ
    # δ_N, the margin kept at the horizon's last node (None: δ), with δ ramping linearly to it
    # over the horizon.  A wider margin at the end makes each plan finish where there is room to
    # go on: the safety filter, which has no tracking term to keep the ship inside, uses it so
    # that its backup plans do not ride the band's edge into states no later plan can hold.
    terminal_tighten: float | None = None
    observer_time_constant: float = 0.5  # s, T_obs (honest variant)
    max_iter: int = 300  # IPOPT iterations; a cold start from a hard state may need a few hundred
    max_cpu_time: float = 5.0  # s of CPU time; IPOPT stops there and the solve counts as failed
    # (IPOPT iterations, CPU s) of a solve started while the last plan left the tightened band, or
    # None: the full budget.  Such a minimum-violation problem often does not converge, so a short
    # budget saves time where no input can keep the band (the feasibility tool uses one after a
    # certificate); it is off by default because where recovery is possible the short solves can
    # keep failing, and a controller that applies its shifted plan over and over never recovers.
    violated_budget: tuple[int, float] | None = None
    tol: float = 1e-6
    # "ipopt": every call solved to convergence.  "rti": the real-time iteration of
    # baselines.mpc.rti, one Gauss-Newton SQP step per call from the shifted last solution, with a
    # merit line search (an episode's first calls from a cold start, below); a few ms instead of
    # tens, the plan one step behind the exact optimum.
    solver: str = "ipopt"
    rti_damping: float = 0.1  # Levenberg-Marquardt term of the RTI's QP (its inputs scaled by the cap)
    # The RTI's SQP iterations per call at most: another is taken while the last step was
    # shortened by the line search or left a shooting gap (the linearisation's error over the
    # step) above rti_gap_tol.
    rti_max_iter: int = 3
    # The real-time mode's cold start, instead of an IPOPT solve: the first call of an episode
    # starts from rti_cold_guess, "reference" (the nodes on the reference path at its speed, the
    # input held: shooting gaps the first QP closes; 17 SQP iterations to the gap rule on the
    # paper's first call, where the rollout needs 51) or "rollout" (the current input held, rolled
    # out: no gaps, but far from the band on the paper's first call).  The first rti_cold_calls
    # calls of an episode may each take up to rti_cold_iter steps by the same rule, and no call
    # among them but the last is rescued by IPOPT for its gaps alone (a failed step still is): the
    # plan converges over the episode's first periods, each call costing a few iterations.
    rti_cold_guess: str = "reference"
    rti_cold_iter: int = 8
    rti_cold_calls: int = 3
    rti_gap_tol: float = 0.05
    # A call whose steps fail, or leave a gap above this after rti_max_iter, is solved by IPOPT
    # from the shifted last solution (the plan has moved where the linearisation is not to be
    # trusted); math.inf: never, the shifted plan is applied where a step fails.
    rti_rescue_gap: float = 0.2
    # The RTI's linearisation compiled to C by the system's compiler at first use (about a minute
    # for the default horizon, then cached; see baselines.mpc.rti.compiled), else interpreted.
    rti_codegen: bool = True
    # The RTI's QP, kept in stages (baselines.mpc.ocp_qp; needs a C compiler at first use, a few
    # seconds) and solved by "riccati", the project's interior-point method for these stage sizes
    # (riccati_qp.c), or by "hpipm", HPIPM's (both with HPIPM's robust mode behind them); or
    # "condensed", the states eliminated and the dense QP solved by qpOASES (the fallback where
    # the stage QP cannot be built).
    rti_qp: str = "riccati"

    def __post_init__(self) -> None:
        o = "NMPCParams"
        for n in ("horizon", "substeps", "max_iter", "rti_max_iter", "rti_cold_iter", "rti_cold_calls"):
            v = getattr(self, n)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{o}.{n} must be an int >= 1, got {v!r}")
        for n in ("period", "observer_time_constant", "max_cpu_time", "tol", "slack_l1"):
            _v.positive(o, n, getattr(self, n))
        if self.solver not in ("ipopt", "rti"):
            raise ValueError(f"{o}.solver must be 'ipopt' or 'rti', got {self.solver!r}")
        _v.positive(o, "rti_damping", self.rti_damping, allow_zero=True)
        if self.rti_qp not in ("riccati", "hpipm", "condensed"):
            raise ValueError(f"{o}.rti_qp must be 'riccati', 'hpipm' or 'condensed', got {self.rti_qp!r}")
        if self.rti_cold_guess not in ("reference", "rollout"):
            raise ValueError(f"{o}.rti_cold_guess must be 'reference' or 'rollout', got {self.rti_cold_guess!r}")
        if not isinstance(self.rti_codegen, bool):
            raise ValueError(f"{o}.rti_codegen must be a bool, got {self.rti_codegen!r}")
        for n in ("rti_gap_tol", "rti_rescue_gap"):
            v = getattr(self, n)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v) or v <= 0:
                raise ValueError(f"{o}.{n} must be a number > 0 (math.inf allowed), got {v!r}")
        for n in ("q_position", "q_heading", "q_course", "q_terminal", "r_effort", "r_rate", "slack_l2"):
            _v.positive(o, n, getattr(self, n), allow_zero=True)
        vb = self.violated_budget
        if vb is not None and not (
            isinstance(vb, tuple) and len(vb) == 2 and isinstance(vb[0], int) and not isinstance(vb[0], bool)
            and vb[0] >= 1 and isinstance(vb[1], (int, float)) and vb[1] > 0
        ):  # fmt: skip
            raise ValueError(f"{o}.violated_budget must be (iterations >= 1, CPU seconds > 0) or None, got {vb!r}")
        for n in ("tighten", "terminal_tighten"):
            v = getattr(self, n)
            if v is None and n == "terminal_tighten":
                continue
            t = _v.finite(o, n, v)
            if not 0.0 <= t < 1.0:
                raise ValueError(f"{o}.{n} must be in [0, 1), got {v!r}")

    def margins(self) -> np.ndarray:
        """δ_k, k = 1 … N: the margin each node of the horizon keeps (``tighten`` ramping to
        ``terminal_tighten``)."""
        end = self.tighten if self.terminal_tighten is None else self.terminal_tighten
        return np.linspace(self.tighten, end, self.horizon) if self.horizon > 1 else np.array([end])


def _stage_functions(p: NMPCParams) -> tuple[ca.Function, ca.Function]:
    """The cost and band constraint of one node, the pieces both the NLP (:class:`Problem`) and the
    structured real-time QP (:mod:`baselines.mpc.ocp_qp`) are assembled from.

    ``stage_cost(x, u, u_last, s, ref, chi, low, up, cap, w_track, w_input, w_rate, w_slack)``: the
    node's tracking terms (weight ``w_track``: 1, ``q_terminal`` on the last node), the effort of
    the input ``u`` (weight ``w_input``), its change from ``u_last`` (weight ``w_rate``: ``r_rate``;
    in the safety filter's first interval, ``u_last`` is the proposal and ``w_rate`` the
    proposal's weight) and the exact penalty of the node's band slack ``s`` (weight ``w_slack``);
    ``band(x, s, ref, low, up, delta)``: the six rows (lower, then upper bound) that must stay
    ``>= 0``, the env's margin kept at or above ``delta`` (the node's δ_k, :meth:`NMPCParams.margins`).
    """
    x, u, u_last, s = ca.SX.sym("x", 6), ca.SX.sym("u", 2), ca.SX.sym("u_last", 2), ca.SX.sym("s", 3)
    ref, chi, low, up = ca.SX.sym("ref", 3), ca.SX.sym("chi"), ca.SX.sym("low", 3), ca.SX.sym("up", 3)
    cap = ca.SX.sym("cap", 2)
    wt, wu, wr, ws = ca.SX.sym("w_track"), ca.SX.sym("w_input"), ca.SX.sym("w_rate"), ca.SX.sym("w_slack")
    q = ca.vertcat(p.q_position, p.q_position, p.q_heading)
    e = x[:3] - ref
    w = 0.5 * (low + up)
    dpsi = x[2] - chi
    course = 0.5 * (1.0 - ca.cos(2.0 * dpsi)) if p.reverse else 1.0 - ca.cos(dpsi)
    cost = wt * (ca.sum1(q * (e / w) ** 2) + p.q_course * course)
    cost += wu * p.r_effort * ca.sumsqr(u / cap) + wr * ca.sumsqr((u - u_last) / cap)
    cost += ws * (p.slack_l1 * ca.sum1(s) + p.slack_l2 * ca.sumsqr(s))
    # The env's margin, min(e + e_low, e_up - e) / w, kept at or above δ.
    delta = ca.SX.sym("delta")
    rows = ca.vertcat((e + low) / w - delta + s, (up - e) / w - delta + s)
    stage_cost = ca.Function("stage_cost", [x, u, u_last, s, ref, chi, low, up, cap, wt, wu, wr, ws], [cost])
    return stage_cost, ca.Function("band", [x, s, ref, low, up, delta], [rows])


class Problem:
    """The multiple-shooting NLP for one (interval, substeps, horizon) and its solver.

    ``proposal_weight``: the safety filter's problem (:class:`baselines.mpc.filter.SafetyFilter`):
    the parameter ``u_prev`` is the proposed input, and the first interval's input costs its
    distance to it, ``proposal_weight ‖(τ_0 - τ_prop) / τ_cap‖²``, instead of its effort and rate.
    """

    def __init__(self, h: float, p: NMPCParams, proposal_weight: float | None = None) -> None:
        N, ns = p.horizon, p.substeps
        self.params = p
        self.margins = p.margins()
        self.proposal_weight = proposal_weight
        #: Per interval k: the weights (effort, rate) of its input in the stage cost.
        self.input_weights = np.tile([1.0, p.r_rate], (N, 1))
        if proposal_weight is not None:
            self.input_weights[0] = (0.0, float(proposal_weight))
        self.N, self.ns, self.nt = N, ns, 2 * ns + 1
        self.F = F = cp.period_function(h, ns, sampled=True)
        self.stage_cost, self.band = _stage_functions(p)
        U = ca.SX.sym("U", 2, N)
        X = ca.SX.sym("X", 6, N)  # nodes 1..N
        S = ca.SX.sym("S", 3, N)
        x0 = ca.SX.sym("x0", 6)
        P = ca.SX.sym("P", 19)
        REF = ca.SX.sym("REF", 3, N)
        CHI = ca.SX.sym("CHI", 1, N)
        LOW = ca.SX.sym("LOW", 3, N)
        UP = ca.SX.sym("UP", 3, N)
        TW = ca.SX.sym("TW", 3, self.nt * N)
        u_prev = ca.SX.sym("u_prev", 2)
        cap = ca.SX.sym("cap", 2)
        J: ca.SX | int = 0
        g = []
        x, u_last = x0, u_prev
        for k in range(N):
            xn = F(x, U[:, k], P, TW[:, k * self.nt : (k + 1) * self.nt])
            g.append(X[:, k] - xn)
            g.append(self.band(X[:, k], S[:, k], REF[:, k], LOW[:, k], UP[:, k], self.margins[k]))
            wk = p.q_terminal if k == N - 1 else 1.0
            wu, wr = self.input_weights[k]
            J += self.stage_cost(X[:, k], U[:, k], u_last, S[:, k], REF[:, k], CHI[0, k], LOW[:, k], UP[:, k], cap,
                                 wk, wu, wr, 1.0)  # fmt: skip
            x, u_last = X[:, k], U[:, k]
        w_all = ca.vertcat(ca.vec(U), ca.vec(X), ca.vec(S))
        par = ca.vertcat(x0, P, ca.vec(REF), ca.vec(CHI), ca.vec(LOW), ca.vec(UP), ca.vec(TW), u_prev, cap)
        self.n_w, self.n_par = w_all.shape[0], par.shape[0]
        # Per interval: 6 shooting equalities, then 6 band inequalities (lower and upper bound).
        self.lbg = np.zeros(12 * N)
        self.ubg = np.tile(np.r_[np.zeros(6), np.full(6, np.inf)], N)
        nlp: dict[str, Any] = {"x": w_all, "p": par, "f": J, "g": ca.vertcat(*g)}
        self.nlp = nlp  # the symbolic problem, for solvers other than IPOPT (baselines.mpc.rti)
        opts: dict[str, Any] = {
            "ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
            "ipopt.max_iter": p.max_iter, "ipopt.max_cpu_time": p.max_cpu_time, "ipopt.tol": p.tol,
            "ipopt.acceptable_tol": 1e-4, "ipopt.warm_start_init_point": "yes",
            "ipopt.warm_start_bound_push": 1e-6, "ipopt.warm_start_mult_bound_push": 1e-6,
            "ipopt.mu_init": 1e-3,
        }  # fmt: skip
        self.solver = ca.nlpsol("nmpc", "ipopt", nlp, opts)
        self.solver_violated = self.solver
        if p.violated_budget is not None:
            short = {**opts, "ipopt.max_iter": min(p.max_iter, p.violated_budget[0]),
                     "ipopt.max_cpu_time": min(p.max_cpu_time, float(p.violated_budget[1]))}  # fmt: skip
            self.solver_violated = ca.nlpsol("nmpc_violated", "ipopt", nlp, short)
        # Variable bounds: the inputs by the actuator (filled per call), the states free, s >= 0.
        self.lbx = np.concatenate([np.full(2 * N, -np.inf), np.full(6 * N, -np.inf), np.zeros(3 * N)])
        self.ubx = np.full(self.n_w, np.inf)

    def pack(self, x0, P, ref, chi, low, up, tw, u_prev, cap) -> np.ndarray:
        # Row k of each (N, 3) array is column k of its symbol: row-major ravel = casadi's vec.
        return np.concatenate([x0, P, ref.ravel(), chi, low.ravel(), up.ravel(), tw.ravel(), u_prev, cap])

    def split(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        N = self.N
        U = w[: 2 * N].reshape(N, 2)
        X = w[2 * N : 8 * N].reshape(N, 6)
        S = w[8 * N :].reshape(N, 3)
        return U, X, S


def shift_plan(prob: Problem, w: np.ndarray) -> np.ndarray:
    """A primal vector moved one interval ahead (the last interval repeated)."""
    U, X, S = prob.split(w)
    return np.concatenate([np.vstack([a[1:], a[-1:]]).ravel() for a in (U, X, S)])

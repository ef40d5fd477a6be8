"""Real-time iteration for :class:`baselines.mpc.NMPC`: one SQP step per MPC call (more where needed).

IPOPT solves the multiple-shooting NLP of :mod:`baselines.mpc` to convergence at every call
(tens of interior-point iterations).  Between two MPC calls the problem hardly changes: the
solution of the last call, shifted one interval, is already close to the new one.  The real-time
iteration (Diehl, Bock & Schlöder's scheme) therefore takes a single sequential-quadratic-
programming step from that shifted guess ``w̄``:

* **linearise** the NLP at ``w̄`` (one CasADi call: the constraints ``g``, their Jacobian, the
  gradient and Hessian of the cost ``f``).  The cost is a sum of squares of quantities that are
  linear in the decision variables (the band-normalised errors, the efforts and their rates,
  the slacks), so its own Hessian is the Gauss-Newton one; the curvature of the dynamics is
  left out, as Gauss-Newton does, which keeps the QP convex;
* **solve** the QP of that linearisation.  By default it is kept in its stages
  (:class:`baselines.mpc.ocp_qp.StageQP`: one compiled call linearises every stage) and solved
  by the project's Riccati interior point (``riccati_qp.c``; ``qp="hpipm"``: by HPIPM), in time
  linear in the horizon.  With ``qp="condensed"`` the states are condensed out instead: the
  shooting equalities ``X_k = F(X_{k-1}, τ_k)`` linearised read ``E_x ΔX + E_z ΔZ = -g_eq`` with
  ``E_x`` unit lower block-triangular, so ``ΔX = M ΔZ + a`` by one triangular solve, and the QP
  is left in ``Z = (τ, s)`` only (inputs and band slacks, 5 per interval), dense, solved by
  qpOASES (an active-set method, from CasADi's wheel).  Either way the input bounds stay hard in
  the QP, so the applied inputs are always inside the actuator's limits;
* **globalise** the step: a backtracking line search on the l1 merit function (the cost plus
  ``ν`` times the shooting gaps and the band rows' shortfall, Nocedal & Wright §18.3) shortens
  it where the full step would not decrease that merit.

Every number comes from ``Problem.nlp``, the very problem IPOPT solves, so the two modes cannot
drift apart: iterated on a fixed problem the step ends at an optimum IPOPT accepts, at IPOPT's
optimal cost (tested).  Applied once per call it tracks the moving optimum, one step behind.

A call (:meth:`RTISolver.iterate`, with ``NMPCParams.rti_max_iter``, ``rti_gap_tol``,
``rti_rescue_gap``) takes one step, and more, up to the budget, while the last one was shortened
by the line search or left a shooting gap ``max |X_k - F(X_{k-1}, τ_k)|`` above ``rti_gap_tol``:
the QP closes the linearised gaps exactly, so what is left is the linearisation's error over the
step, the sign that the plan has moved where one Gauss-Newton step does not describe the ship
(after a sudden change, or while the plan drifts; left alone, such drift grows over the calls
until the plan diverges).  If a step fails, or the gaps are still above ``rti_rescue_gap`` after
the last step, the call is **rescued**: solved by IPOPT from the shifted last solution
(``status`` "rescued: ..."; counted in ``NMPC.n_rescues``), and only if IPOPT fails too is the
previous plan shifted applied (``diagnostics["fallback"]``, as on the IPOPT path).  A step fails
on a non-finite linearisation, a QP its solver cannot solve (tried once more from the guess's inputs
rolled out from the measured state), or no step length passing the line search.

The trade-off, in :class:`baselines.mpc.NMPC` (``NMPCParams(solver="rti")``): a call costs one
linearisation and one structured QP (about a millisecond) instead of tens of IPOPT iterations;
the plan is a step behind the exact optimum, which matters most right after a
sudden change (a large disturbance, a state far from the prediction), where the extra steps
and the rescue take over.  The first call of an episode has no shifted solution to start from:
it starts from a guess on the reference path (``NMPCParams.rti_cold_guess``), and the episode's
first ``rti_cold_calls`` calls each take up to ``rti_cold_iter`` steps, the plan converging over
them as it would over one long call; IPOPT takes it only where a step fails or the last of them
leaves the gaps above ``rti_rescue_gap``.

The linearisation is compiled to C at first use (:func:`compiled`, cached per machine; about
8× faster than CasADi's interpreter, the same numbers), and numpy's BLAS is held to one thread
over a step (its threads only cost at these sizes).
Arrays cross the CasADi boundary through :meth:`casadi.Function.buffer` (no copies, no
per-element conversion), which is what makes the step cheap from Python.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import sys
import warnings
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg as sla
import scipy.sparse as sps
from threadpoolctl import ThreadpoolController

from baselines.mpc.codegen import compiled
from baselines.mpc.ocp_qp import Buffered as _Buffered
from baselines.mpc.ocp_qp import Direction, StageQP

__all__ = ["RTISolver", "RTIResult", "rti_solver", "rti_solve"]

_BIG = 1e20  # stands for an infinite bound in the QP (qpOASES' own infinity)


@dataclass
class RTIResult:
    """One real-time step (or call): the new primal vector and the verdict."""

    w: np.ndarray  # the updated decision vector (U, X, S as in ``Problem.split``)
    ok: bool
    status: str
    step: float  # max |Δw| of the (last) QP step, in the scaled QP variables
    alpha: float = 1.0  # the (last) line search's step length
    gap: float = math.nan  # max |X_k - F(X_{k-1}, τ_k)| at ``w``: the shooting gaps the step left
    merit: tuple[float, float] = (math.nan, math.nan)  # the (last) step's l1 merit before and after
    iterations: int = 1  # SQP iterations taken (``RTISolver.iterate``)
    rescue: bool = False  # the call's rule asks for IPOPT (``RTISolver.iterate``)
    converged: bool = False  # the call ended by the gap rule: a full step, gaps at or below gap_tol


_NULL_FD: int | None = None
_LIBC = ctypes.CDLL(None)


@contextlib.contextmanager
def _stdout_silenced():
    """The process's file descriptor 1 sent to the null device: qpOASES prints its banner and its
    errors there whatever its print level (the failure is reported through the status instead)."""
    global _NULL_FD
    if _NULL_FD is None:
        _NULL_FD = os.open(os.devnull, os.O_WRONLY)
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(_NULL_FD, 1)
    try:
        yield
    finally:
        _LIBC.fflush(None)  # what C's stdio still buffers goes to the null device too
        os.dup2(saved, 1)
        os.close(saved)


_BLAS: ThreadpoolController | None = None


def _one_blas_thread(condensed: bool = True):
    """numpy's and scipy's BLAS held to one thread (restored after): the condensing's products
    are a few hundred rows, where BLAS' threads cost more than they save, and on a loaded
    machine many times more (they wait for each other's cores).  The QP in stages calls no BLAS
    (its blocks are 13 wide), so it skips the limit, which costs about 0.1 ms each time
    (``condensed=False``: a null context)."""
    global _BLAS
    if not condensed:
        return contextlib.nullcontext()
    if _BLAS is None:
        _BLAS = ThreadpoolController()
    return _BLAS.limit(limits=1, user_api="blas")


class _Block:
    """One block (rows, columns) of a sparse CasADi output, scattered into a dense array or kept
    as a CSR matrix whose values are refreshed in place (the pattern is fixed)."""

    def __init__(self, sp: ca.Sparsity, rows: np.ndarray, cols: np.ndarray, dense: bool) -> None:
        r, c = (np.asarray(a, dtype=np.int64) for a in sp.get_triplet())  # nonzeros in CasADi's order
        rpos = np.full(sp.size1(), -1)
        rpos[rows] = np.arange(rows.size)
        cpos = np.full(sp.size2(), -1)
        cpos[cols] = np.arange(cols.size)
        keep = (rpos[r] >= 0) & (cpos[c] >= 0)
        self.sel = np.flatnonzero(keep)
        rr, cc = rpos[r[keep]], cpos[c[keep]]
        self.shape = (rows.size, cols.size)
        self.dense = dense
        self.A: Any  # a dense ndarray, or a scipy CSR matrix (scipy has no stubs)
        if dense:
            self.A = np.zeros(self.shape)
            self.flat = rr * cols.size + cc
        else:
            self.A = sps.csr_matrix((np.zeros(rr.size), (rr, cc)), shape=self.shape)
            # Where each kept nonzero sits in the CSR data (the matrix sorts them by row, column).
            order = np.lexsort((cc, rr))
            self.flat = np.empty(rr.size, dtype=np.int64)
            self.flat[order] = np.arange(rr.size)
            self.A.data[:] = 0.0

    def update(self, nz: np.ndarray):
        if self.dense:
            self.A.flat[self.flat] = nz[self.sel]
        else:
            self.A.data[self.flat] = nz[self.sel]
        return self.A


#: The line search: Armijo's sufficient-decrease fraction, the shortest step length tried, and the
#: share of the model's decrease the penalty update keeps for the constraints (Nocedal & Wright's
#: rule (18.36), with ρ).
_ARMIJO = 1e-4
_ALPHA_MIN = 1.0 / 64.0
_RHO = 0.5
_NU_MIN = 1.0  # the l1 penalty's floor


class RTISolver:
    """The Gauss-Newton SQP step on the NLP of one ``baselines.mpc.problem.Problem``.

    Parameters
    ----------
    prob : the ``Problem`` (its ``nlp``, ``lbg``/``ubg``, ``split`` and ``n_w``).
    damping : Levenberg-Marquardt term ``μ I`` added to the QP's Hessian in the scaled variables
        (inputs over their cap, slacks as they are).  It leaves the fixed points (the KKT points)
        unchanged and keeps the full-step iteration from oscillating along directions the cost
        hardly weighs (the effort weight is small, the dynamics' curvature is left out).
    max_qp_iter : cap on qpOASES' working-set changes (``nWSR``, the condensed QP); ``None``:
        qpOASES' default.
    codegen : the linearisation (the constraints, their Jacobian, the cost's gradient and
        Hessian) compiled to C (:func:`compiled`), about 8× faster than CasADi's interpreter;
        ``False``: interpreted.
    qp : ``"riccati"`` or ``"hpipm"``, the QP in stages solved by that solver
        (:class:`baselines.mpc.ocp_qp.StageQP`; :class:`baselines.mpc.NMPC` asks for
        ``NMPCParams.rti_qp``, ``"riccati"`` by default), or ``"condensed"`` (qpOASES), which is
        also taken, with a warning, where the stage QP cannot be built.

    Notes
    -----
    One solver serves every vehicle.  The stage QP keeps no state between calls; qpOASES (the
    condensed QP) starts each QP from the last one's working set
    (whichever vehicle it was); the QP is strictly convex (the damping), so its solution does not
    depend on that start, only the time does.  Only the variables the shooting equalities involve
    besides the states (the inputs) are carried through the condensing; the slacks enter the QP
    as they are.

    The step is globalised by a backtracking line search on the l1 merit function
    ``φ(w) = f(w) + ν (‖g_eq(w)‖₁ + ‖max(0, -g_band(w))‖₁)`` (Nocedal & Wright, §18.3): the
    step length halves from 1 until Armijo's condition ``φ(w + α d) ≤ φ(w) + 10⁻⁴ α Dφ(w; d)``
    holds, with ``Dφ = ∇f'd - ν ‖c(w)‖₁`` the directional derivative along the QP's step and
    ``ν`` raised, where needed, so that ``d`` is a descent direction of ``φ`` (their (18.36)).
    Near the solution the full step is accepted and the plain real-time iteration is left.
    """

    def __init__(
        self, prob, damping: float = 0.1, max_qp_iter: int | None = None, codegen: bool = False, qp: str = "condensed"
    ) -> None:
        self.prob = prob
        self.damping = float(damping)
        if qp not in ("condensed", "hpipm", "riccati"):
            raise ValueError(f"RTISolver: qp must be 'riccati', 'hpipm' or 'condensed', got {qp!r}")
        self.stage: StageQP | None = None
        if qp != "condensed":
            try:
                self.stage = StageQP(prob, damping, codegen=codegen, solver=qp)
            except OSError as exc:
                warnings.warn(f"RTI: the structured QP is unavailable ({exc}); the condensed QP (qpOASES) is used",
                              RuntimeWarning, stacklevel=2)  # fmt: skip
        self.qp = qp if self.stage is not None else "condensed"
        nlp = prob.nlp
        w, par, f, g = nlp["x"], nlp["p"], nlp["f"], nlp["g"]
        # Where the states sit in w: split applied to the positions themselves.
        X_i = np.asarray(prob.split(np.arange(prob.n_w, dtype=float))[1]).ravel().astype(np.int64)
        self.X_i = X_i
        self.Z_i = Z_i = np.setdiff1d(np.arange(prob.n_w), X_i)
        self.eq = eq = np.flatnonzero(prob.lbg == prob.ubg)
        self.ineq = ineq = np.flatnonzero(prob.lbg != prob.ubg)
        if eq.size != X_i.size:
            raise ValueError(f"RTISolver: {eq.size} equalities for {X_i.size} states; the states cannot be condensed")
        self._lb_in, self._ub_in = prob.lbg[ineq], prob.ubg[ineq]
        J = ca.jacobian(g, w)
        H = ca.hessian(f, w)[0]
        jsp, hsp = J.sparsity(), H.sparsity()
        # The Z the dynamics involve (the inputs): only they are carried through the condensing.
        r, c = (np.asarray(a) for a in jsp.get_triplet())
        in_eq = np.isin(r, eq)
        self.Zd = np.flatnonzero(np.isin(Z_i, c[in_eq]))
        Zd_i = Z_i[self.Zd]
        self.Ex = _Block(jsp, eq, X_i, dense=True)
        rx, cx = np.nonzero(np.abs(self.Ex.update(np.arange(1.0, jsp.nnz() + 1))) > 0)
        if np.any(cx > rx):  # condensing needs E_x lower triangular: the gaps in the states' order
            raise ValueError("RTISolver: the shooting equalities are not lower triangular in the states")
        self.Ezd = _Block(jsp, eq, Zd_i, dense=True)
        self.Ix = _Block(jsp, ineq, X_i, dense=False)
        self.Iz = _Block(jsp, ineq, Z_i, dense=True)
        self.Hxx = _Block(hsp, X_i, X_i, dense=False)
        self.Hxz = _Block(hsp, X_i, Z_i, dense=False)
        self.Hzz = _Block(hsp, Z_i, Z_i, dense=True)
        # With g_eq = X - F(X_prev, τ) (identity on the states), X - g_eq is the shooting map: N
        # sweeps of it roll the guess's inputs out from x0 (the recovery of a failed step).
        ex = ca.diag(ca.jacobian(g[eq.tolist()], w[X_i.tolist()]))
        self.can_roll = all(ex[k].is_one() for k in range(ex.shape[0]))
        lin = ca.Function("rti_lin", [w, par], [g, J, ca.gradient(f, w), H, f])
        # The condensed QP's linearisation is compiled only where it is the one used (about a minute).
        self._lin = _Buffered(compiled(lin) if codegen and self.stage is None else lin)
        self._fg = _Buffered(ca.Function("rti_fg", [w, par], [f, g]))
        self._g = _Buffered(ca.Function("rti_g", [w, par], [g[eq.tolist()]]))
        self.nz, self.nc = Z_i.size, ineq.size
        self._Hc, self._A = np.empty((self.nz, self.nz)), np.empty((self.nc, self.nz))
        self._qp_opts: dict[str, Any] = {"printLevel": "none", "error_on_fail": False, "enableRegularisation": True}
        if max_qp_iter is not None:
            self._qp_opts["nWSR"] = int(max_qp_iter)
        self._new_qp()

    def _new_qp(self) -> None:
        # CasADi's qpOASES hot-starts every call from the last working set; after a failed QP
        # that start is unusable, so a failure gets a fresh instance.  The structured QP keeps no
        # state between calls, and needs no qpOASES at all.
        if self.stage is not None:
            return
        nz, nc = self.nz, self.nc
        sp = {"h": ca.Sparsity.dense(nz, nz), "a": ca.Sparsity.dense(nc, nz)}
        with _stdout_silenced():  # qpOASES prints its licence banner on construction
            self._qp = _Buffered(ca.conic("rti_qp", "qpoases", sp, self._qp_opts))
        self._a_cm = self._qp.args[2].reshape(nz, nc)  # a view: A's columns are its rows

    def rollout(self, w: np.ndarray, par: np.ndarray) -> np.ndarray:
        """``w`` with its states replaced by the rollout of its inputs from the parameters' x0."""
        gf = self._g
        gf.args[1][:] = par
        w = w.copy()
        for _ in range(self.prob.N):  # sweep k fixes node k (the map is triangular)
            gf.args[0][:] = w
            gf()
            w[self.X_i] -= gf.res[0]
        return w

    def _violation(self, g: np.ndarray) -> float:
        gi = g[self.ineq]
        short = np.maximum(self._lb_in - gi, 0.0).sum() + np.maximum(gi - self._ub_in, 0.0).sum()
        return float(np.abs(g[self.eq]).sum() + short)

    def evaluate(self, w: np.ndarray, par: np.ndarray) -> tuple[float, float, float]:
        """``(f(w), l1 violation, largest shooting gap)`` for the parameters ``par``."""
        if self.stage is not None:
            return self.stage.evaluate(w, par)
        fg = self._fg
        fg.args[0][:] = w
        fg.args[1][:] = par
        if fg() != 0:
            return math.inf, math.inf, math.inf
        f, g = float(fg.res[0][0]), fg.res[1]
        if not (math.isfinite(f) and np.isfinite(g).all()):
            return math.inf, math.inf, math.inf
        return f, self._violation(g), float(np.abs(g[self.eq]).max())

    def cost(self, w: np.ndarray, par: np.ndarray) -> float:
        """The NLP's cost ``f(w; par)``."""
        return self.evaluate(w, par)[0]

    def merit(self, w: np.ndarray, par: np.ndarray, nu: float) -> float:
        """The l1 merit ``f(w) + ν (‖g_eq(w)‖₁ + ‖max(0, -g_band(w))‖₁)``."""
        f, viol, _ = self.evaluate(w, par)
        return f + nu * viol

    def direction(self, w: np.ndarray, par: np.ndarray, lbx: np.ndarray, ubx: np.ndarray) -> Direction | str:
        """The Gauss-Newton QP's step at ``w``, or why there is none (a message)."""
        with np.errstate(all="ignore"), _one_blas_thread(self.stage is None):
            return self._direction(w, par, lbx, ubx)

    def _direction(self, w: np.ndarray, par: np.ndarray, lbx: np.ndarray, ubx: np.ndarray) -> Direction | str:
        if self.stage is not None:  # the inputs' bounds are the cap in par, the slacks' >= 0 (as lbx, ubx)
            return self.stage.direction(w, par)
        lin = self._lin
        lin.args[0][:] = w
        lin.args[1][:] = par
        if lin() != 0:
            return "linearisation failed"
        gv, jnz, grad, hnz, fv = lin.res
        if not (np.isfinite(gv).all() and np.isfinite(jnz).all() and np.isfinite(grad).all()):
            return "non-finite linearisation"
        Zi, Xi, d = self.Z_i, self.X_i, self.Zd
        Ex, Ezd = self.Ex.update(jnz), self.Ezd.update(jnz)
        Ix, Iz = self.Ix.update(jnz), self.Iz.update(jnz)
        Hxx, Hxz, Hzz = self.Hxx.update(hnz), self.Hxz.update(hnz), self.Hzz.update(hnz)
        # ΔX = M Δz_d + a from the linearised shooting equalities E_x ΔX + E_z ΔZ = -g_eq.
        M = -sla.solve_triangular(Ex, Ezd, lower=True, check_finite=False)
        a = -sla.solve_triangular(Ex, gv[self.eq], lower=True, check_finite=False)
        gx, gz = grad[Xi], grad[Zi]
        # Into preallocated arrays: a fresh one of this size is a fresh mapping of pages, which a
        # loaded machine makes slow.
        Hc, A = self._Hc, self._A
        np.copyto(Hc, Hzz)
        T = (Hxz.T @ M).T  # (nd, nz): the cross terms M' H_xz
        Hc[d, :] += T
        Hc[:, d] += T.T
        Hc[np.ix_(d, d)] += M.T @ (Hxx @ M)
        gc = gz + Hxz.T @ a
        gc[d] += M.T @ (gx + Hxx @ a)
        np.copyto(A, Iz)
        A[:, d] += Ix @ M
        off = gv[self.ineq] + Ix @ a
        # Scale each Z by its half-range where it is bounded (the actuator's cap for the inputs),
        # so the QP's variables are O(1).
        lbz, ubz = lbx[Zi], ubx[Zi]
        D = np.where(np.isfinite(lbz) & np.isfinite(ubz), 0.5 * (ubz - lbz), 1.0)
        D = np.where(D > 0, D, 1.0)
        Hc *= D[:, None]
        Hc *= D
        if self.damping:
            Hc[np.diag_indices_from(Hc)] += self.damping
        A *= D
        if not (np.isfinite(Hc).all() and np.isfinite(gc).all() and np.isfinite(A).all() and np.isfinite(off).all()):
            return "non-finite QP"
        qp = self._qp
        # conic inputs: h, g, a, lba, uba, lbx, ubx (column-major; H is symmetric)
        qp.args[0][:] = Hc.ravel()
        qp.args[1][:] = gc * D
        self._a_cm[:] = A.T  # column-major A, in place
        qp.args[3][:] = np.clip(self._lb_in - off, -_BIG, _BIG)
        qp.args[4][:] = np.clip(self._ub_in - off, -_BIG, _BIG)
        lo = qp.args[5]
        hi = qp.args[6]
        lo[:] = np.clip((lbz - w[Zi]) / D, -_BIG, _BIG)
        hi[:] = np.clip((ubz - w[Zi]) / D, -_BIG, _BIG)
        with _stdout_silenced():
            qp()
        stats = qp.buf.stats()
        ok = bool(stats.get("success", False))
        dz = qp.res[0]
        if not (ok and np.isfinite(dz).all()):
            return f"QP: {stats.get('return_status', '')}"
        # Where the QP holds a bound active, put the variable exactly on it: qpOASES stops a
        # tolerance away, and a band slack left at +1e-8 would cost ρ_1 · 1e-8 per node.
        lam = qp.res[3]
        dz = np.where(lam < 0, lo, np.where(lam > 0, hi, dz))
        dZ = dz * D
        step = np.empty_like(w)
        step[Xi] = M @ dZ[d] + a
        # The input bounds hold in the QP up to its tolerance: the actuator's word is final.
        step[Zi] = np.clip(w[Zi] + dZ, lbz, ubz) - w[Zi]
        dX = step[Xi]
        dhd = float(dX @ (Hxx @ dX) + 2.0 * dX @ (Hxz @ dZ) + dZ @ (Hzz @ dZ) + self.damping * (dz @ dz))
        return Direction(step, float(fv[0]), self._violation(gv), float(grad @ step), dhd,
                          float(np.abs(dz).max()))  # fmt: skip

    def step(
        self, w: np.ndarray, par: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, nu: float = _NU_MIN,
        *, line_search: bool = True,
    ) -> RTIResult:  # fmt: skip
        """One Gauss-Newton SQP step from ``w`` for the parameters ``par`` and bounds ``lbx, ubx``,
        its length chosen by the merit line search (the full step with ``line_search=False``).

        ``nu`` is the merit's penalty to start from (raised where the step needs it; the one used
        is ``RTIResult.merit``'s).  A step that fails (a non-finite linearisation, a QP qpOASES
        cannot solve) is tried once more with a fresh QP from the guess's inputs rolled out from x0
        (no shooting gaps); if that fails too, or no step length passes the line search, the
        result says so and ``w`` is returned unchanged.
        """
        with np.errstate(all="ignore"), _one_blas_thread(self.stage is None):
            w0, status = w, "RTI step"
            dirn = self._direction(w, par, lbx, ubx)
            if isinstance(dirn, str):
                self._new_qp()
                if not self.can_roll:
                    return RTIResult(w0, False, dirn, math.inf)
                w = self.rollout(w0, par)
                if not np.isfinite(w).all():
                    return RTIResult(w0, False, dirn, math.inf)
                dirn = self._direction(w, par, lbx, ubx)
                if isinstance(dirn, str):
                    self._new_qp()
                    return RTIResult(w0, False, dirn, math.inf)
                status = "RTI step (rolled out)"
            self.nu = nu = self._penalty(dirn, nu)
            phi0 = dirn.f + nu * dirn.viol
            slope = min(dirn.gtd - nu * dirn.viol, 0.0)
            lbz, ubz = lbx[self.Z_i], ubx[self.Z_i]
            alpha = 1.0
            while True:
                wn = w + alpha * dirn.d
                wn[self.Z_i] = np.clip(wn[self.Z_i], lbz, ubz)
                f, viol, gap = self.evaluate(wn, par)
                phi = f + nu * viol
                if not line_search or phi <= phi0 + _ARMIJO * alpha * slope:
                    break
                alpha *= 0.5
                if alpha < _ALPHA_MIN:
                    return RTIResult(w0, False, "line search failed", dirn.step, alpha, math.nan, (phi0, phi))
            if not math.isfinite(phi):
                return RTIResult(w0, False, "non-finite step", dirn.step, alpha, gap, (phi0, phi))
            return RTIResult(wn, True, status, dirn.step, alpha, gap, (phi0, phi))

    @staticmethod
    def _penalty(dirn: Direction, nu: float) -> float:
        """``nu``, raised where needed so that ``d`` decreases the merit at the rate (18.36) asks:
        ``Dφ ≤ -ρ ν ‖c‖₁`` (with the model's curvature ``d'Hd/2`` counted against it)."""
        if dirn.viol > 0.0:
            need = (dirn.gtd + 0.5 * max(dirn.dhd, 0.0)) / ((1.0 - _RHO) * dirn.viol)
            if need > nu:
                nu = 1.1 * need
        return max(nu, _NU_MIN)

    def iterate(
        self, w: np.ndarray, par: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, *, max_iter: int = 1,
        gap_tol: float = math.inf, rescue_gap: float = math.inf,
    ) -> RTIResult:  # fmt: skip
        """One MPC call: SQP steps from ``w`` until one is taken whole (``alpha = 1``) and leaves
        the shooting gaps at or below ``gap_tol``, at most ``max_iter``.

        The gaps after a full step are the error of the dynamics' linearisation over the step
        (the QP closes the linearised gaps exactly): a large one says that the plan has moved
        where the last linearisation no longer describes the ship, so another step is taken.
        ``RTIResult.rescue`` is set where the call should be solved by IPOPT instead: a step
        failed, or the gaps are still above ``rescue_gap`` after the last step (never where
        ``rescue_gap`` is infinite).
        """
        if max_iter < 1:
            raise ValueError(f"RTISolver.iterate: max_iter must be >= 1, got {max_iter!r}")
        nu = _NU_MIN
        for k in range(1, max_iter + 1):
            res = self.step(w, par, lbx, ubx, nu)
            res.iterations = k
            if not res.ok:
                break
            w, nu = res.w, self.nu
            if res.alpha == 1.0 and res.gap <= gap_tol:
                res.converged = True
                break
        res.rescue = math.isfinite(rescue_gap) and (not res.ok or not res.gap <= rescue_gap)
        return res

    def solve(self, w, par, lbx, ubx, *, max_iter: int = 50, tol: float = 1e-9) -> RTIResult:
        """Steps repeated until a full one is below ``tol`` (the SQP method the real-time
        iteration truncates; for tests and diagnostics)."""
        res = RTIResult(np.asarray(w, dtype=float).copy(), True, "", np.inf)
        for _ in range(max_iter):
            res = self.step(res.w, par, lbx, ubx)
            if not res.ok or (res.step < tol and res.alpha == 1.0):
                break
        return res


def rti_solver(mpc, prob) -> RTISolver:
    """The real-time solver of ``mpc`` (a :class:`baselines.mpc.NMPC`) for ``prob``, built once."""
    key = id(prob)
    rt = mpc.rti_solvers.get(key)
    if rt is None:
        p = mpc.params
        rt = mpc.rti_solvers[key] = RTISolver(prob, damping=p.rti_damping, codegen=p.rti_codegen, qp=p.rti_qp)
    return rt


def rti_solve(mpc, prob, par, lbx, ubx, guess, *, cold: bool = False, defer: bool = False) -> RTIResult:
    """One real-time call for :class:`baselines.mpc.NMPC` (its ``solver="rti"``), with the
    iteration budget and gap tolerances of its ``NMPCParams``.

    ``cold``: a call of the episode's cold start, with ``rti_cold_iter`` steps; ``defer``: the
    plan may still converge over the next calls, so its gaps alone do not ask for IPOPT (a failed
    step does)."""
    p = mpc.params
    res = rti_solver(mpc, prob).iterate(np.asarray(guess, dtype=float), par, lbx, ubx,
                                        max_iter=p.rti_cold_iter if cold else p.rti_max_iter,
                                        gap_tol=p.rti_gap_tol, rescue_gap=p.rti_rescue_gap)  # fmt: skip
    if defer:  # the gaps may still close over the next calls: only a failed step asks for IPOPT
        res.rescue = res.rescue and not res.ok
    return res

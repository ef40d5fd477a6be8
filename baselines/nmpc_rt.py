"""Real-time iteration for :class:`baselines.nmpc.NMPC`: one SQP step per MPC call.

IPOPT solves the multiple-shooting NLP of :mod:`baselines.nmpc` to convergence at every call
(tens of interior-point iterations).  Between two MPC calls the problem hardly changes: the
solution of the last call, shifted one interval, is already close to the new one.  The real-time
iteration (Diehl, Bock & Schlöder's scheme) therefore takes a single sequential-quadratic-
programming step from that shifted guess ``w̄``:

* **linearise** the NLP at ``w̄`` (one CasADi call: the constraints ``g``, their Jacobian, the
  gradient and Hessian of the cost ``f``).  The cost is a sum of squares of quantities that are
  linear in the decision variables (the band-normalised errors, the efforts and their rates,
  the slacks), so its own Hessian is the Gauss-Newton one; the curvature of the dynamics is
  left out, as Gauss-Newton does, which keeps the QP convex;
* **condense** the states out: the shooting equalities ``X_k = F(X_{k-1}, τ_k)`` linearised read
  ``E_x ΔX + E_z ΔZ = -g_eq`` with ``E_x`` unit lower block-triangular, so
  ``ΔX = M ΔZ + a`` by one triangular solve, and the QP is left in ``Z = (τ, s)`` only
  (inputs and band slacks), dense and small (5 per interval);
* **solve** that QP with qpOASES (an active-set method, from CasADi's wheel) and take the full
  step ``w̄ + Δw``.  The input bounds stay hard in the QP, so the applied inputs are always
  inside the actuator's limits.

Every number comes from ``_Problem.nlp``, the very problem IPOPT solves, so the two modes cannot
drift apart: iterated on a fixed problem the step ends at an optimum IPOPT accepts, at IPOPT's
optimal cost (tested).  Applied once per call it tracks the moving optimum, one step behind.

The trade-off, in :class:`baselines.nmpc.NMPC` (``NMPCParams(solver="rti")``): a call costs one
linearisation, one triangular solve and one small QP (a few ms) instead of tens of IPOPT
iterations; the plan is a step behind the exact optimum, which matters most right after a
sudden change (a large disturbance, a state far from the prediction).  The first call of an
episode has no shifted solution to start from and is solved by IPOPT.  A step that fails (a
non-finite linearisation, a QP qpOASES cannot solve) is tried once more from the guess's inputs
rolled out from the measured state; if that fails too, the previous plan shifted is applied and
``diagnostics["fallback"]`` says so, as on the IPOPT path.

Arrays cross the CasADi boundary through :meth:`casadi.Function.buffer` (no copies, no
per-element conversion), which is what makes the step cheap from Python.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg as sla
import scipy.sparse as sps

__all__ = ["RTISolver", "RTIResult", "rti_solver", "rti_solve"]

_BIG = 1e20  # stands for an infinite bound in the QP (qpOASES' own infinity)


@dataclass
class RTIResult:
    """One real-time step: the new primal vector and the QP's verdict."""

    w: np.ndarray  # the updated decision vector (U, X, S as in ``_Problem.split``)
    ok: bool
    status: str
    step: float  # max |Δw| of the step, in the scaled QP variables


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


class _Buffered:
    """A CasADi Function evaluated on preallocated numpy arrays (one-dimensional, column-major)."""

    def __init__(self, f: ca.Function) -> None:
        self.f = f
        self.buf, self._eval = f.buffer()
        self.args = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self.res = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        for i, a in enumerate(self.args):
            self.buf.set_arg(i, memoryview(a))
        for i, r in enumerate(self.res):
            self.buf.set_res(i, memoryview(r))

    def __call__(self) -> int:
        self._eval()
        return int(self.buf.ret())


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


class RTISolver:
    """The Gauss-Newton SQP step on the NLP of one ``baselines.nmpc._Problem``.

    Parameters
    ----------
    prob : the ``_Problem`` (its ``nlp``, ``lbg``/``ubg``, ``split`` and ``n_w``).
    damping : Levenberg-Marquardt term ``μ I`` added to the QP's Hessian in the scaled variables
        (inputs over their cap, slacks as they are).  It leaves the fixed points (the KKT points)
        unchanged and keeps the full-step iteration from oscillating along directions the cost
        hardly weighs (the effort weight is small, the dynamics' curvature is left out).
    max_qp_iter : cap on qpOASES' working-set changes (``nWSR``); ``None``: qpOASES' default.

    Notes
    -----
    One solver serves every vehicle.  qpOASES starts each QP from the last one's working set
    (whichever vehicle it was); the QP is strictly convex (the damping), so its solution does not
    depend on that start, only the time does.  Only the variables the shooting equalities involve
    besides the states (the inputs) are carried through the condensing; the slacks enter the QP
    as they are.
    """

    def __init__(self, prob, damping: float = 0.1, max_qp_iter: int | None = None) -> None:
        self.prob = prob
        self.damping = float(damping)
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
        self._lin = _Buffered(ca.Function("rti_lin", [w, par], [g, J, ca.gradient(f, w), H]))
        self._f = _Buffered(ca.Function("rti_cost", [w, par], [f]))
        self._g = _Buffered(ca.Function("rti_g", [w, par], [g[eq.tolist()]]))
        self.nz, self.nc = Z_i.size, ineq.size
        self._qp_opts = {"printLevel": "none", "error_on_fail": False, "enableRegularisation": True}
        if max_qp_iter is not None:
            self._qp_opts["nWSR"] = int(max_qp_iter)
        self._new_qp()

    def _new_qp(self) -> None:
        # CasADi's qpOASES hot-starts every call from the last working set; after a failed QP
        # that start is unusable, so a failure gets a fresh instance.
        nz, nc = self.nz, self.nc
        sp = {"h": ca.Sparsity.dense(nz, nz), "a": ca.Sparsity.dense(nc, nz)}
        with _stdout_silenced():  # qpOASES prints its licence banner on construction
            self._qp = _Buffered(ca.conic("rti_qp", "qpoases", sp, self._qp_opts))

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

    def cost(self, w: np.ndarray, par: np.ndarray) -> float:
        """The NLP's cost ``f(w; par)``."""
        self._f.args[0][:] = w
        self._f.args[1][:] = par
        self._f()
        return float(self._f.res[0][0])

    def step(self, w: np.ndarray, par: np.ndarray, lbx: np.ndarray, ubx: np.ndarray) -> RTIResult:
        """One Gauss-Newton SQP step from ``w`` for the parameters ``par`` and bounds ``lbx, ubx``.

        A step that fails (a non-finite linearisation, a QP qpOASES cannot solve) is tried once
        more with a fresh QP from the guess's inputs rolled out from x0 (no shooting gaps); if
        that fails too the result says so and ``w`` is returned unchanged.
        """
        with np.errstate(all="ignore"):
            res = self._step(w, par, lbx, ubx)
            if res.ok:
                return res
            self._new_qp()
            if not self.can_roll:
                return res
            w_roll = self.rollout(w, par)
            if not np.isfinite(w_roll).all():
                return res
            again = self._step(w_roll, par, lbx, ubx)
            if again.ok:
                again.status = "RTI step (rolled out)"
                return again
            self._new_qp()
            return RTIResult(w, False, again.status, np.inf)

    def _step(self, w: np.ndarray, par: np.ndarray, lbx: np.ndarray, ubx: np.ndarray) -> RTIResult:
        lin = self._lin
        lin.args[0][:] = w
        lin.args[1][:] = par
        if lin() != 0:
            return RTIResult(w, False, "linearisation failed", np.inf)
        gv, jnz, grad, hnz = lin.res
        if not (np.isfinite(gv).all() and np.isfinite(jnz).all() and np.isfinite(grad).all()):
            return RTIResult(w, False, "non-finite linearisation", np.inf)
        Zi, Xi, d = self.Z_i, self.X_i, self.Zd
        Ex, Ezd = self.Ex.update(jnz), self.Ezd.update(jnz)
        Ix, Iz = self.Ix.update(jnz), self.Iz.update(jnz)
        Hxx, Hxz, Hzz = self.Hxx.update(hnz), self.Hxz.update(hnz), self.Hzz.update(hnz)
        # ΔX = M Δz_d + a from the linearised shooting equalities E_x ΔX + E_z ΔZ = -g_eq.
        M = -sla.solve_triangular(Ex, Ezd, lower=True, check_finite=False)
        a = -sla.solve_triangular(Ex, gv[self.eq], lower=True, check_finite=False)
        gx, gz = grad[Xi], grad[Zi]
        Hc = Hzz.copy()
        T = (Hxz.T @ M).T  # (nd, nz): the cross terms M' H_xz
        Hc[d, :] += T
        Hc[:, d] += T.T
        Hc[np.ix_(d, d)] += M.T @ (Hxx @ M)
        gc = gz + Hxz.T @ a
        gc[d] += M.T @ (gx + Hxx @ a)
        A = Iz.copy()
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
            return RTIResult(w, False, "non-finite QP", np.inf)
        prob = self.prob
        qp = self._qp
        # conic inputs: h, g, a, lba, uba, lbx, ubx (column-major; H is symmetric)
        qp.args[0][:] = Hc.ravel()
        qp.args[1][:] = gc * D
        qp.args[2][:] = A.T.ravel()
        qp.args[3][:] = np.clip(prob.lbg[self.ineq] - off, -_BIG, _BIG)
        qp.args[4][:] = np.clip(prob.ubg[self.ineq] - off, -_BIG, _BIG)
        lo = qp.args[5]
        hi = qp.args[6]
        lo[:] = np.clip((lbz - w[Zi]) / D, -_BIG, _BIG)
        hi[:] = np.clip((ubz - w[Zi]) / D, -_BIG, _BIG)
        with _stdout_silenced():
            qp()
        stats = qp.buf.stats()
        ok = bool(stats.get("success", False))
        status = str(stats.get("return_status", ""))
        dz = qp.res[0]
        if not (ok and np.isfinite(dz).all()):
            return RTIResult(w, False, f"QP: {status}", np.inf)
        # Where the QP holds a bound active, put the variable exactly on it: qpOASES stops a
        # tolerance away, and a band slack left at +1e-8 would cost ρ_1 · 1e-8 per node.
        lam = qp.res[3]
        dz = np.where(lam < 0, lo, np.where(lam > 0, hi, dz))
        wn = w.copy()
        wn[Zi] += dz * D
        wn[Xi] += M @ (dz[d] * D[d]) + a
        # The input bounds hold in the QP up to its tolerance: the actuator's word is final.
        wn[Zi] = np.clip(wn[Zi], lbz, ubz)
        return RTIResult(wn, True, "RTI step", float(np.abs(dz).max()))

    def solve(self, w, par, lbx, ubx, *, max_iter: int = 50, tol: float = 1e-9) -> RTIResult:
        """Full steps repeated until the step is below ``tol`` (the SQP method the real-time
        iteration truncates to one step; for tests and diagnostics)."""
        res = RTIResult(np.asarray(w, dtype=float).copy(), True, "", np.inf)
        for _ in range(max_iter):
            res = self.step(res.w, par, lbx, ubx)
            if not res.ok or res.step < tol:
                break
        return res


def rti_solver(mpc, prob) -> RTISolver:
    """The real-time solver of ``mpc`` (a :class:`baselines.nmpc.NMPC`) for ``prob``, built once."""
    key = id(prob)
    rt = mpc._rti.get(key)
    if rt is None:
        rt = mpc._rti[key] = RTISolver(prob, damping=mpc.params.rti_damping)
    return rt


def rti_solve(mpc, prob, par, lbx, ubx, guess):
    """One real-time step for :class:`baselines.nmpc.NMPC` (its ``solver="rti"``): ``(ok, status,
    w, None)`` in the form of its IPOPT path."""
    res = rti_solver(mpc, prob).step(np.asarray(guess, dtype=float), par, lbx, ubx)
    return res.ok, res.status, (res.w if res.ok else None), None

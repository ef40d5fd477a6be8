"""The real-time iteration's QP in its optimal-control structure, solved by HPIPM.

The condensed QP of :mod:`baselines.mpc.rti` is dense (the states eliminated): 5 unknowns per
interval, every constraint row touching every earlier input, which an active-set solver handles
in a few milliseconds at the default horizon.  Kept in stages instead, the same QP is banded: the
unknowns of node ``k`` couple only to those of nodes ``k - 1`` and ``k + 1``, and a Riccati-based
interior-point method (HPIPM, Frison & Diehl 2020, in CasADi's wheel) solves it in time linear in
the horizon.

**The stages.**  Stage ``k = 0 … N`` holds the node's state ``x_k = (η_k, ν_k, p_k)``, where ``p_k``
is the previous input over the actuator's cap (so the rate term ``r_du ‖τ_k - τ_{k-1}‖²`` couples
only stage ``k``'s variables), and its input ``u_k = (τ_k / cap, s_k)`` with ``s_k`` the band slack
of node ``k``.  Node 0 is the measurement (no unknown of the step: it has no band, no slack, and its state
does not change), node
``N`` has no input (only its slack), and an empty stage ``N + 1`` closes the chain (CasADi's HPIPM
interface gives the last stage no input, so node ``N``'s slack sits in the stage before it)::

    x_{k+1} = (F(η_k, ν_k, cap ⊙ τ̃_k), τ̃_k)         (k < N: the shooting equalities, linearised)
    band_k(η_k, s_k) >= 0                          (k >= 1: six rows, linear)

Each stage's cost is :func:`baselines.mpc.problem._stage_functions`' ``stage_cost``: the node's
tracking terms, the effort and rate of the input that leaves it, the slack's exact penalty. The
sum over the stages is the NLP's cost (its terms grouped by node instead of by interval); with the
``p`` equalities the QP is the condensed QP of :mod:`baselines.mpc.rti`, term by term: the same
exact cost Hessian, the same linearised dynamics, the same Levenberg-Marquardt damping ``μ`` on
the scaled inputs and slacks (``μ / cap²`` on ``τ``), so the two give the same step to the
solvers' tolerances (tested).

**One compiled call per linearisation.**  One stage's cost, gradient, Hessian, shooting gap, band
rows and their Jacobians are one small CasADi function, mapped over the ``N + 1`` stages and
compiled to C (:func:`baselines.mpc.codegen.compiled`: the map is a loop around one stage's code,
a few seconds to compile); numpy then scatters the stacked blocks into HPIPM's sparse inputs with
index arrays computed once.  Nothing else in a call allocates.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from baselines.mpc.codegen import library

__all__ = ["StageQP", "Direction"]

_NZ = 13  # a stage's unknowns: η, ν (6), p (2), τ̃ (2), s (3)
_XI, _P, _U, _S = slice(0, 6), slice(6, 8), slice(8, 10), slice(10, 13)
_SNAP = 1e-9  # a slack this close to 0 after the step is put on it (HPIPM stops inside the bound)


@dataclass
class Direction:
    """A QP's step ``d`` at ``w`` in the NLP's variables (``U, X, S`` as in ``Problem.split``),
    the inputs already inside their bounds at ``w + d``, and what the line search needs of it."""

    d: np.ndarray
    f: float  # f(w)
    viol: float  # l1 constraint violation of w: |g_eq|_1 + the band rows' shortfall
    gtd: float  # ∇f(w)' d
    dhd: float  # d' H d, H the QP's (Gauss-Newton, damped) Hessian
    step: float  # max |d| in the scaled QP variables


class Buffered:
    """A CasADi Function evaluated on preallocated numpy arrays, one-dimensional and
    column-major (``args``: given, e.g. views of arrays the caller fills; else zeros), through
    :meth:`casadi.Function.buffer`: no copies, no per-element conversion across the boundary."""

    def __init__(self, f: ca.Function, args: list[np.ndarray] | None = None) -> None:
        self.f = f
        self.buf, self._eval = f.buffer()
        self.args = args if args is not None else [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self.res = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        # casadi's stub asks for a size argument its wrapper does not need (its docstring: "Pass a
        # memoryview of a numpy array: set_arg(0, memoryview(a))"), and numpy's stub makes ndarray a
        # Buffer only on Python >= 3.12, though it has the buffer protocol on every version.
        for i, a in enumerate(self.args):
            self.buf.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]
        for i, r in enumerate(self.res):
            self.buf.set_res(i, memoryview(r))  # type: ignore[call-arg, arg-type]

    def __call__(self) -> int:
        self._eval()
        return int(self.buf.ret())


class StageQP:
    """The Gauss-Newton QP of one ``Problem`` in stages, solved by HPIPM.

    Parameters
    ----------
    prob : Problem
        The ``baselines.mpc.problem.Problem`` (its ``F``, ``stage_cost``, ``band``, ``N``, ``nt``).
    damping : float
        The Levenberg-Marquardt term ``μ`` on the inputs over their cap and on the slacks.
    codegen : bool
        The mapped stage functions compiled to C (a few seconds, cached), else interpreted by
        CasADi (the same numbers; the call into HPIPM is compiled either way).
    solver : str
        ``"riccati"`` (default): the interior-point method of ``riccati_qp.c``, written for these
        stage sizes (:class:`_Riccati`); ``"hpipm"``: HPIPM in its ``speed`` mode.  Either way a QP
        the first does not solve is solved again by HPIPM's ``robust`` mode.
    mode, iter_max, tol, mu0 : int, int, float, float
        HPIPM's mode (0 ``speed_abs``, 1 ``speed``, 2 ``balance``, 3 ``robust``), iteration cap,
        tolerances and initial barrier parameter.  Measured on the paper's QPs: ``speed`` from
        ``mu0 = 100`` converges in about 11 iterations to 5e-7 of the exact step; ``speed_abs``
        takes as many and stops 1e-4 away, ``robust`` costs more per iteration, a smaller ``mu0``
        doubles the iterations.

    Raises
    ------
    OSError
        Where the stage functions or the call into HPIPM cannot be compiled (no C compiler,
        CasADi's HPIPM headers missing): the caller falls back to the condensed QP.
    """

    def __init__(
        self, prob: Any, damping: float = 0.1, *, codegen: bool = True, solver: str = "riccati", mode: int = 1,
        iter_max: int = 50, tol: float = 1e-8, mu0: float = 1e2,
    ) -> None:  # fmt: skip
        self.prob = prob
        self.damping = float(damping)
        N, nt = prob.N, prob.nt
        self.N, self.nt = N, nt
        self.n_stages = S = N + 1
        p = prob.params
        z, xin, pn = ca.SX.sym("z", _NZ), ca.SX.sym("xi_next", 6), ca.SX.sym("p_next", 2)
        P, tw = ca.SX.sym("P", 19), ca.SX.sym("tw", 3, nt)
        ref, chi, low, up = ca.SX.sym("ref", 3), ca.SX.sym("chi"), ca.SX.sym("low", 3), ca.SX.sym("up", 3)
        cap, wts, mu = ca.SX.sym("cap", 2), ca.SX.sym("weights", 5), ca.SX.sym("mu")
        xi, pp, ut, s = z[_XI], z[_P], z[_U], z[_S]
        u, u_last = cap * ut, cap * pp
        cost = prob.stage_cost(xi, u, u_last, s, ref, chi, low, up, cap, wts[0], wts[1], wts[2], wts[3])
        gap = ca.vertcat(prob.F(xi, u, P, tw) - xin, ut - pn)
        band = prob.band(xi, s, ref, low, up, wts[4])  # the node's margin δ_k rides with its weights
        grad = ca.gradient(cost, z)
        hess = ca.densify(ca.hessian(cost, z)[0])
        jgap = ca.densify(ca.jacobian(gap, z))
        # The band without its slack: lower rows r_l, upper rows r_u (each >= 0 inside the
        # tightened band).  As one two-sided row per axis c = (∂r_l/∂x) Δx: -r_l <= c <= r_u, the
        # lower side softened by HPIPM's slack s_l, the upper by s_u.
        r0 = band - ca.vertcat(s, s)
        rl, ru = r0[:3], r0[3:]
        Cx = ca.densify(ca.jacobian(rl, z)[:, :8])
        # The NLP's single slack per axis is HPIPM's pair (at most one of them positive: the band
        # is never empty, δ < 1), each costing the NLP's ρ₁ s + ρ₂ s²; the damping μ/2 (s - s̄)²
        # is centred on the side that s̄ covers.
        ws = wts[3]
        s_low = ca.if_else(rl <= ru, s, 0.0)
        Zd = 2.0 * p.slack_l2 * ws + mu
        ins = [z, xin, pn, P, tw, ref, chi, low, up, cap, wts, mu]
        names = ["z", "xi_next", "p_next", "P", "tw", "ref", "chi", "low", "up", "cap", "weights", "mu"]
        outs = {
            "cost": cost, "grad": grad, "hess": hess, "gap": gap, "band": band,
            "A": jgap[:, :8], "B": jgap[:, 8:10], "Q": hess[:8, :8], "S": hess[8:10, :8],
            "R": hess[8:10, 8:10] + mu * ca.DM.eye(2), "q": grad[:8], "r": grad[8:10],
            "lbu": -1.0 - ut, "ubu": 1.0 - ut, "C": Cx, "lg": -rl, "ug": ru,
            "Z": ca.repmat(Zd, 3, 1), "zl": p.slack_l1 * ws - mu * s_low, "zu": p.slack_l1 * ws - mu * (s - s_low),
        }  # fmt: skip
        self._out_names = list(outs)
        lin = ca.Function("ocp_stage_lin", ins, [ca.densify(v) for v in outs.values()], names, self._out_names)
        ev = ca.Function("ocp_stage_eval", ins, [cost, gap, band], names, ["cost", "gap", "band"])
        # P, cap and μ are the same for every stage (reduce_in: passed once, not stacked).
        reduce = [3, 9, 11]
        lin_map = lin.map(f"ocp_lin_{S}", "serial", S, reduce, [])
        ev_map = ev.map(f"ocp_eval_{S}", "serial", S, reduce, [])
        if codegen:
            lin_map, ev_map = compiled_or_raise(lin_map), compiled_or_raise(ev_map)
        # One set of stacked stage inputs, shared by both functions (a row per stage: row-major
        # (S, n) is CasADi's column-major (n, S)).
        self.Z = np.zeros((S, _NZ))
        self.XIN = np.zeros((S, 6))
        self.PN = np.zeros((S, 2))
        self.Pv = np.zeros(19)
        self.TW = np.zeros((S, nt, 3))
        self.REF = np.zeros((S, 3))
        self.CHI = np.zeros(S)
        self.LOW = np.ones((S, 3))
        self.UP = np.ones((S, 3))
        self.CAP = np.ones(2)
        self.W = np.zeros((S, 5))
        self.MU = np.array([self.damping])
        args = [self.Z, self.XIN, self.PN, self.Pv, self.TW, self.REF, self.CHI, self.LOW, self.UP, self.CAP, self.W,
                self.MU]  # fmt: skip
        flat = [a.reshape(-1) for a in args]
        self._lin = Buffered(lin_map, flat)
        self._ev = Buffered(ev_map, flat)
        self.out = dict(zip(self._out_names, self._lin.res))
        # Stage weights: tracking (0 at the measured node, q_terminal at the last), the input's
        # effort and rate (none after the last node; the problem's own for the first: the safety
        # filter's proposal term), slack (none at the measured node).
        self.W[1:, 0] = 1.0
        self.W[N, 0] = p.q_terminal
        self.W[:N, 1:3] = prob.input_weights
        self.W[1:, 3] = 1.0
        self.W[1:, 4] = prob.margins
        self.W[0, 4] = prob.margins[0]
        # HPIPM's stages: the measured node has no state unknown (its change is 0), the last no input.
        nx = np.array([0] + [8] * N, dtype=np.intc)
        nu = np.array([2] * N + [0], dtype=np.intc)
        ng = np.array([0] + [3] * N, dtype=np.intc)
        if solver not in ("riccati", "hpipm"):
            raise ValueError(f"StageQP: solver must be 'riccati' or 'hpipm', got {solver!r}")
        self.solver = solver
        self._hp: _Hpipm | _Riccati
        if solver == "riccati":
            self._hp = _Riccati(N, iter_max, tol, mu0)
        else:
            self._hp = _Hpipm(N, nx, nu, nu.copy(), ng, 8, 2, 3, mode, iter_max, tol, mu0)
        # Where the fast solver does not converge (a cold start far from the band: measured 70-190
        # iterations of HPIPM's speed mode where its robust mode takes 18), the same QP again in
        # HPIPM's robust mode.
        self._hp_robust = _Hpipm(N, nx, nu, nu.copy(), ng, 8, 2, 3, 3, iter_max, tol, 0.0)
        self.status = 0
        self.iterations = 0
        self._dz = np.zeros((S, _NZ))
        self._par: np.ndarray | None = None  # the parameters loaded last
        # The answer's post-processing (riccati_qp.c's usv_stage_direction, for either solver).
        dp = ctypes.POINTER(ctypes.c_double)
        self._d = np.zeros(11 * N)
        self._res = np.zeros(5)
        self._d_ptr, self._dz_ptr, self._res_ptr = (a.ctypes.data_as(dp) for a in (self._d, self._dz, self._res))
        self._direction_c = _ric_lib().usv_stage_direction
        self._post: dict[_Hpipm, list[Any]] = {}  # by solver (held: its arrays stay alive)

    # -- one linearisation -------------------------------------------------------------------------
    def load(self, w: np.ndarray, par: np.ndarray) -> None:
        """Set the stage inputs from the NLP's decision vector ``w`` and parameters ``par``.

        The parameters' part is loaded only when they change: a call's direction and line search
        share them, and copying them is most of a load."""
        if self._par is None or not np.array_equal(par, self._par):
            self._load_par(par)
        N = self.N
        Ut = w[: 2 * N].reshape(N, 2) / self.CAP
        X = w[2 * N : 8 * N].reshape(N, 6)
        Z = self.Z
        Z[1:, _XI] = X
        Z[1:, _P] = Ut
        Z[:N, _U] = Ut
        Z[1:, _S] = w[8 * N :].reshape(N, 3)
        self.XIN[:N] = X
        self.PN[:N] = Ut

    def _load_par(self, par: np.ndarray) -> None:
        N, nt = self.N, self.nt
        o = 0
        x0 = par[o : o + 6]
        o += 6
        self.Pv[:] = par[o : o + 19]
        o += 19
        ref = par[o : o + 3 * N].reshape(N, 3)
        o += 3 * N
        chi = par[o : o + N]
        o += N
        low = par[o : o + 3 * N].reshape(N, 3)
        o += 3 * N
        up = par[o : o + 3 * N].reshape(N, 3)
        o += 3 * N
        tw = par[o : o + 3 * nt * N].reshape(N, nt, 3)
        o += 3 * nt * N
        u_prev = par[o : o + 2]
        cap = par[o + 2 : o + 4]
        self.CAP[:] = cap
        self.REF[1:] = ref
        self.REF[0] = ref[0]
        self.CHI[1:] = chi
        self.CHI[0] = chi[0]
        self.LOW[1:] = low
        self.LOW[0] = low[0]
        self.UP[1:] = up
        self.UP[0] = up[0]
        self.TW[:N] = tw
        self.TW[N] = tw[N - 1]
        Z = self.Z
        Z[0, _XI] = x0
        Z[0, _P] = u_prev / cap
        Z[N, _U] = 0.0
        Z[0, _S] = 0.0
        self.XIN[N] = 0.0
        self.PN[N] = 0.0
        self._par = par.copy()

    def evaluate(self, w: np.ndarray, par: np.ndarray) -> tuple[float, float, float]:
        """``(f(w), l1 violation, largest shooting gap)``, as ``RTISolver.evaluate``."""
        self.load(w, par)
        ev = self._ev
        if ev() != 0:
            return math.inf, math.inf, math.inf
        cost, gap, band = ev.res
        N = self.N
        g = gap.reshape(N + 1, 8)[:N, :6]
        b = band.reshape(N + 1, 6)[1:]
        f = float(cost.sum())
        if not (math.isfinite(f) and np.isfinite(g).all() and np.isfinite(b).all()):
            return math.inf, math.inf, math.inf
        ag = np.abs(g)
        return f, float(ag.sum() + np.maximum(-b, 0.0).sum()), float(ag.max())

    def direction(self, w: np.ndarray, par: np.ndarray) -> Direction | str:
        """The QP's step at ``w`` (inputs within the actuator's cap at ``w + d``), or why there is none."""
        self.load(w, par)
        if self._lin() != 0:
            return "linearisation failed"
        o = self.out
        # One sum per block: a NaN or an infinity anywhere makes it non-finite (so would a sum
        # past 1e308, which is no linearisation either).
        if not math.isfinite(sum(float(o[k].sum()) for k in ("grad", "hess", "gap", "band", "C"))):
            return "non-finite linearisation"
        hp = self._hp
        self.status, self.iterations = hp.solve(o)
        if self.status != 0 or not hp.finite():
            hp = self._hp_robust
            self.status, more = hp.solve(o)
            self.iterations += more
            if self.status != 0 or not hp.finite():
                return f"QP: HPIPM status {self.status} after {self.iterations} iterations"
        # The step in the NLP's variables, in C (usv_stage_direction): inputs clipped onto the cap
        # (the actuator's word is final), the NLP's slack the larger of the solver's pair, put on 0
        # within _SNAP of it; and the line search's model terms.
        ptrs = self._post.get(hp)
        if ptrs is None:
            dp = ctypes.POINTER(ctypes.c_double)
            arrays = [hp.u, hp.x, hp.sl, hp.su, self.Z, self.CAP, o["grad"], o["hess"], o["gap"], o["band"],
                      o["cost"]]  # fmt: skip
            ptrs = self._post[hp] = [a.ctypes.data_as(dp) for a in arrays]
        self._direction_c(self.N, *ptrs, self.damping, _SNAP, self._d_ptr, self._dz_ptr, self._res_ptr)
        f, viol, gtd, dhd, step = self._res.tolist()
        return Direction(self._d.copy(), f, viol, gtd, dhd, step)


def compiled_or_raise(f: ca.Function) -> ca.Function:
    """``f`` compiled to C (:func:`baselines.mpc.codegen.library`), ``OSError`` where it cannot be."""
    gen = ca.CodeGenerator(f"{f.name()}.c")
    gen.add(f)
    return ca.external(f.name(), str(library(f.name(), gen.dump())))


_SHIM = Path(__file__).with_name("hpipm_qp.c")


def _shim() -> ctypes.CDLL:
    """The C shim of ``hpipm_qp.c``, compiled against the HPIPM and BLASFEO of CasADi's wheel."""
    root = Path(ca.__file__).parent
    if not (root / "include" / "hpipm_d_ocp_qp_ipm.h").is_file():
        raise OSError(f"CasADi's HPIPM headers are missing from {root / 'include'}")
    libs = sorted(root.glob("libhpipm.so*")) + sorted(root.glob("libhpipm.dylib"))
    if not libs:
        raise OSError(f"CasADi's HPIPM library is missing from {root}")
    path = library("usv_hpipm_qp", _SHIM.read_text(),
                   cflags=("-O2", "-fPIC", "-shared", f"-I{root / 'include'}"),
                   ldflags=(f"-L{root}", "-lhpipm", "-lblasfeo", f"-Wl,-rpath,{root}"))  # fmt: skip
    lib = ctypes.CDLL(str(path))
    dp = ctypes.POINTER(ctypes.c_double)
    ip = ctypes.POINTER(ctypes.c_int)
    lib.usv_qp_new.restype = ctypes.c_void_p
    lib.usv_qp_new.argtypes = [ctypes.c_int, ip, ip, ip, ip, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int,
                               ctypes.c_int, ctypes.c_double, ctypes.c_double, ctypes.c_int]  # fmt: skip
    lib.usv_qp_free.restype = None
    lib.usv_qp_free.argtypes = [ctypes.c_void_p]
    lib.usv_qp_solve.restype = ctypes.c_int
    lib.usv_qp_solve.argtypes = [ctypes.c_void_p] + [dp] * 20 + [ip]
    return lib


_LIB: ctypes.CDLL | None = None


class _Hpipm:
    """One HPIPM problem of fixed size (``hpipm_qp.c``), its solution arrays kept."""

    _IN = ("A", "B", "gap", "Q", "S", "R", "q", "r", "lbu", "ubu", "C", "lg", "ug", "Z", "zl", "zu")

    def __init__(self, N: int, nx: np.ndarray, nu: np.ndarray, nbu: np.ndarray, ng: np.ndarray,
                 nxm: int, num: int, ngm: int, mode: int, iter_max: int, tol: float, mu0: float = 0.0,
                 warm_start: int = 0) -> None:  # fmt: skip
        global _LIB
        if _LIB is None:
            _LIB = _shim()
        self.lib = _LIB
        ip = ctypes.POINTER(ctypes.c_int)
        self._keep = [nx, nu, nbu, ng]
        h = self.lib.usv_qp_new(N, *(a.ctypes.data_as(ip) for a in self._keep), nxm, num, ngm, mode, iter_max, tol, mu0,
                                  warm_start)  # fmt: skip
        if not h:
            raise MemoryError("HPIPM: could not allocate the QP")
        self.handle: ctypes.c_void_p | None = ctypes.c_void_p(h)
        self._answer(N, nxm, num, ngm, self.lib.usv_qp_solve, self.lib.usv_qp_free)

    def _answer(self, N: int, nxm: int, num: int, ngm: int, solve: Any, free: Any) -> None:
        """The solution arrays of a QP of ``N + 1`` stages and the library's solve and free."""
        S = N + 1
        self.u, self.x = np.zeros((S, num)), np.zeros((S, nxm))
        self.sl, self.su = np.zeros((S, ngm)), np.zeros((S, ngm))
        self._iter = ctypes.c_int(0)
        self._ptrs: list[Any] | None = None
        self._src: dict[str, np.ndarray] | None = None
        self._solve = solve
        self._free = free

    def solve(self, out: dict[str, np.ndarray]) -> tuple[int, int]:
        """Load the stacked blocks ``out`` (the mapped stage function's outputs), solve; the
        status and the iteration count (the solution in ``u, x, sl, su``)."""
        if self._src is not out:  # the pointers are the same arrays every call: computed once
            dp = ctypes.POINTER(ctypes.c_double)
            arrays = [out[k] for k in self._IN] + [self.u, self.x, self.sl, self.su]
            self._ptrs = [a.ctypes.data_as(dp) for a in arrays]
            self._src = out
        assert self._ptrs is not None
        assert self.handle is not None, "solve after free"
        status = self._solve(self.handle, *self._ptrs, ctypes.byref(self._iter))
        return int(status), int(self._iter.value)

    def finite(self) -> bool:
        """Whether the last answer is finite (every array of it)."""
        return bool(np.isfinite(self.u).all() and np.isfinite(self.x).all() and np.isfinite(self.sl).all()
                    and np.isfinite(self.su).all())  # fmt: skip

    def __del__(self) -> None:
        h = getattr(self, "handle", None)
        if h is not None and h.value:
            self._free(h)
            self.handle = None


_RIC_SRC = Path(__file__).with_name("riccati_qp.c")
# -O3 and reassociation let the compiler vectorise the 8-long dot products of the recursion (about
# 1.6x faster than -O3 alone, measured); no -ffinite-math-only, so the NaN checks keep their sense.
_RIC_CFLAGS = ("-O3", "-fno-signed-zeros", "-fno-trapping-math", "-fassociative-math", "-fPIC", "-shared")
_RIC_LIB: ctypes.CDLL | None = None


def _ric_lib() -> ctypes.CDLL:
    """``riccati_qp.c`` compiled (:func:`baselines.mpc.codegen.library`: once per machine, cached)."""
    global _RIC_LIB
    if _RIC_LIB is None:
        lib = ctypes.CDLL(str(library("usv_riccati_qp", _RIC_SRC.read_text(), cflags=_RIC_CFLAGS, ldflags=("-lm",))))
        dp = ctypes.POINTER(ctypes.c_double)
        lib.usv_ric_new.restype = ctypes.c_void_p
        lib.usv_ric_new.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_double, ctypes.c_double, ctypes.c_double]
        lib.usv_ric_free.restype = None
        lib.usv_ric_free.argtypes = [ctypes.c_void_p]
        lib.usv_ric_solve.restype = ctypes.c_int
        lib.usv_ric_solve.argtypes = [ctypes.c_void_p] + [dp] * 20 + [ctypes.POINTER(ctypes.c_int)]
        lib.usv_stage_direction.restype = None
        lib.usv_stage_direction.argtypes = ([ctypes.c_int] + [dp] * 11 + [ctypes.c_double, ctypes.c_double]
                                            + [dp] * 3)  # fmt: skip
        _RIC_LIB = lib
    return _RIC_LIB


class _Riccati(_Hpipm):
    """The stage QP solved by ``riccati_qp.c``: the QP HPIPM is given, from the same blocks, into the
    same solution arrays (its status codes too: 0 solved, 1 iteration limit, 3 not finite or a
    reduced Hessian not positive definite; and 4, a QP whose dynamics break the structure the
    recursion exploits: the pose and velocity rows of ``A`` reading the previous input).

    A primal-dual interior-point method (Mehrotra's predictor-corrector, one step length for the
    primal and dual variables, 0.995 of the way to the boundary, the centring target never below a
    tenth of the complementarity tolerance) from HPIPM's cold start (the primal variables 0, every
    inequality's slack at least 0.1, its multiplier ``mu0`` over it).  Where a reduced Hessian
    stops being positive definite at an iterate already within 100 times the tolerances (the
    active rows' weights past what double precision resolves), that iterate is the answer.
    Each Newton system is reduced to the states and inputs (the band slacks eliminated row by row)
    and solved by the classical Riccati recursion, factorised once and solved twice per iteration.
    Written for the problem's block sizes (8 states, 2 inputs, 3 band rows per stage) and compiled
    with the vectorising flags, an iteration costs about a third of one of HPIPM's as CasADi ships
    it (its linear algebra, BLASFEO, built for a generic target), and it needs fewer of them
    (8 against 12, median on the paper's QPs).
    """

    def __init__(self, N: int, iter_max: int, tol: float, mu0: float, tol_comp: float | None = None) -> None:
        self.lib = _ric_lib()
        # Complementarity to a tenth of the other tolerances: at 1e-8 an inactive bound's slack is
        # left 1e-8 / lam from its place and the inputs about 1e-8 of the cap from the exact step.
        # 1e-9 and 1e-10 gave the same closed loops on the comparison suite but for paper-4x, which
        # sits at the rescue rule's threshold and held the band at 1e-9 only (docs/notebook).
        h = self.lib.usv_ric_new(N, iter_max, tol, 1e-1 * tol if tol_comp is None else tol_comp, mu0)
        if not h:
            raise MemoryError("riccati_qp: could not allocate the QP")
        self.handle = ctypes.c_void_p(h)
        self._answer(N, 8, 2, 3, self.lib.usv_ric_solve, self.lib.usv_ric_free)

"""The stage QP's own interior-point method (``baselines/mpc/riccati_qp.c``) against the QP it
solves written out in full and solved by an active-set method, and against HPIPM."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from baselines.mpc.ocp_qp import StageQP, _Hpipm, _Riccati
from baselines.mpc.rti import RTISolver
from tests.baselines.test_nmpc_rt import _small_case

_NX = 8  # a stage's states (the stage blocks' leading size)


def _blocks(out: dict[str, np.ndarray], name: str, rows: int, cols: int) -> np.ndarray:
    """The stacked column-major ``rows x cols`` blocks of one output, as ``(S, rows, cols)``."""
    a = out[name]
    return a.reshape(-1, cols, rows).transpose(0, 2, 1)


def _dense(out: dict[str, np.ndarray]):
    """The stage QP in full: unknowns ``x_1..x_N, u_0..u_{N-1}, sl_1..sl_N, su_1..su_N``, the
    Hessian, gradient, the dynamics as equality rows and the bounds and band rows (with the
    slacks) as two-sided rows, for CasADi's ``conic`` interface."""
    S = out["A"].size // (_NX * _NX)
    N = S - 1
    A, B, Q = _blocks(out, "A", 8, 8), _blocks(out, "B", 8, 2), _blocks(out, "Q", 8, 8)
    Sm, R, C = _blocks(out, "S", 2, 8), _blocks(out, "R", 2, 2), _blocks(out, "C", 3, 8)
    b, q, r = out["gap"].reshape(S, 8), out["q"].reshape(S, 8), out["r"].reshape(S, 2)
    lbu, ubu = out["lbu"].reshape(S, 2), out["ubu"].reshape(S, 2)
    lg, ug = out["lg"].reshape(S, 3), out["ug"].reshape(S, 3)
    Z, zl, zu = out["Z"].reshape(S, 3), out["zl"].reshape(S, 3), out["zu"].reshape(S, 3)
    nX, nU, nS = 8 * N, 2 * N, 3 * N
    n = nX + nU + 2 * nS

    def xi(k):  # k = 1..N
        return np.arange(8 * (k - 1), 8 * k)

    def ui(k):  # k = 0..N-1
        return nX + np.arange(2 * k, 2 * k + 2)

    def sli(k):
        return nX + nU + np.arange(3 * (k - 1), 3 * k)

    def sui(k):
        return nX + nU + nS + np.arange(3 * (k - 1), 3 * k)

    H, g = np.zeros((n, n)), np.zeros(n)
    lbx, ubx = np.full(n, -np.inf), np.full(n, np.inf)
    rows, lo, hi = [], [], []
    for k in range(S):
        if k >= 1:
            X = xi(k)
            H[np.ix_(X, X)] += Q[k]
            g[X] += q[k]
            for s_i, z in ((sli(k), zl[k]), (sui(k), zu[k])):
                H[s_i, s_i] += Z[k]
                g[s_i] += z
                lbx[s_i] = 0.0
            for i in range(3):  # lg - sl <= C x <= ug + su
                row = np.zeros(n)
                row[X] = C[k, i]
                row[sli(k)[i]] = 1.0
                rows.append(row), lo.append(lg[k, i]), hi.append(np.inf)
                row = np.zeros(n)
                row[X] = C[k, i]
                row[sui(k)[i]] = -1.0
                rows.append(row), lo.append(-np.inf), hi.append(ug[k, i])
        if k < N:
            U = ui(k)
            H[np.ix_(U, U)] += R[k]
            g[U] += r[k]
            lbx[U], ubx[U] = lbu[k], ubu[k]
            if k >= 1:
                H[np.ix_(U, xi(k))] += Sm[k]
                H[np.ix_(xi(k), U)] += Sm[k].T
            for i in range(8):  # x_{k+1} - A x_k - B u_k = b_k
                row = np.zeros(n)
                row[xi(k + 1)[i]] = 1.0
                if k >= 1:
                    row[xi(k)] -= A[k][i]
                row[U] -= B[k][i]
                rows.append(row), lo.append(b[k, i]), hi.append(b[k, i])
    return H, g, np.array(rows), np.array(lo), np.array(hi), lbx, ubx, (xi, ui, sli, sui, N)


def _reference(out):
    """The full QP solved by qpOASES, an active-set method (on the active set it ends on,
    exact): the inputs ``(N, 2)``, states ``(N, 8)`` and slack pairs ``(N, 3)`` each, and the
    optimal value."""
    H, g, Aeq, lo, hi, lbx, ubx, (xi, ui, sli, sui, N) = _dense(out)
    qp = ca.conic("ref", "qpoases", {"h": ca.DM(H).sparsity(), "a": ca.DM(Aeq).sparsity()},
                  {"printLevel": "none", "error_on_fail": False, "nWSR": 10000})  # fmt: skip
    sol = qp(h=H, g=g, a=Aeq, lba=lo, uba=hi, lbx=lbx, ubx=ubx)
    assert qp.stats()["success"]
    y = np.asarray(sol["x"]).ravel()
    u = np.array([y[ui(k)] for k in range(N)])
    x = np.array([y[xi(k)] for k in range(1, N + 1)])
    sl = np.array([y[sli(k)] for k in range(1, N + 1)])
    su = np.array([y[sui(k)] for k in range(1, N + 1)])
    return u, x, sl, su, float(0.5 * y @ H @ y + g @ y)


def _stage_qps():
    """Three QPs of a real MPC call on a short horizon: as it is (at the shifted guess: small
    gaps, inside the band), and with the band of the first two nodes moved by +3 and by -3
    (where the ship cannot be by then: the lower rows' slacks carry them, then the upper's)."""
    prob, p, lbx, ubx, w = _small_case()
    rt = RTISolver(prob, damping=0.1, qp="riccati")
    assert rt.qp == "riccati"
    st = rt.stage
    assert st is not None
    st.load(w, p)
    assert st._lin() == 0
    out = {k: st.out[k].copy() for k in _Hpipm._IN}
    outs = [out]
    for shift in (3.0, -3.0):
        moved = {k: v.copy() for k, v in out.items()}
        for k in ("lg", "ug"):
            moved[k].reshape(-1, 3)[1:3] += shift
        outs.append(moved)
    return outs, st.N


@pytest.fixture(scope="module")
def stage_qps():
    return _stage_qps()


def _objective(out, u, x, sl, su):
    H, g, *_, (xi, ui, sli, sui, N) = _dense(out)
    y = np.zeros(g.size)
    for k in range(N):
        y[ui(k)] = u[k]
        y[xi(k + 1)] = x[k]
        y[sli(k + 1)] = sl[k]
        y[sui(k + 1)] = su[k]
    return float(0.5 * y @ H @ y + g @ y)


@pytest.mark.parametrize("case", [0, 1, 2])
def test_riccati_solves_the_full_qp(stage_qps, case):
    """The Riccati interior point ends at the QP's solution: the inputs, states and slacks the
    active-set method finds on the QP written out in full, and its optimal value."""
    outs, N = stage_qps
    out = outs[case]
    ric = _Riccati(N, 50, 1e-8, 1e2)
    status, iters = ric.solve(out)
    assert status == 0 and 0 < iters < 50
    u, x, sl, su, fopt = _reference(out)
    if case == 1:
        assert sl.max() > 1e-3  # the band is left below: the lower rows' slacks carry it
    if case == 2:
        assert su.max() > 1e-3  # and above: the upper rows' slacks
    np.testing.assert_allclose(ric.u[:N], u, rtol=0, atol=1e-6)
    np.testing.assert_allclose(ric.x[1:], x, rtol=0, atol=1e-6 * max(1.0, np.abs(x).max()))
    np.testing.assert_allclose(np.maximum(ric.sl[1:], ric.su[1:]), np.maximum(sl, su), rtol=0, atol=1e-6)
    # Feasible to the tolerance: the input bounds, the slacks' sign.
    lbu, ubu = out["lbu"].reshape(-1, 2)[:N], out["ubu"].reshape(-1, 2)[:N]
    assert np.all(ric.u[:N] >= lbu - 1e-8) and np.all(ric.u[:N] <= ubu + 1e-8)
    assert ric.sl.min() >= -1e-12 and ric.su.min() >= -1e-12
    f = _objective(out, ric.u[:N], ric.x[1:], ric.sl[1:], ric.su[1:])
    assert f == pytest.approx(fopt, rel=1e-7, abs=1e-7)


@pytest.mark.parametrize("case", [0, 1, 2])
def test_riccati_equals_hpipm(stage_qps, case):
    """The same QP from the same blocks: HPIPM's answer, to both solvers' tolerances."""
    outs, N = stage_qps
    out = outs[case]
    nx = np.array([0] + [8] * N, dtype=np.intc)
    nu = np.array([2] * N + [0], dtype=np.intc)
    ng = np.array([0] + [3] * N, dtype=np.intc)
    hp = _Hpipm(N, nx, nu, nu.copy(), ng, 8, 2, 3, 3, 100, 1e-10, 0.0)
    ric = _Riccati(N, 50, 1e-8, 1e2)
    assert hp.solve(out)[0] == 0 and ric.solve(out)[0] == 0
    np.testing.assert_allclose(ric.u[:N], hp.u[:N], rtol=0, atol=1e-5)
    np.testing.assert_allclose(ric.x[1:], hp.x[1:], rtol=0, atol=1e-5 * max(1.0, np.abs(hp.x).max()))


def test_riccati_reports_the_iteration_limit(stage_qps):
    """Stopped before it converges, it says so (status 1), and the stage QP then asks HPIPM's
    robust mode, whose answer the step carries."""
    outs, N = stage_qps
    ric = _Riccati(N, 2, 1e-8, 1e2)
    assert ric.solve(outs[1]) == (1, 2)
    prob, p, lbx, ubx, w = _small_case()
    full = StageQP(prob, 0.1, codegen=False)
    capped = StageQP(prob, 0.1, codegen=False)
    capped._hp = _Riccati(capped.N, 2, 1e-8, 1e2)
    d_full, d_capped = full.direction(w, p), capped.direction(w, p)
    assert not isinstance(d_full, str) and not isinstance(d_capped, str)
    assert capped.iterations > 2  # HPIPM's robust iterations counted after the two
    np.testing.assert_allclose(d_capped.d, d_full.d, rtol=0, atol=1e-5 * max(1.0, np.abs(d_full.d).max()))


def test_stage_qp_solver_is_validated():
    prob, *_ = _small_case(periods=1)
    with pytest.raises(ValueError, match="solver must be 'riccati' or 'hpipm'"):
        StageQP(prob, solver="osqp")


def test_riccati_converges_on_perturbed_qps():
    """Forty QPs linearised around guesses whose headings are moved by up to 3 rad, with the band
    of the first nodes moved by up to 3 either way: every one solved (status 0, no hand-over to
    HPIPM), at the answer of the full QP's active-set solve (1e-4 of the cap: some are degenerate,
    with weakly active bounds, where interior points part by about the square root of their
    complementarity; HPIPM's robust mode stops at its iteration limit on some of them)."""
    prob, p, lbx, ubx, w = _small_case()
    st = StageQP(prob, 0.1, codegen=False)
    N = st.N
    ric = _Riccati(N, 50, 1e-8, 1e2)
    rng = np.random.default_rng(7)
    heading = np.asarray(prob.split(np.arange(prob.n_w, dtype=float))[1])[:, 2].astype(int)
    for _ in range(40):
        w2 = w.copy()
        w2[heading] += rng.uniform(-3.0, 3.0, heading.size)
        st.load(w2, p)
        assert st._lin() == 0
        out = {k: st.out[k].copy() for k in _Hpipm._IN}
        shift = rng.uniform(-3.0, 3.0)
        for k in ("lg", "ug"):
            out[k].reshape(-1, 3)[1:3] += shift
        status, iters = ric.solve(out)
        assert status == 0, (status, iters)
        np.testing.assert_allclose(ric.u[:N], _reference(out)[0], rtol=0, atol=1e-4)


def test_a_qp_off_the_structure_goes_to_hpipm(stage_qps):
    """The recursion uses the dynamics' Jacobian as its 6 x 6 pose-and-velocity block; a QP whose
    Jacobian reads the previous input is refused (status 4), and the stage QP then takes HPIPM's
    robust answer: the step an HPIPM-only stage QP gives on the same QP (to 1e-3 of its size:
    HPIPM's two modes part by up to 1e-4 of the cap on it)."""
    outs, N = stage_qps
    bad = {k: v.copy() for k, v in outs[0].items()}
    bad["A"].reshape(-1, 8, 8)[1, 6, 0] = 1e-3  # stage 1: column 6 (the previous input), row 0
    assert _Riccati(N, 50, 1e-8, 1e2).solve(bad) == (4, 0)
    prob, p, lbx, ubx, w = _small_case()
    steps = []
    for solver in ("riccati", "hpipm"):
        st = StageQP(prob, 0.1, codegen=False, solver=solver)
        lin = st._lin

        def off_structure(lin=lin, st=st):
            ret = lin()
            st.out["A"].reshape(-1, 8, 8)[1, 6, 0] = 1e-3
            return ret

        st._lin = off_structure
        d = st.direction(w, p)
        assert not isinstance(d, str), d
        assert st.status == 0
        if solver == "riccati":
            assert st._hp.solve(st.out) == (4, 0)  # it was refused: the step is HPIPM's
        steps.append(d.d)
    np.testing.assert_allclose(steps[0], steps[1], rtol=0, atol=1e-3 * max(1.0, np.abs(steps[1]).max()))

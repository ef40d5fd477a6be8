"""Compiled kernels of both controllers: one implementation, per vehicle, batched over ``N``.

A controller's data is packed like the engine's (:mod:`usv_gym.layout`), its columns named here:

``C`` (N, ``C_COLS``) float64, per vehicle, packed from its scenario
    a built-in reference's parameters, a user reference's values at the sample time, the model
    row ``M`` the controller believes, the actuator's scale.
``Z`` (N, ``Z_STATE + n_state + n_terms``) float64, per vehicle, the controller's state
    the time of its last sample, its internal state ``x`` (β, observer states, NN weights) and
    the *sample terms* ``T`` frozen over a control period (``Z_STATE + n_state`` onwards).
``O`` (N, ``O_COLS``) float64, written by every sample
    the force ``τ``, ``β̇`` and three flags (0 or 1).

Model rows ``M`` (``M_COLS``): ``m11, m22, m23, m33, m̄33`` followed by the 19 packed
coefficients (:meth:`usv_gym.params.VesselParams.packed`).  Sample terms ``T`` (``N_TERMS``, then
for ANNC ``S_1(u)`` and ``S_2(v, r)`` of (48)): ``u, v, r``, ``α_1..α_3`` (22)-(24),
``α̇_1..α̇_3``, ``z_21`` (13), the cross terms of (37)-(39)/(55)-(57), ``φ_u, φ_v, φ_r`` (11),
``f_u, f_v, f_r`` (12), the edge flags.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from usv_gym import core as UC
from usv_gym import kernels as UK
from usv_gym import layout as UL
from usv_gym.layout import Columns
from usv_gym.params import N_PACKED

# -- the sample terms T -------------------------------------------------------------------------------
_T = Columns("T")
T_U = _T.col("u")
T_V = _T.col("v")
T_R = _T.col("r")
T_ALPHA, T_ALPHA_END = _T.cols("alpha", 3)
T_DALPHA, T_DALPHA_END = _T.cols("dalpha", 3)
T_Z21 = _T.col("z21")
T_CROSS, T_CROSS_END = _T.cols("cross", 3)
T_PHI, T_PHI_END = _T.cols("phi", 3)
T_F, T_F_END = _T.cols("f", 3)
T_SAT, T_SAT_END = _T.cols("sat", 3)  # the measured error was at the band's edge (1.0)
N_TERMS = _T.width  # then ANNC's RBF features
T_FIELDS = _T.fields

# -- the model row M ----------------------------------------------------------------------------------
_M = Columns("M")
M_M11 = _M.col("m11")
M_M22 = _M.col("m22")
M_M23 = _M.col("m23")
M_M33 = _M.col("m33")
M_MB33 = _M.col("mb33")  # m̄33 = m22 m33 - m23²
M_P, M_P_END = _M.cols("P", N_PACKED)  # VesselParams.packed (the damping part is read)
M_COLS = _M.width
M_FIELDS = _M.fields

# -- C: per vehicle, from its scenario ----------------------------------------------------------------
_C = Columns("C")
C_REF_PAR, C_REF_PAR_END = _C.cols("ref_par", UK.N_REF_PARAMS)
C_REF_EXT, C_REF_EXT_END = _C.cols("ref_ext", 9)  # η_d, η̇_d, η̈_d of a user reference
C_M, C_M_END = _C.cols("M", M_COLS)
C_SCALE, C_SCALE_END = _C.cols("scale", 2)  # N, N·m per unit action
C_COLS = _C.width
C_FIELDS = _C.fields

# -- Z: per vehicle, the controller's state (the state's and the terms' widths are the controller's) ---
Z_T_PREV = 0  # s, the time of the last sample
Z_STATE = 1  # the state x (n_state columns), then the sample terms T

# -- O: per vehicle, what a sample returns ------------------------------------------------------------
_O = Columns("O")
O_TAU, O_TAU_END = _O.cols("tau", 2)  # N, N·m (0 where not finite)
O_BETA_DOT = _O.col("beta_dot")
O_STATE_NON_FINITE = _O.col("state_non_finite")  # the state overflowed and was restarted
O_TAU_NON_FINITE = _O.col("tau_non_finite")  # τ was not finite and was set to 0
O_CLIPPED = _O.col("clipped")  # the action box cut τ
O_COLS = _O.width
O_FIELDS = _O.fields

# MBC parameter vector: k11 k12 k13 k21 k22 k31 kd1 kd21 kd22 eps1 eps2 edge
MBC_NP = 12
# ANNC parameter vector: k11 k12 k13 k41 k51 k52 g1 g2 g3 s1 s2 s3 kd3 kd41 kd42 kwu kwv kwr eps1 eps2 edge
#                        u_width vr_width width_factor
ANNC_NP = 24


@numba.njit(cache=True, inline="always")
def transverse1(beta, m22, m23, eps1, eps2, out):
    """``h̄_0, h_1, h_2, ∂h_1/∂β, ∂h_2/∂β`` of (30)-(31) into ``out[:5]``; when ``out`` has 7
    entries, also ``sin² h̄_0, cos² h̄_0`` (reused by ``Q⁻¹``, so they are computed once)."""
    h0 = eps2 * math.atan(beta)
    sn = math.sin(h0)
    cs = math.cos(h0)
    g = eps1 * eps2 / (1.0 + beta * beta)
    out[0] = h0
    out[1] = eps1 / (2.0 * m22) * (h0 + sn * cs)
    out[2] = eps1 / (2.0 * m23) * (h0 - sn * cs)
    out[3] = g * cs * cs / m22
    out[4] = g * sn * sn / m23
    if out.shape[0] >= 7:
        out[5] = sn * sn
        out[6] = cs * cs


@numba.njit(cache=True, inline="always")
def _q_inverse_sq(beta, s2, c2, m22, m23, mb33, eps1, eps2, out):
    g = (1.0 + beta * beta) / (eps1 * eps2)
    out[0, 0] = -mb33 * s2 / m23
    out[0, 1] = mb33 * c2 / m22
    out[1, 0] = -m22 * g
    out[1, 1] = -m23 * g


@numba.njit(cache=True)
def q_inverse1(beta, h0, m22, m23, mb33, eps1, eps2, out):
    """``Q⁻¹`` of (32) into ``out`` (2, 2)."""
    sn = math.sin(h0)
    cs = math.cos(h0)
    _q_inverse_sq(beta, sn * sn, cs * cs, m22, m23, mb33, eps1, eps2, out)


@numba.njit(cache=True, error_model="numpy")  # as controller_step, which calls it
def virtual_control1(eta, nu, ref, bv, k1, edge, T, scratch):
    """Step 1 of the design for one vehicle: ``α``, ``α̇`` (closed form, see docs/paper-notes.md), ``z_1``, ``p``.

    ``ref`` (9,) is ``η_d, η̇_d, η̈_d``; ``bv`` (6, 3) the bound values; ``scratch`` (16,).  Writes ``T[3:13]`` and the
    edge flags ``T[19:22]``; returns nothing.  Errors at or past ``(1 - edge)`` of a bound are
    saturated there (the barrier is undefined on the bound).
    """
    psi = eta[2]
    c = math.cos(psi)
    s = math.sin(psi)
    u = nu[0]
    v = nu[1]
    r = nu[2]
    edot0 = u * c - v * s - ref[3]
    edot1 = u * s + v * c - ref[4]
    edot2 = r - ref[5]
    bp = scratch[0:7]
    Psi = scratch[7:10]
    dPsi = scratch[10:13]
    zp = scratch[13:16]
    for a in range(3):
        lo = -(1.0 - edge) * bv[0, a]
        hi = (1.0 - edge) * bv[1, a]
        e = eta[a] - ref[a]
        T[T_SAT + a] = 1.0 if (e <= lo or e >= hi) else 0.0
        e = min(max(e, lo), hi)
        UK.barrier(e, bv[0, a], bv[1, a], bv[2, a], bv[3, a], bv[4, a], bv[5, a], bp)
        z, p, l, p_e, p_t, l_e, l_t = bp[0], bp[1], bp[2], bp[3], bp[4], bp[5], bp[6]
        ed = edot0 if a == 0 else (edot1 if a == 1 else edot2)
        zdot = p * ed + l
        pdot = p_e * ed + p_t
        ldot = l_e * ed + l_t
        num = -k1[a] * z - l
        # Ψ_1, Ψ_2 of (22)-(23) and α_3 of (24) share one form: p⁻¹(-k z - l) + η̇_d.
        Psi[a] = num / p + ref[3 + a]
        dPsi[a] = -pdot / (p * p) * num + (-k1[a] * zdot - ldot) / p + ref[6 + a]
        zp[a] = z * p
    a1 = c * Psi[0] + s * Psi[1]
    a2 = -s * Psi[0] + c * Psi[1]
    T[T_ALPHA] = a1
    T[T_ALPHA + 1] = a2
    T[T_ALPHA + 2] = Psi[2]
    T[T_DALPHA] = r * a2 + c * dPsi[0] + s * dPsi[1]
    T[T_DALPHA + 1] = -r * a1 - s * dPsi[0] + c * dPsi[1]
    T[T_DALPHA + 2] = dPsi[2]
    T[T_Z21] = u - a1
    T[T_CROSS] = -zp[0] * c - zp[1] * s
    T[T_CROSS + 1] = zp[0] * s - zp[1] * c
    T[T_CROSS + 2] = -zp[2]


@numba.njit(cache=True, error_model="numpy")  # as controller_step, which calls it
def expanded1(nu, M, T, with_damping):
    """``φ_u, φ_v, φ_r`` of (11) and, if ``with_damping``, ``f_u, f_v, f_r`` of (12) into ``T``."""
    u = nu[0]
    v = nu[1]
    r = nu[2]
    m11, m22, m23, m33, mb33 = M[M_M11], M[M_M22], M[M_M23], M[M_M33], M[M_MB33]
    T[T_U] = u
    T[T_V] = v
    T[T_R] = r
    T[T_PHI] = (m22 * v * r + m23 * r * r) / m11
    T[T_PHI + 1] = ((-m11 * m33 + m23 * m23) * u * r + (m22 * m23 - m11 * m23) * u * v) / mb33
    T[T_PHI + 2] = ((m11 * m22 - m22 * m22) * u * v + (m11 * m23 - m22 * m23) * u * r) / mb33
    if with_damping:
        P = M[M_P:M_P_END]
        au = abs(u)
        av = abs(v)
        ar = abs(r)
        d11 = -(P[4] + P[5] * au + P[6] * u * u)
        d22 = -(P[7] + P[8] * av + P[9] * ar)
        d23 = -(P[10] + P[11] * av + P[12] * ar)
        d32 = -(P[13] + P[14] * av + P[15] * ar)
        d33 = -(P[16] + P[17] * av + P[18] * ar)
        T[T_F] = d11 * u / m11
        T[T_F + 1] = -(m23 * d32 * v - m33 * d22 * v + m23 * d33 * r - m33 * d23 * r) / mb33
        T[T_F + 2] = -(m23 * d22 * v - m22 * d32 * v - m22 * d33 * r + m23 * d23 * r) / mb33
    else:
        T[T_F] = 0.0
        T[T_F + 1] = 0.0
        T[T_F + 2] = 0.0


# -- shared by both controllers: the second backstepping step's sway-yaw part -----------------------


@numba.njit(cache=True, inline="always")
def _z3(beta, T, M, eps1, eps2, tr):
    """``z_22, z_23`` of (13) with the transverse functions (30) at ``β`` (fills ``tr``)."""
    transverse1(beta, M[M_M22], M[M_M23], eps1, eps2, tr)
    return T[T_V] - T[T_ALPHA + 1] - tr[1], T[T_R] - T[T_ALPHA + 2] - tr[2]


@numba.njit(cache=True, inline="always")
def _finish(out, tau_u, zb22, zb31, z22, z23, beta, M, eps1, eps2, tr, Qi):
    """``[τ_r, β̇] = Q⁻¹ [z̄_22, z̄_31]`` ((38)-(39), (56)-(57)) and the outputs both laws share."""
    _q_inverse_sq(beta, tr[5], tr[6], M[M_M22], M[M_M23], M[M_MB33], eps1, eps2, Qi)
    out[0] = tau_u
    out[1] = Qi[0, 0] * zb22 + Qi[0, 1] * zb31
    out[2] = Qi[1, 0] * zb22 + Qi[1, 1] * zb31
    out[3] = z22
    out[4] = z23
    out[8] = tr[3]
    out[9] = tr[4]


@numba.njit(cache=True)
def _q_times(M, lw, tau_r):
    """``Q [τ_r, β̇]`` of (28) from the laws' outputs ``lw`` (β̇ and ∂h/∂β)."""
    return -M[M_M23] / M[M_MB33] * tau_r - lw[8] * lw[2], M[M_M22] / M[M_MB33] * tau_r - lw[9] * lw[2]


# -- MBC, §3 ----------------------------------------------------------------------------------------


@numba.njit(cache=True, error_model="numpy")  # as controller_step, which calls it
def mbc_laws(x, T, M, q, out, tr, Qi):
    """Control laws (37)-(39) with observers (33), (35) for state ``x = [β, ξ_1, ξ_2]``.

    ``out`` (10,): ``τ_u, τ_r, β̇, z_22, z_23, τ̂_wu, τ̂_wv, τ̂_wr, ∂h_1/∂β, ∂h_2/∂β``;
    ``tr`` (7,) and ``Qi`` (2, 2) are scratch (no allocation in the RK4 loop).
    """
    z22, z23 = _z3(x[0], T, M, q[9], q[10], tr)
    tw_u = x[1] + q[6] * T[T_Z21]
    tw_v = x[2] + q[7] * z22
    tw_r = x[3] + q[8] * z23
    tau_u = M[M_M11] * (-q[5] * T[T_Z21] - T[T_PHI] + T[T_F] - tw_u + T[T_DALPHA] + T[T_CROSS])
    zb22 = -q[3] * z22 - T[T_PHI + 1] + T[T_F + 1] + T[T_DALPHA + 1] - tw_v + T[T_CROSS + 1]
    zb31 = -q[4] * z23 - T[T_PHI + 2] + T[T_F + 2] + T[T_DALPHA + 2] - tw_r + T[T_CROSS + 2]
    _finish(out, tau_u, zb22, zb31, z22, z23, x[0], M, q[9], q[10], tr, Qi)
    out[5] = tw_u
    out[6] = tw_v
    out[7] = tw_r


@numba.njit(cache=True)
def mbc_deriv(x, T, M, q, tau_u, tau_r, dx, lw, tr, Qi):
    """``ẋ`` of the MBC state with the applied ``τ`` held: (39), (33), (35)."""
    mbc_laws(x, T, M, q, lw, tr, Qi)
    q_v, q_r = _q_times(M, lw, tau_r)
    dx[0] = lw[2]
    dx[1] = T[T_Z21] - q[6] * (T[T_PHI] - T[T_F] + tau_u / M[M_M11] - T[T_DALPHA] + lw[5])
    dx[2] = lw[3] - q[7] * (T[T_PHI + 1] - T[T_F + 1] + q_v - T[T_DALPHA + 1]) - q[7] * lw[6]
    dx[3] = lw[4] - q[8] * (T[T_PHI + 2] - T[T_F + 2] + q_r - T[T_DALPHA + 2]) - q[8] * lw[7]


@numba.njit(cache=True)
def mbc_rates(x0, x1, x2, x3, T, M, q, tau_u, tau_r):
    """:func:`mbc_deriv` in registers: ``ẋ`` of ``[β, ξ_1, ξ_2, ξ_3]`` as a tuple, the same
    arithmetic in the same order (so the same numbers) with no scratch arrays, for the RK4
    stages of the sampled-data step."""
    m11, m22, m23, mb33 = M[M_M11], M[M_M22], M[M_M23], M[M_MB33]
    eps1, eps2 = q[9], q[10]
    beta = x0
    # Transverse functions (30)-(31) at β, as transverse1.
    h0 = eps2 * math.atan(beta)
    sn = math.sin(h0)
    cs = math.cos(h0)
    g = eps1 * eps2 / (1.0 + beta * beta)
    h1 = eps1 / (2.0 * m22) * (h0 + sn * cs)
    h2 = eps1 / (2.0 * m23) * (h0 - sn * cs)
    dh1 = g * cs * cs / m22
    dh2 = g * sn * sn / m23
    z21 = T[T_Z21]
    z22 = T[T_V] - T[T_ALPHA + 1] - h1
    z23 = T[T_R] - T[T_ALPHA + 2] - h2
    # Observers (33), (35) and the laws (37)-(39), as mbc_laws.
    tw_u = x1 + q[6] * z21
    tw_v = x2 + q[7] * z22
    tw_r = x3 + q[8] * z23
    zb22 = -q[3] * z22 - T[T_PHI + 1] + T[T_F + 1] + T[T_DALPHA + 1] - tw_v + T[T_CROSS + 1]
    zb31 = -q[4] * z23 - T[T_PHI + 2] + T[T_F + 2] + T[T_DALPHA + 2] - tw_r + T[T_CROSS + 2]
    gq = (1.0 + beta * beta) / (eps1 * eps2)  # the β̇ row of Q⁻¹ (32); ẋ needs no τ_r row
    beta_dot = (-m22 * gq) * zb22 + (-m23 * gq) * zb31
    q_v = -m23 / mb33 * tau_r - dh1 * beta_dot
    q_r = m22 / mb33 * tau_r - dh2 * beta_dot
    return (
        beta_dot,
        z21 - q[6] * (T[T_PHI] - T[T_F] + tau_u / m11 - T[T_DALPHA] + tw_u),
        z22 - q[7] * (T[T_PHI + 1] - T[T_F + 1] + q_v - T[T_DALPHA + 1]) - q[7] * tw_v,
        z23 - q[8] * (T[T_PHI + 2] - T[T_F + 2] + q_r - T[T_DALPHA + 2]) - q[8] * tw_r,
    )


@numba.njit(cache=True, inline="always")
def _mbc_stage_rest(h0, sn, cs, x0, x1, x2, x3, q, k):
    """:func:`mbc_rates` at ``x`` given ``h̄_0 = ε_2 atan β`` and its sine and cosine, with the
    factors ``k`` that stay fixed over the period computed once by :func:`_mbc_period_factors`
    (each the same subexpression, so the same numbers): 4 divisions per stage instead of 9."""
    e12, m22, m23, ch1, ch2, va, ra, z21, qz21, ku, tv, tr = k[0], k[1], k[2], k[3], k[4], k[5], k[6], k[7], k[8], \
        k[9], k[10], k[11]  # fmt: skip
    phv, fv, dav, crv, pfv, phr, fr, dar, crr, pfr = k[12], k[13], k[14], k[15], k[16], k[17], k[18], k[19], k[20], \
        k[21]  # fmt: skip
    beta = x0
    bb = 1.0 + beta * beta
    g = e12 / bb
    h1 = ch1 * (h0 + sn * cs)
    h2 = ch2 * (h0 - sn * cs)
    dh1 = g * cs * cs / m22
    dh2 = g * sn * sn / m23
    z22 = va - h1
    z23 = ra - h2
    tw_u = x1 + qz21
    tw_v = x2 + q[7] * z22
    tw_r = x3 + q[8] * z23
    zb22 = -q[3] * z22 - phv + fv + dav - tw_v + crv
    zb31 = -q[4] * z23 - phr + fr + dar - tw_r + crr
    gq = bb / e12
    beta_dot = (-m22 * gq) * zb22 + (-m23 * gq) * zb31
    q_v = tv - dh1 * beta_dot
    q_r = tr - dh2 * beta_dot
    return (
        beta_dot,
        z21 - q[6] * (ku + tw_u),
        z22 - q[7] * (pfv + q_v - dav) - q[7] * tw_v,
        z23 - q[8] * (pfr + q_r - dar) - q[8] * tw_r,
    )


@numba.njit(cache=True, inline="always")
def _mbc_stage(x0, x1, x2, x3, q, k):
    """One RK4 stage of the MBC state: the transverse functions' ``h̄_0`` of (30) at ``β = x0``,
    its sine and cosine, then :func:`_mbc_stage_rest`."""
    h0 = q[10] * math.atan(x0)
    return _mbc_stage_rest(h0, math.sin(h0), math.cos(h0), x0, x1, x2, x3, q, k)


@numba.njit(cache=True, inline="always")
def _mbc_stage_pair(x, y, q, kx, ky):
    """:func:`_mbc_stage` of two vehicles' states (tuples of 4), the library calls ordered
    ``atan, atan, sin/cos, sin/cos``: each call is a chain of dependent operations the compiler
    does not reorder, so two independent ones in a row let the processor overlap them.  Each
    state sees exactly the operations of :func:`_mbc_stage`."""
    hx = q[10] * math.atan(x[0])
    hy = q[10] * math.atan(y[0])
    sx = math.sin(hx)
    cx = math.cos(hx)
    sy = math.sin(hy)
    cy = math.cos(hy)
    return (
        _mbc_stage_rest(hx, sx, cx, x[0], x[1], x[2], x[3], q, kx),
        _mbc_stage_rest(hy, sy, cy, y[0], y[1], y[2], y[3], q, ky),
    )


@numba.njit(cache=True, inline="always")
def _mbc_period_factors(T, M, q, tau_u, tau_r):
    """The factors of :func:`mbc_rates` that the frozen sample ``T`` and the held ``τ`` fix for
    the whole period, each formed exactly as there (left to right), so every stage computes the
    same numbers."""
    m11, m22, m23, mb33 = M[M_M11], M[M_M22], M[M_M23], M[M_MB33]
    eps1, eps2 = q[9], q[10]
    return (eps1 * eps2, m22, m23, eps1 / (2.0 * m22), eps1 / (2.0 * m23), T[T_V] - T[T_ALPHA + 1],
            T[T_R] - T[T_ALPHA + 2], T[T_Z21], q[6] * T[T_Z21], T[T_PHI] - T[T_F] + tau_u / m11 - T[T_DALPHA],
            -m23 / mb33 * tau_r, m22 / mb33 * tau_r,
            T[T_PHI + 1], T[T_F + 1], T[T_DALPHA + 1], T[T_CROSS + 1], T[T_PHI + 1] - T[T_F + 1],
            T[T_PHI + 2], T[T_F + 2], T[T_DALPHA + 2], T[T_CROSS + 2], T[T_PHI + 2] - T[T_F + 2])  # fmt: skip


@numba.njit(cache=True, inline="always")
def _mbc_rk4(x0, x1, x2, x3, q, k, dt):
    """One RK4 step of length ``dt`` of the MBC state (period factors ``k``), in registers."""
    a0, a1, a2, a3 = _mbc_stage(x0, x1, x2, x3, q, k)
    b0, b1, b2, b3 = _mbc_stage(x0 + 0.5 * dt * a0, x1 + 0.5 * dt * a1, x2 + 0.5 * dt * a2, x3 + 0.5 * dt * a3, q, k)
    c0, c1, c2, c3 = _mbc_stage(x0 + 0.5 * dt * b0, x1 + 0.5 * dt * b1, x2 + 0.5 * dt * b2, x3 + 0.5 * dt * b3, q, k)
    d0, d1, d2, d3 = _mbc_stage(x0 + dt * c0, x1 + dt * c1, x2 + dt * c2, x3 + dt * c3, q, k)
    return (
        x0 + dt / 6.0 * (a0 + 2.0 * b0 + 2.0 * c0 + d0),
        x1 + dt / 6.0 * (a1 + 2.0 * b1 + 2.0 * c1 + d1),
        x2 + dt / 6.0 * (a2 + 2.0 * b2 + 2.0 * c2 + d2),
        x3 + dt / 6.0 * (a3 + 2.0 * b3 + 2.0 * c3 + d3),
    )


@numba.njit(cache=True, inline="always")
def _axpy4(x, a, d):
    """``x + a d`` for 4-tuples (an RK4 stage's argument)."""
    return (x[0] + a * d[0], x[1] + a * d[1], x[2] + a * d[2], x[3] + a * d[3])


@numba.njit(cache=True, inline="always")
def _rk4_sum4(x, dt, a, b, c, d):
    """``x + dt/6 (a + 2b + 2c + d)`` for 4-tuples, as :func:`_mbc_rk4` writes it."""
    return (
        x[0] + dt / 6.0 * (a[0] + 2.0 * b[0] + 2.0 * c[0] + d[0]),
        x[1] + dt / 6.0 * (a[1] + 2.0 * b[1] + 2.0 * c[1] + d[1]),
        x[2] + dt / 6.0 * (a[2] + 2.0 * b[2] + 2.0 * c[2] + d[2]),
        x[3] + dt / 6.0 * (a[3] + 2.0 * b[3] + 2.0 * c[3] + d[3]),
    )


@numba.njit(cache=True, inline="always")
def _mbc_rk4_pair(x, y, q, kx, ky, dtx, dty):
    """:func:`_mbc_rk4` of two states (4-tuples) at once, stage by stage (:func:`_mbc_stage_pair`)."""
    ax, ay = _mbc_stage_pair(x, y, q, kx, ky)
    bx, by = _mbc_stage_pair(_axpy4(x, 0.5 * dtx, ax), _axpy4(y, 0.5 * dty, ay), q, kx, ky)
    cx, cy = _mbc_stage_pair(_axpy4(x, 0.5 * dtx, bx), _axpy4(y, 0.5 * dty, by), q, kx, ky)
    dx, dy = _mbc_stage_pair(_axpy4(x, dtx, cx), _axpy4(y, dty, cy), q, kx, ky)
    return _rk4_sum4(x, dtx, ax, bx, cx, dx), _rk4_sum4(y, dty, ay, by, cy, dy)


# error_model="numpy": no division of the advance can be by zero (1 + β² >= 1, ε_1 ε_2 > 0 by
# MBCParams, m22 > 0 by VesselParams, m23 > 0 checked when the controller packs its model), so
# numba's zero-division checks, a branch after every division of every stage, only split the
# stages into blocks the compiler cannot schedule across; without them the numbers are the same.
@numba.njit(cache=True, error_model="numpy")
def mbc_advance(x, T, M, q, tau_u, tau_r, h, substeps):
    """The MBC state ``x`` (4,) advanced over ``h`` in place: ``substeps`` RK4 steps of
    :func:`mbc_rates` with the sample ``T`` frozen and the applied ``τ`` held (the stages in
    registers, the period's constant factors computed once)."""
    dt = h / substeps
    k = _mbc_period_factors(T, M, q, tau_u, tau_r)
    x0, x1, x2, x3 = x[0], x[1], x[2], x[3]
    for _ in range(substeps):
        x0, x1, x2, x3 = _mbc_rk4(x0, x1, x2, x3, q, k, dt)
    x[0], x[1], x[2], x[3] = x0, x1, x2, x3


@numba.njit(cache=True, error_model="numpy")
def mbc_advance_pair(x, y, Tx, Ty, Mx, My, q, taux, tauy, hx, hy, substeps):
    """:func:`mbc_advance` of two vehicles' states ``x`` and ``y`` at once, stage by stage.

    Each stage is one long chain of dependent operations (``atan``, ``sin``, ``cos`` of β, then
    the laws); the two vehicles' stages side by side, their library calls paired
    (:func:`_mbc_stage_pair`), let the processor overlap the two chains.  Each state sees
    exactly the operations of :func:`mbc_advance`, so the numbers are the same.
    """
    dtx = hx / substeps
    dty = hy / substeps
    kx = _mbc_period_factors(Tx, Mx, q, taux[0], taux[1])
    ky = _mbc_period_factors(Ty, My, q, tauy[0], tauy[1])
    sx = (x[0], x[1], x[2], x[3])
    sy = (y[0], y[1], y[2], y[3])
    for _ in range(substeps):
        sx, sy = _mbc_rk4_pair(sx, sy, q, kx, ky, dtx, dty)
    x[0], x[1], x[2], x[3] = sx
    y[0], y[1], y[2], y[3] = sy


# -- ANNC, §4 ---------------------------------------------------------------------------------------


@numba.njit(cache=True, inline="always")
def _annc_core(x0, x1, x2, x3, nn1, nn2, nn3, T, M, q, out, tr, Qi):
    """Control laws (55)-(57) with observers (51), (53) from ``β, ξ`` and the networks' outputs
    ``Ŵ_iᵀS_i`` (``nn1, nn2, nn3``), into ``out`` as :func:`annc_laws`."""
    z22, z23 = _z3(x0, T, M, q[18], q[19], tr)
    d_u = x1 + q[12] * T[T_Z21]
    d_v = x2 + q[13] * z22
    d_r = x3 + q[14] * z23
    tau_u = M[M_M11] * (-q[3] * T[T_Z21] - T[T_PHI] + nn1 - q[15] * d_u + T[T_DALPHA] + T[T_CROSS])
    zb22 = -q[4] * z22 - T[T_PHI + 1] + nn2 + T[T_DALPHA + 1] - q[16] * d_v + T[T_CROSS + 1]
    zb31 = -q[5] * z23 - T[T_PHI + 2] + nn3 + T[T_DALPHA + 2] - q[17] * d_r + T[T_CROSS + 2]
    _finish(out, tau_u, zb22, zb31, z22, z23, x0, M, q[18], q[19], tr, Qi)
    out[5] = d_u
    out[6] = d_v
    out[7] = d_r
    out[10] = nn1
    out[11] = nn2
    out[12] = nn3


@numba.njit(cache=True)
def annc_laws(x, T, M, q, n1, n2, out, tr, Qi):
    """Control laws (55)-(57) with observers (51), (53); ``x = [β, ξ_u, ξ_v, ξ_r, Ŵ_1, Ŵ_2, Ŵ_3]``.

    ``out`` (13,): ``τ_u, τ_r, β̇, z_22, z_23, d̂_wu, d̂_wv, d̂_wr, ∂h_1/∂β, ∂h_2/∂β, Ŵ_1ᵀS_1,
    Ŵ_2ᵀS_2, Ŵ_3ᵀS_3``; ``tr`` and ``Qi`` are scratch.
    """
    nn1 = 0.0
    for j in range(n1):
        nn1 += x[4 + j] * T[N_TERMS + j]
    nn2 = 0.0
    nn3 = 0.0
    for j in range(n2):
        s2 = T[N_TERMS + n1 + j]
        nn2 += x[4 + n1 + j] * s2
        nn3 += x[4 + n1 + n2 + j] * s2
    _annc_core(x[0], x[1], x[2], x[3], nn1, nn2, nn3, T, M, q, out, tr, Qi)


@numba.njit(cache=True)
def annc_deriv(x, T, M, q, n1, n2, tau_u, tau_r, dx, lw, tr, Qi):
    """``ẋ`` of the ANNC state with the applied ``τ`` held: (57), (51), (53), (58).

    The full form, node by node; the sampled-data step integrates the same dynamics through the
    reduced state of :func:`annc_deriv_reduced` (the equality is tested).
    """
    m11 = M[M_M11]
    annc_laws(x, T, M, q, n1, n2, lw, tr, Qi)
    beta_dot = lw[2]
    z21 = T[T_Z21]
    z22 = lw[3]
    z23 = lw[4]
    q_v, q_r = _q_times(M, lw, tau_r)
    kd3, kd41, kd42, kwu, kwv, kwr = q[12], q[13], q[14], q[15], q[16], q[17]
    dx[0] = beta_dot
    dx[1] = kwu * z21 - kd3 * (T[T_PHI] - lw[10] + tau_u / m11 - T[T_DALPHA]) - kd3 * kwu * lw[5]
    dx[2] = kwv * z22 - kd41 * (T[T_PHI + 1] - T[T_DALPHA + 1] + kwv * lw[6]) - kd41 * (-lw[11] + q_v)
    dx[3] = kwr * z23 - kd42 * (T[T_PHI + 2] - T[T_DALPHA + 2] + kwr * lw[7]) - kd42 * (-lw[12] + q_r)
    g1, g2, g3, s1, s2, s3 = q[6], q[7], q[8], q[9], q[10], q[11]
    for j in range(n1):  # (58), i = 1 adapts with z_21
        dx[4 + j] = -g1 * (T[N_TERMS + j] * z21 + s1 * x[4 + j])
    # i = 2 adapts with z_22, i = 3 with z_23 (the pairing of (58), docs/paper-notes.md); S_2 = S_3 on Z_2 = [v, r]
    for j in range(n2):
        sj = T[N_TERMS + n1 + j]
        dx[4 + n1 + j] = -g2 * (sj * z22 + s2 * x[4 + n1 + j])
        dx[4 + n1 + n2 + j] = -g3 * (sj * z23 + s3 * x[4 + n1 + n2 + j])


#: The reduced ANNC state over a period: ``β, ξ_u, ξ_v, ξ_r``, then ``A_i, B_i`` of each network.
ANNC_REDUCED = 10


@numba.njit(cache=True, error_model="numpy")
def annc_deriv_reduced(y, T, M, q, P, Q, tau_u, tau_r, dy, lw, tr, Qi):
    """``ẏ`` of the reduced ANNC state over one period, with the sample terms frozen.

    Over a period the features ``S_i`` are frozen, so the adaptation law (58),
    ``Ŵ̇_i = -γ_i (S_i z_i + σ_i Ŵ_i)``, is linear in ``Ŵ_i`` with scalar coefficients common to
    every node: from ``Ŵ_i(t_0) = w_i``, ``Ŵ_i(t) = A_i(t) w_i + B_i(t) S_i`` with
    ``Ȧ_i = -γ_i σ_i A_i``, ``Ḃ_i = -γ_i (z_i + σ_i B_i)``, ``A_i(t_0) = 1``, ``B_i(t_0) = 0``, and
    the laws read ``Ŵ_iᵀS_i = A_i P_i + B_i Q_i`` (``P_i = w_iᵀS_i``, ``Q_i = S_iᵀS_i``).  RK4 is
    linear, so RK4 on ``y = [β, ξ_u, ξ_v, ξ_r, A_1, B_1, A_2, B_2, A_3, B_3]`` gives the numbers of
    RK4 on the full state (:func:`annc_deriv`) to rounding, at a cost independent of the number of
    nodes.  ``P`` and ``Q`` are (3,).  :func:`annc_advance` integrates the same rates in registers
    (``_annc_stage``, tested equal to this form).
    """
    m11 = M[M_M11]
    nn1 = y[4] * P[0] + y[5] * Q[0]
    nn2 = y[6] * P[1] + y[7] * Q[1]
    nn3 = y[8] * P[2] + y[9] * Q[2]
    _annc_core(y[0], y[1], y[2], y[3], nn1, nn2, nn3, T, M, q, lw, tr, Qi)
    z21 = T[T_Z21]
    z22 = lw[3]
    z23 = lw[4]
    q_v, q_r = _q_times(M, lw, tau_r)
    kd3, kd41, kd42, kwu, kwv, kwr = q[12], q[13], q[14], q[15], q[16], q[17]
    dy[0] = lw[2]
    dy[1] = kwu * z21 - kd3 * (T[T_PHI] - nn1 + tau_u / m11 - T[T_DALPHA]) - kd3 * kwu * lw[5]
    dy[2] = kwv * z22 - kd41 * (T[T_PHI + 1] - T[T_DALPHA + 1] + kwv * lw[6]) - kd41 * (-nn2 + q_v)
    dy[3] = kwr * z23 - kd42 * (T[T_PHI + 2] - T[T_DALPHA + 2] + kwr * lw[7]) - kd42 * (-nn3 + q_r)
    g1, g2, g3, s1, s2, s3 = q[6], q[7], q[8], q[9], q[10], q[11]
    dy[4] = -g1 * s1 * y[4]
    dy[5] = -g1 * (z21 + s1 * y[5])
    dy[6] = -g2 * s2 * y[6]
    dy[7] = -g2 * (z22 + s2 * y[7])
    dy[8] = -g3 * s3 * y[8]
    dy[9] = -g3 * (z23 + s3 * y[9])


@numba.njit(cache=True, inline="always")
def _annc_period_factors(T, M, q, tau_u, tau_r):
    """The factors of :func:`annc_deriv_reduced` that the frozen sample ``T`` and the held ``τ``
    fix for the whole period (formed once instead of at every stage)."""
    m11, m22, m23, mb33 = M[M_M11], M[M_M22], M[M_M23], M[M_MB33]
    eps1, eps2 = q[18], q[19]
    return (eps1 * eps2, m22, m23, eps1 / (2.0 * m22), eps1 / (2.0 * m23), T[T_V] - T[T_ALPHA + 1],
            T[T_R] - T[T_ALPHA + 2], T[T_Z21], T[T_PHI] + tau_u / m11 - T[T_DALPHA],
            -m23 / mb33 * tau_r, m22 / mb33 * tau_r,
            T[T_PHI + 1], T[T_DALPHA + 1], T[T_CROSS + 1], T[T_PHI + 2], T[T_DALPHA + 2], T[T_CROSS + 2])  # fmt: skip


@numba.njit(cache=True, inline="always")
def _annc_stage(y, q, k, p1, p2, p3, q1, q2):
    """:func:`annc_deriv_reduced` in registers: ``ẏ`` of the reduced state ``y`` (a 10-tuple),
    with the period's factors ``k`` (:func:`_annc_period_factors`) and ``P_i``, ``Q_i``."""
    h0 = q[19] * math.atan(y[0])
    return _annc_stage_rest(h0, math.sin(h0), math.cos(h0), y, q, k, p1, p2, p3, q1, q2)


@numba.njit(cache=True, inline="always")
def _annc_stage_pair(x, y, q, kx, ky, px, py):
    """:func:`_annc_stage` of two vehicles' reduced states, the library calls ordered
    ``atan, atan, sin/cos, sin/cos`` as :func:`_mbc_stage_pair` (``px``, ``py``: each one's
    ``(P_1, P_2, P_3, Q_1, Q_2)``); each state sees exactly the operations of :func:`_annc_stage`."""
    hx = q[19] * math.atan(x[0])
    hy = q[19] * math.atan(y[0])
    sx = math.sin(hx)
    cx = math.cos(hx)
    sy = math.sin(hy)
    cy = math.cos(hy)
    return (
        _annc_stage_rest(hx, sx, cx, x, q, kx, px[0], px[1], px[2], px[3], px[4]),
        _annc_stage_rest(hy, sy, cy, y, q, ky, py[0], py[1], py[2], py[3], py[4]),
    )


@numba.njit(cache=True, inline="always")
def _annc_stage_rest(h0, sn, cs, y, q, k, p1, p2, p3, q1, q2):
    """The rates of :func:`_annc_stage` given ``h̄_0 = ε_2 atan β`` and its sine and cosine."""
    e12, m22, m23, ch1, ch2, va, ra, z21, ku, tv, tr = k[0], k[1], k[2], k[3], k[4], k[5], k[6], k[7], k[8], k[9], \
        k[10]  # fmt: skip
    phv, dav, crv, phr, dar, crr = k[11], k[12], k[13], k[14], k[15], k[16]
    beta = y[0]
    # Transverse functions (30)-(31) at β, as transverse1 (h̄_0 and its sine and cosine given).
    bb = 1.0 + beta * beta
    g = e12 / bb
    z22 = va - ch1 * (h0 + sn * cs)
    z23 = ra - ch2 * (h0 - sn * cs)
    dh1 = g * cs * cs / m22
    dh2 = g * sn * sn / m23
    # The networks' outputs and the laws (55)-(57) with observers (51), (53), as _annc_core.
    nn1 = y[4] * p1 + y[5] * q1
    nn2 = y[6] * p2 + y[7] * q2
    nn3 = y[8] * p3 + y[9] * q2
    d_u = y[1] + q[12] * z21
    d_v = y[2] + q[13] * z22
    d_r = y[3] + q[14] * z23
    zb22 = -q[4] * z22 - phv + nn2 + dav - q[16] * d_v + crv
    zb31 = -q[5] * z23 - phr + nn3 + dar - q[17] * d_r + crr
    gq = bb / e12  # the β̇ row of Q⁻¹ (32)
    beta_dot = (-m22 * gq) * zb22 + (-m23 * gq) * zb31
    q_v = tv - dh1 * beta_dot
    q_r = tr - dh2 * beta_dot
    kd3, kd41, kd42, kwu, kwv, kwr = q[12], q[13], q[14], q[15], q[16], q[17]
    return (
        beta_dot,
        kwu * z21 - kd3 * (ku - nn1) - kd3 * kwu * d_u,
        kwv * z22 - kd41 * (phv - dav + kwv * d_v) - kd41 * (-nn2 + q_v),
        kwr * z23 - kd42 * (phr - dar + kwr * d_r) - kd42 * (-nn3 + q_r),
        -q[6] * q[9] * y[4],
        -q[6] * (z21 + q[9] * y[5]),
        -q[7] * q[10] * y[6],
        -q[7] * (z22 + q[10] * y[7]),
        -q[8] * q[11] * y[8],
        -q[8] * (z23 + q[11] * y[9]),
    )


@numba.njit(cache=True, inline="always")
def _axpy10(x, a, d):
    return (x[0] + a * d[0], x[1] + a * d[1], x[2] + a * d[2], x[3] + a * d[3], x[4] + a * d[4],
            x[5] + a * d[5], x[6] + a * d[6], x[7] + a * d[7], x[8] + a * d[8], x[9] + a * d[9])  # fmt: skip


@numba.njit(cache=True, inline="always")
def _annc_pq(x, T, n1, n2):
    """``(P_1, P_2, P_3, Q_1, Q_2)``: the networks' outputs ``w_iᵀS_i`` at the period's start and
    the features' squared norms (``S_2 = S_3`` on ``Z_2 = [v, r]``, so ``Q_3 = Q_2``)."""
    p1 = 0.0
    q1 = 0.0
    for j in range(n1):
        sj = T[N_TERMS + j]
        p1 += x[4 + j] * sj
        q1 += sj * sj
    p2 = 0.0
    p3 = 0.0
    q2 = 0.0
    for j in range(n2):
        sj = T[N_TERMS + n1 + j]
        p2 += x[4 + n1 + j] * sj
        p3 += x[4 + n1 + n2 + j] * sj
        q2 += sj * sj
    return (p1, p2, p3, q1, q2)


@numba.njit(cache=True, inline="always")
def _rk4_sum10(y, dt, a, b, c, d):
    """``y + dt/6 (a + 2b + 2c + d)`` for 10-tuples."""
    return (y[0] + dt / 6.0 * (a[0] + 2.0 * b[0] + 2.0 * c[0] + d[0]),
            y[1] + dt / 6.0 * (a[1] + 2.0 * b[1] + 2.0 * c[1] + d[1]),
            y[2] + dt / 6.0 * (a[2] + 2.0 * b[2] + 2.0 * c[2] + d[2]),
            y[3] + dt / 6.0 * (a[3] + 2.0 * b[3] + 2.0 * c[3] + d[3]),
            y[4] + dt / 6.0 * (a[4] + 2.0 * b[4] + 2.0 * c[4] + d[4]),
            y[5] + dt / 6.0 * (a[5] + 2.0 * b[5] + 2.0 * c[5] + d[5]),
            y[6] + dt / 6.0 * (a[6] + 2.0 * b[6] + 2.0 * c[6] + d[6]),
            y[7] + dt / 6.0 * (a[7] + 2.0 * b[7] + 2.0 * c[7] + d[7]),
            y[8] + dt / 6.0 * (a[8] + 2.0 * b[8] + 2.0 * c[8] + d[8]),
            y[9] + dt / 6.0 * (a[9] + 2.0 * b[9] + 2.0 * c[9] + d[9]))  # fmt: skip


@numba.njit(cache=True, inline="always")
def _annc_finish(x, T, n1, n2, y):
    """The period's end: ``β, ξ`` from the reduced state, each weight ``A_i w_i + B_i S_i``."""
    x[0], x[1], x[2], x[3] = y[0], y[1], y[2], y[3]
    for j in range(n1):
        x[4 + j] = y[4] * x[4 + j] + y[5] * T[N_TERMS + j]
    for j in range(n2):
        sj = T[N_TERMS + n1 + j]
        x[4 + n1 + j] = y[6] * x[4 + n1 + j] + y[7] * sj
        x[4 + n1 + n2 + j] = y[8] * x[4 + n1 + n2 + j] + y[9] * sj


@numba.njit(cache=True, error_model="numpy")
def annc_advance(x, T, M, q, n1, n2, tau_u, tau_r, h, substeps):
    """The ANNC state ``x`` advanced in place over a period ``h``: ``substeps`` RK4 steps with
    the sample terms ``T`` and the applied ``τ`` held, on the reduced state of
    :func:`annc_deriv_reduced` (in registers, the period's constant factors formed once), then
    the weights ``Ŵ_i = A_i w_i + B_i S_i`` once.  ``error_model="numpy"`` as for
    :func:`mbc_advance` (the divisors are ``1 + β²``, ``ε_1 ε_2``, the masses)."""
    p = _annc_pq(x, T, n1, n2)
    k = _annc_period_factors(T, M, q, tau_u, tau_r)
    y = (x[0], x[1], x[2], x[3], 1.0, 0.0, 1.0, 0.0, 1.0, 0.0)
    dt = h / substeps
    for _ in range(substeps):
        a = _annc_stage(y, q, k, p[0], p[1], p[2], p[3], p[4])
        b = _annc_stage(_axpy10(y, 0.5 * dt, a), q, k, p[0], p[1], p[2], p[3], p[4])
        c = _annc_stage(_axpy10(y, 0.5 * dt, b), q, k, p[0], p[1], p[2], p[3], p[4])
        d = _annc_stage(_axpy10(y, dt, c), q, k, p[0], p[1], p[2], p[3], p[4])
        y = _rk4_sum10(y, dt, a, b, c, d)
    _annc_finish(x, T, n1, n2, y)


@numba.njit(cache=True, error_model="numpy")
def annc_advance_pair(x, z, Tx, Tz, Mx, Mz, q, n1, n2, taux, tauz, hx, hz, substeps):
    """:func:`annc_advance` of two vehicles' states ``x`` and ``z`` at once, stage by stage, as
    :func:`mbc_advance_pair` (two independent chains the processor overlaps); each state sees
    exactly the operations of :func:`annc_advance`."""
    px = _annc_pq(x, Tx, n1, n2)
    pz = _annc_pq(z, Tz, n1, n2)
    kx = _annc_period_factors(Tx, Mx, q, taux[0], taux[1])
    kz = _annc_period_factors(Tz, Mz, q, tauz[0], tauz[1])
    yx = (x[0], x[1], x[2], x[3], 1.0, 0.0, 1.0, 0.0, 1.0, 0.0)
    yz = (z[0], z[1], z[2], z[3], 1.0, 0.0, 1.0, 0.0, 1.0, 0.0)
    dx = hx / substeps
    dz = hz / substeps
    for _ in range(substeps):
        ax, az = _annc_stage_pair(yx, yz, q, kx, kz, px, pz)
        bx, bz = _annc_stage_pair(_axpy10(yx, 0.5 * dx, ax), _axpy10(yz, 0.5 * dz, az), q, kx, kz, px, pz)
        cx, cz = _annc_stage_pair(_axpy10(yx, 0.5 * dx, bx), _axpy10(yz, 0.5 * dz, bz), q, kx, kz, px, pz)
        ex, ez = _annc_stage_pair(_axpy10(yx, dx, cx), _axpy10(yz, dz, cz), q, kx, kz, px, pz)
        yx = _rk4_sum10(yx, dx, ax, bx, cx, ex)
        yz = _rk4_sum10(yz, dz, az, bz, cz, ez)
    _annc_finish(x, Tx, n1, n2, yx)
    _annc_finish(z, Tz, n1, n2, yz)


@numba.njit(cache=True, error_model="numpy")  # as controller_step, which calls it
def rbf_into(T, n1, n2, u, v, r, c1, c2, w1, w2, factor):
    for j in range(n1):
        d = u - c1[j, 0]
        T[N_TERMS + j] = math.exp(-d * d / (factor * w1 * w1))
    for j in range(n2):
        dv = v - c2[j, 0]
        dr = r - c2[j, 1]
        T[N_TERMS + n1 + j] = math.exp(-(dv * dv + dr * dr) / (factor * w2 * w2))


# -- the sampled-data step, both controllers ------------------------------------------------------


# error_model="numpy", as for the MBC advance: every divisor of the sample is positive for
# validated parameters (bounds, the barrier's p and 1/(e_low + e), 1/(e_up - e) with e kept inside
# the band, the model's masses, ε_1 ε_2, the actuator scale), so the zero-division checks only
# branch; an overflow still shows up as the non-finite flags.
@numba.njit(cache=True, error_model="numpy")
def controller_step(mbc, annc, substeps, q, x0, c1, c2, ref_kind, C, bnd, Z, t, eta, nu, tau, start, O, act_out,
                    pairing=None):  # fmt: skip
    """One sample of the reference controller (MBC or ANNC) for ``N`` vehicles.

    Parameters
    ----------
    mbc, annc, substeps, q, x0, c1, c2, ref_kind, C, bnd, Z : the controller's packed data
        (:meth:`baselines.policy.ReferenceController.kernel_args`): ``(mbc, annc)`` is
        ``(True, None)`` for MBC and ``(None, True)`` for ANNC (each controller's code sits under
        ``if <its marker> is not None``, a test of the argument's type that numba settles before
        compiling: neither kernel holds the other's code), RK4 steps per
        period, gains, initial state and RBF centres (``n1 = len(c1)``, ``n2 = len(c2)``; none
        for MBC); per vehicle the reference kind, ``C``, the bounds' parameters (N, 6, 3) and ``Z``
        (its state, updated in place).
    t, eta, nu, tau : the measurement (``usv_gym.core.ControllerInput``: measured ``t, η, ν``
        and the force applied over the last period).
    start : (N,) bool, the vehicles whose state restarts (as does any whose time is 0).
    O, act_out : written: ``O`` (N, ``O_COLS``) and the normalised action (N, 2) float32.
    pairing : None (the default) advances every state alone; True two vehicles at a time
        (:func:`mbc_advance_pair`, :func:`annc_advance_pair`; the same numbers), compiled only
        then.

    For each vehicle: re-initialise the state on a start; otherwise advance it from the last
    sample to ``t`` with the frozen sample terms and the applied force held (``substeps`` RK4
    steps; ANNC's through the reduced state of :func:`annc_deriv_reduced`); restart it if it is
    no longer finite (``O_STATE_NON_FINITE``); form the new sample
    terms from the measurement; compute ``τ`` (set to 0 and flagged ``O_TAU_NON_FINITE`` if not
    finite) and the normalised action ``clip(τ / scale, -1, 1)`` as float32 (``O_CLIPPED``: it was
    clipped).
    """
    n = t.shape[0]
    nx = x0.shape[0]
    n1 = c1.shape[0]
    n2 = c2.shape[0]
    # Z's columns: the last sample's time, the state x (nx), the sample terms (to the end).
    z_x = Z_STATE
    z_terms = Z_STATE + nx
    z_end = Z.shape[1]
    restart = np.empty(n, dtype=np.bool_)
    for i in range(n):
        restart[i] = start[i] or t[i] <= 0.0
    # Every scratch array carved from one allocation (the single env pays for each one per step).
    buf = np.empty(13 + 7 + 4 + 9 + 18 + 16)
    lw = buf[0:13]
    sc = buf[13:20]
    Qi = buf[20:24].reshape((2, 2))
    ref = buf[24:33]
    bv = buf[33:51].reshape((6, 3))
    vcs = buf[51:67]
    # First every state over its last period (vehicles in pairs, so two independent chains
    # overlap; each state only reads its own frozen sample, which the pass below replaces
    # afterwards, so the order changes no number).
    waiting = -1
    for i in range(n):
        h = t[i] - Z[i, Z_T_PREV]
        if restart[i] or not h > 0.0:
            continue
        if pairing is None:  # (alone, a test of the argument's type: pruned before compiling)
            if mbc is not None:
                mbc_advance(Z[i, z_x:z_terms], Z[i, z_terms:z_end], C[i, C_M:C_M_END], q, tau[i, 0], tau[i, 1], h,
                            substeps)  # fmt: skip
            if annc is not None:
                annc_advance(Z[i, z_x:z_terms], Z[i, z_terms:z_end], C[i, C_M:C_M_END], q, n1, n2, tau[i, 0],
                             tau[i, 1], h, substeps)  # fmt: skip
            continue
        if waiting < 0:
            waiting = i
            continue
        w = waiting
        xw, xi = Z[w, z_x:z_terms], Z[i, z_x:z_terms]
        Tw, Ti = Z[w, z_terms:z_end], Z[i, z_terms:z_end]
        hw = t[w] - Z[w, Z_T_PREV]
        if mbc is not None:
            mbc_advance_pair(xw, xi, Tw, Ti, C[w, C_M:C_M_END], C[i, C_M:C_M_END], q, tau[w], tau[i], hw, h, substeps)
        if annc is not None:
            annc_advance_pair(xw, xi, Tw, Ti, C[w, C_M:C_M_END], C[i, C_M:C_M_END], q, n1, n2, tau[w], tau[i], hw, h,
                              substeps)  # fmt: skip
        waiting = -1
    if waiting >= 0:
        w = waiting
        xw, Tw, hw = Z[w, z_x:z_terms], Z[w, z_terms:z_end], t[w] - Z[w, Z_T_PREV]
        if mbc is not None:
            mbc_advance(xw, Tw, C[w, C_M:C_M_END], q, tau[w, 0], tau[w, 1], hw, substeps)
        if annc is not None:
            annc_advance(xw, Tw, C[w, C_M:C_M_END], q, n1, n2, tau[w, 0], tau[w, 1], hw, substeps)
    for i in range(n):
        x = Z[i, z_x:z_terms]
        Ti = Z[i, z_terms:z_end]
        Mi = C[i, C_M:C_M_END]
        if restart[i]:
            for j in range(nx):
                x[j] = x0[j]
        bad = False
        for j in range(nx):
            if not math.isfinite(x[j]):
                bad = True
        O[i, O_STATE_NON_FINITE] = bad
        if bad:  # never propagate NaN: restart this vehicle's controller state
            for j in range(nx):
                x[j] = x0[j]
        # New sample terms from the measurement at t.
        if ref_kind[i] >= 0:
            UK.ref_eval(ref_kind[i], C[i, C_REF_PAR:C_REF_PAR_END], t[i], ref)
        else:
            for j in range(C_REF_EXT_END - C_REF_EXT):
                ref[j] = C[i, C_REF_EXT + j]
        UK.bound_eval(bnd[i], t[i], bv)
        edge = q[11]  # MBC's
        if annc is not None:
            edge = q[20]
        k1g = q[0:3]
        virtual_control1(eta[i], nu[i], ref, bv, k1g, edge, Ti, vcs)
        expanded1(nu[i], Mi, Ti, mbc is not None)
        if annc is not None:
            rbf_into(Ti, n1, n2, nu[i, 0], nu[i, 1], nu[i, 2], c1, c2, q[21], q[22], q[23])
        Z[i, Z_T_PREV] = t[i]
        if mbc is not None:
            mbc_laws(x, Ti, Mi, q, lw, sc, Qi)
        if annc is not None:
            annc_laws(x, Ti, Mi, q, n1, n2, lw, sc, Qi)
        if math.isfinite(lw[0]) and math.isfinite(lw[1]):
            O[i, O_TAU] = lw[0]
            O[i, O_TAU + 1] = lw[1]
            O[i, O_TAU_NON_FINITE] = False
        else:
            O[i, O_TAU] = 0.0
            O[i, O_TAU + 1] = 0.0
            O[i, O_TAU_NON_FINITE] = True
        O[i, O_BETA_DOT] = lw[2]
        clipped = False
        for j in range(2):
            a = O[i, O_TAU + j] / C[i, C_SCALE + j]
            if a > 1.0 or a < -1.0:
                clipped = True
            act_out[i, j] = min(max(a, -1.0), 1.0)
        O[i, O_CLIPPED] = clipped


# -- the closed loop fused: env step and controller step in one compiled call ------------------------

MODE_CONTROLLER, MODE_RESIDUAL, MODE_RESIDUAL_PRESATURATED = 0, 1, 2


@numba.njit(cache=True)
def closed_loop_step(
    mode, act_in, tau_ref_in, agent, res_scale, caps, act_scale,
    S, F, I, W, G, bnd, X, misc, active, obs, rep,
    mbc, annc, substeps, q, x0, c1, c2, ref_kind, C, cbnd, Z, O, act_out, pairing=None,
):  # fmt: skip
    """One period of ``N`` vehicles with a reference controller in the loop, in one call.

    Parameters
    ----------
    mode, act_in, tau_ref_in, agent, res_scale, caps, act_scale : the period's action. With
        ``mode`` 0 (``MODE_CONTROLLER``), the controller's own normalised action ``act_in``
        (float32, from its last sample); with ``mode`` 1 the residual composition
        ``clip(clip(τ_ref + scale ∘ a, ±cap) / actuator scale, ±1)`` rounded to float32, from
        ``tau_ref_in`` and the agent's ``agent`` (finite, in [-1, 1]); ``mode`` 2 the same with
        ``τ_ref`` saturated first (each (N, 2); the residual ones unused with ``mode`` 0).
    S, F, I, W, G, bnd, X, misc, active, obs, rep : the engine's packed arrays
        (``Engine.kernel_args()``) and the buffers of ``Engine.prepare_step``, as
        :func:`usv_gym.core.engine_step` takes them.
    mbc, annc, substeps, q, x0, c1, c2, ref_kind, C, cbnd, Z : the controller's packed data
        (``ReferenceController.kernel_args()``), as :func:`controller_step` takes it.
    O, act_out : written by the controller's sample of the new measurement.
    pairing : :func:`usv_gym.core.engine_step`'s (``Engine.pairing``).

    The action is formed in float64 (as the env converts it), the engine steps, and the
    controller samples the new measurement (restarting only the vehicles whose time is 0).
    Every number is the one the separate calls give.  Returns False (and changes nothing) if an
    action is not finite.
    """
    n = S.shape[0]
    action = np.empty((n, 2))
    for i in range(n):
        if mode == MODE_CONTROLLER:
            action[i, 0] = act_in[i, 0]
            action[i, 1] = act_in[i, 1]
        else:
            for j in range(2):
                base = tau_ref_in[i, j]
                if mode == MODE_RESIDUAL_PRESATURATED:
                    base = min(max(base, -caps[i, j]), caps[i, j])
                tv = base + res_scale[i, j] * agent[i, j]
                tv = min(max(tv, -caps[i, j]), caps[i, j])
                action[i, j] = np.float32(min(max(tv / act_scale[i, j], -1.0), 1.0))
    if not UC.engine_step(action, S, F, I, W, G, bnd, X, misc, active, obs, rep, pairing):
        return False
    # The controller reads the measurement exactly as ControllerInput holds it: t, η_m, ν_m, τ.
    t = S[:, UL.S_T]
    eta_m = S[:, UL.S_ETA_M : UL.S_ETA_M_END]
    nu_m = S[:, UL.S_NU_M : UL.S_NU_M_END]
    tau = S[:, UL.S_TAU : UL.S_TAU_END]
    no_start = np.zeros(n, dtype=np.bool_)  # only a vehicle at time 0 restarts (as with start=None)
    controller_step(mbc, annc, substeps, q, x0, c1, c2, ref_kind, C, cbnd, Z, t, eta_m, nu_m, tau, no_start, O,
                    act_out, pairing)  # fmt: skip
    return True

"""CyberShip II kinematics and kinetics, eq. (1), and the fixed-step RK4 plant integrator.

Two forms of the same model live here:

* the matrix form of eq. (1), ``M ν̇ = -C(ν)ν - D(ν)ν + τ + τ_w``, written with the matrices
  exactly as the paper defines them (:func:`mass_matrix`, :func:`coriolis_matrix`,
  :func:`damping_matrix`, :func:`vessel_acceleration`); it is the readable reference;
* the expanded form (11)-(12) with ``φ_u, φ_v, φ_r`` and ``f_u, f_v, f_r``
  (:func:`expanded_terms`), which the controllers of §3-4 are written in, and the compiled
  kernel (:func:`rk4_period`) that integrates the plant for ``N`` vehicles at once.

Tests check the forms against each other.  Arrays are batched: ``nu`` has shape ``(N, 3)``.

The plant's equations are compiled once, :func:`vessel_rates` (scalars in, a tuple out), so the
RK4 stages stay in registers; every integrator here and the benchmark's limit kernel call it.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from usv_gym.disturbances import (
    DK_SINE1,
    DisturbanceState,
    disturbance_kinds,
    disturbance_params,
    disturbance_value,
    wave_params,
)
from usv_gym.params import VesselParams

__all__ = [
    "rotation",
    "mass_matrix",
    "coriolis_matrix",
    "damping_matrix",
    "vessel_acceleration",
    "ExpandedTerms",
    "expanded_terms",
    "kinetic_energy",
    "rk4_period",
    "vessel_rates",
    "rk4_vehicle",
    "plant_kernel",
]


def rotation(psi: np.ndarray) -> np.ndarray:
    """``J(ψ)`` of eq. (1), shape ``(N, 3, 3)`` for ``psi`` of shape ``(N,)``."""
    c, s = np.cos(psi), np.sin(psi)
    J = np.zeros(psi.shape + (3, 3))
    J[..., 0, 0] = c
    J[..., 0, 1] = -s
    J[..., 1, 0] = s
    J[..., 1, 1] = c
    J[..., 2, 2] = 1.0
    return J


def mass_matrix(p: VesselParams) -> np.ndarray:
    """``M`` of eq. (1), symmetric positive definite, shape (3, 3)."""
    return p.mass_matrix()


def coriolis_matrix(nu: np.ndarray, p: VesselParams) -> np.ndarray:
    """``C(ν)`` of eq. (1), skew-symmetric, shape ``(N, 3, 3)``."""
    u, v, r = nu[:, 0], nu[:, 1], nu[:, 2]
    C = np.zeros((nu.shape[0], 3, 3))
    a = -p.m22 * v - p.m23 * r
    C[:, 0, 2] = a
    C[:, 1, 2] = p.m11 * u
    C[:, 2, 0] = -a
    C[:, 2, 1] = -p.m11 * u
    return C


def damping_matrix(nu: np.ndarray, p: VesselParams) -> np.ndarray:
    """``D(ν)`` of eq. (1) with ``d11 .. d33`` as defined below it, shape ``(N, 3, 3)``."""
    u, v, r = np.abs(nu[:, 0]), np.abs(nu[:, 1]), np.abs(nu[:, 2])
    D = np.zeros((nu.shape[0], 3, 3))
    D[:, 0, 0] = -(p.X_u + p.X_uu * u + p.X_uuu * nu[:, 0] ** 2)
    D[:, 1, 1] = -(p.Y_v + p.Y_vv * v + p.Y_rv * r)
    D[:, 1, 2] = -(p.Y_r + p.Y_vr * v + p.Y_rr * r)
    D[:, 2, 1] = -(p.N_v + p.N_vv * v + p.N_rv * r)
    D[:, 2, 2] = -(p.N_r + p.N_vr * v + p.N_rr * r)
    return D


def vessel_acceleration(nu: np.ndarray, tau: np.ndarray, tau_w: np.ndarray, p: VesselParams) -> np.ndarray:
    """``ν̇ = M⁻¹(-C(ν)ν - D(ν)ν + τ + τ_w)``, eq. (1), in matrix form.

    Parameters
    ----------
    nu : (N, 3) body velocities ``[u, v, r]`` (m/s, m/s, rad/s).
    tau : (N, 2) controls ``[τ_u, τ_r]`` (N, N·m); the sway force is zero (underactuation).
    tau_w : (N, 3) disturbance ``[τ_wu, τ_wv, τ_wr]`` (N, N, N·m).
    """
    full_tau = np.stack([tau[:, 0], np.zeros(tau.shape[0]), tau[:, 1]], axis=1)
    rhs = (
        -np.einsum("nij,nj->ni", coriolis_matrix(nu, p), nu)
        - np.einsum("nij,nj->ni", damping_matrix(nu, p), nu)
        + full_tau
        + tau_w
    )
    return np.linalg.solve(p.mass_matrix(), rhs.T).T


def kinetic_energy(nu: np.ndarray, p: VesselParams) -> np.ndarray:
    """``½ νᵀ M ν`` (J), shape ``(N,)``.  Since ``νᵀ C(ν) ν = 0``, ``d/dt ½ νᵀMν = -νᵀD(ν)ν``
    without input or disturbance: it decays wherever D's symmetric part is positive definite,
    which for the paper's Table 1 holds for |u|, |v|, |r| up to about 1.5 (not for every ν)."""
    return 0.5 * np.einsum("ni,ij,nj->n", nu, p.mass_matrix(), nu)


class ExpandedTerms(NamedTuple):
    """The terms of the expanded model (11)-(12), each of shape ``(N,)``.

    ``u̇ = φ_u - f_u + τ_u/m11 + τ̄_wu``, ``v̇ = φ_v - f_v - (m23/m̄33) τ_r + τ̄_wv``,
    ``ṙ = φ_r - f_r + (m22/m̄33) τ_r + τ̄_wr``.
    """

    phi_u: np.ndarray
    phi_v: np.ndarray
    phi_r: np.ndarray
    f_u: np.ndarray
    f_v: np.ndarray
    f_r: np.ndarray


def expanded_terms(nu: np.ndarray, p: VesselParams) -> ExpandedTerms:
    """``φ_u, φ_v, φ_r`` of (11) and ``f_u, f_v, f_r`` of (12) for body velocities ``nu`` (N, 3)."""
    u, v, r = nu[:, 0], nu[:, 1], nu[:, 2]
    m11, m22, m23, m33, mb33 = p.m11, p.m22, p.m23, p.m33, p.mbar33
    mb12 = -m11 * m33 + m23**2
    mb13 = m22 * m23 - m11 * m23
    mb22 = m11 * m22 - m22**2
    mb23 = m11 * m23 - m22 * m23
    au, av, ar = np.abs(u), np.abs(v), np.abs(r)
    d11 = -(p.X_u + p.X_uu * au + p.X_uuu * u * u)
    d22 = -(p.Y_v + p.Y_vv * av + p.Y_rv * ar)
    d23 = -(p.Y_r + p.Y_vr * av + p.Y_rr * ar)
    d32 = -(p.N_v + p.N_vv * av + p.N_rv * ar)
    d33 = -(p.N_r + p.N_vr * av + p.N_rr * ar)
    return ExpandedTerms(
        phi_u=(m22 * v * r + m23 * r * r) / m11,
        phi_v=(mb12 * u * r + mb13 * u * v) / mb33,
        phi_r=(mb22 * u * v + mb23 * u * r) / mb33,
        f_u=d11 * u / m11,
        f_v=-(m23 * d32 * v - m33 * d22 * v + m23 * d33 * r - m33 * d23 * r) / mb33,
        f_r=-(m23 * d22 * v - m22 * d32 * v - m22 * d33 * r + m23 * d23 * r) / mb33,
    )


# -- the compiled plant -----------------------------------------------------------------------

# The slot tuple handed to the paper's load in rk4_sine1_pair: never read (the kind is a constant
# there, so the slot loop is dead code), and one element keeps that dead code small to compile.
_NO_WAVES = (0.0,)


@numba.njit(cache=True)
def vessel_rates(psi, u, v, r, tau_u, tau_r, tw0, tw1, tw2, P):
    """``(ẋ, ẏ, ψ̇, u̇, v̇, ṙ)`` of eq. (1) for one vehicle, written as (11)-(12) solved for ``ν̇``.

    Scalars in, a tuple out, so the RK4 stages stay in registers; ``P`` is the packed row
    (:meth:`VesselParams.packed`).  This is the one compiled form of eq. (1): the engine, the
    plant kernel and the benchmark's limit kernel all call it (:func:`_vessel_rates_cs` with the
    heading's cosine and sine).
    """
    return _vessel_rates_cs(math.cos(psi), math.sin(psi), u, v, r, tau_u, tau_r, tw0, tw1, tw2, P)


@numba.njit(cache=True, inline="always")
def _vessel_rates_cs(c, s, u, v, r, tau_u, tau_r, tw0, tw1, tw2, P):
    """:func:`vessel_rates` given ``c = cos ψ`` and ``s = sin ψ``."""
    m11, m22, m23, m33 = P[0], P[1], P[2], P[3]
    au, av, ar = abs(u), abs(v), abs(r)
    d11 = -(P[4] + P[5] * au + P[6] * u * u)
    d22 = -(P[7] + P[8] * av + P[9] * ar)
    d23 = -(P[10] + P[11] * av + P[12] * ar)
    d32 = -(P[13] + P[14] * av + P[15] * ar)
    d33 = -(P[16] + P[17] * av + P[18] * ar)
    # Row 1 of eq. (1): m11 u̇ = (m22 v + m23 r) r - d11 u + τ_u + τ_wu.
    du = ((m22 * v + m23 * r) * r - d11 * u + tau_u + tw0) / m11
    # Rows 2-3: the (v, r) block [[m22, m23], [m23, m33]] solved in closed form (m̄33 = det).
    rv = -m11 * u * r - (d22 * v + d23 * r) + tw1
    rr = -(m22 - m11) * u * v - m23 * u * r - (d32 * v + d33 * r) + tau_r + tw2
    det = m22 * m33 - m23 * m23
    return u * c - v * s, u * s + v * c, r, du, (m33 * rv - m23 * rr) / det, (m22 * rr - m23 * rv) / det


@numba.njit(cache=True, inline="always")
def _rates_pair(xa, xb, taua, taub, wa, wb, Pa, Pb):
    """:func:`vessel_rates` of two vehicles (6-tuples ``(η, ν)``, held ``τ`` 2-tuples, loads
    ``wa``, ``wb``), the heading's cosine and sine of both first: each library call is a chain of
    dependent operations the compiler keeps in order, so two independent ones in a row can overlap."""
    ca = math.cos(xa[2])
    sa = math.sin(xa[2])
    cb = math.cos(xb[2])
    sb = math.sin(xb[2])
    return (
        _vessel_rates_cs(ca, sa, xa[3], xa[4], xa[5], taua[0], taua[1], wa[0], wa[1], wa[2], Pa),
        _vessel_rates_cs(cb, sb, xb[3], xb[4], xb[5], taub[0], taub[1], wb[0], wb[1], wb[2], Pb),
    )


@numba.njit(cache=True, inline="always")
def _axpy6(x, a, d):
    """``x + a d`` on the position/heading and velocity parts an RK4 stage reads (6-tuples)."""
    return (x[0] + a * d[0], x[1] + a * d[1], x[2] + a * d[2], x[3] + a * d[3], x[4] + a * d[4], x[5] + a * d[5])


@numba.njit(cache=True, inline="always")
def _rk4_sum6(x, g, a, b, c, d):
    """``x + g (a + 2b + 2c + d)`` for 6-tuples, as :func:`_rk4_substep` writes it."""
    return (
        x[0] + g * (a[0] + 2.0 * b[0] + 2.0 * c[0] + d[0]),
        x[1] + g * (a[1] + 2.0 * b[1] + 2.0 * c[1] + d[1]),
        x[2] + g * (a[2] + 2.0 * b[2] + 2.0 * c[2] + d[2]),
        x[3] + g * (a[3] + 2.0 * b[3] + 2.0 * c[3] + d[3]),
        x[4] + g * (a[4] + 2.0 * b[4] + 2.0 * c[4] + d[4]),
        x[5] + g * (a[5] + 2.0 * b[5] + 2.0 * c[5] + d[5]),
    )


@numba.njit(cache=True, inline="always")
def _rk4_substep(x, tau, t0, dt, step, Pi, dk, slots, dp, wv):
    """RK4 substep ``step`` (of length ``dt``, from ``t0 + step * dt``) of :func:`rk4_vehicle`,
    with the disturbance of kind ``dk`` in every stage."""
    x0, x1, x2, x3, x4, x5 = x
    tu, tr = tau
    s0 = step * dt
    t = t0 + s0
    w0, w1, w2 = disturbance_value(dk, slots, dp, wv, t, s0)
    a0, a1, a2, a3, a4, a5 = vessel_rates(x2, x3, x4, x5, tu, tr, w0, w1, w2, Pi)
    w0, w1, w2 = disturbance_value(dk, slots, dp, wv, t + 0.5 * dt, s0 + 0.5 * dt)
    b0, b1, b2, b3, b4, b5 = vessel_rates(
        x2 + 0.5 * dt * a2, x3 + 0.5 * dt * a3, x4 + 0.5 * dt * a4, x5 + 0.5 * dt * a5, tu, tr, w0, w1, w2, Pi
    )
    c0, c1, c2, c3, c4, c5 = vessel_rates(
        x2 + 0.5 * dt * b2, x3 + 0.5 * dt * b3, x4 + 0.5 * dt * b4, x5 + 0.5 * dt * b5, tu, tr, w0, w1, w2, Pi
    )
    w0, w1, w2 = disturbance_value(dk, slots, dp, wv, t + dt, s0 + dt)
    d0, d1, d2, d3, d4, d5 = vessel_rates(
        x2 + dt * c2, x3 + dt * c3, x4 + dt * c4, x5 + dt * c5, tu, tr, w0, w1, w2, Pi
    )
    g = dt / 6.0
    return (
        x0 + g * (a0 + 2.0 * b0 + 2.0 * c0 + d0),
        x1 + g * (a1 + 2.0 * b1 + 2.0 * c1 + d1),
        x2 + g * (a2 + 2.0 * b2 + 2.0 * c2 + d2),
        x3 + g * (a3 + 2.0 * b3 + 2.0 * c3 + d3),
        x4 + g * (a4 + 2.0 * b4 + 2.0 * c4 + d4),
        x5 + g * (a5 + 2.0 * b5 + 2.0 * c5 + d5),
    )


@numba.njit(cache=True)
def rk4_vehicle(x, tau, t0, h, substeps, Pi, dk, slots, dp, wv):
    """A vehicle's state ``x = (η, ν)`` (a 6-tuple) after one period ``h``: ``substeps`` RK4 steps,
    as a 6-tuple.

    ``τ = (τ_u, τ_r)`` is held (zero-order hold); the disturbance (kind ``dk`` with ``slots``
    sinusoid slots, :func:`usv_gym.disturbances.disturbance_kinds`, terms ``dp`` and ``wv`` from
    :func:`~usv_gym.disturbances.disturbance_params` and :func:`~usv_gym.disturbances.wave_params`)
    is evaluated at every RK4 stage time.  The stages live in registers: nothing is read from or
    written to memory until the period is done.
    """
    dt = h / substeps
    for step in range(substeps):
        x = _rk4_substep(x, tau, t0, dt, step, Pi, dk, slots, dp, wv)
    return x


@numba.njit(cache=True)
def rk4_sine1_pair(xa, xb, taua, taub, t0a, t0b, h_a, h_b, substeps, Pa, Pb, dpa, dpb):
    """:func:`rk4_vehicle` of two vehicles under the paper's load (kind ``DK_SINE1``, the same
    number of substeps) at once, stage by stage: each RK4 stage is a chain of dependent
    operations, and the two vehicles' stages side by side (their library calls paired,
    :func:`_rates_pair`) let the processor overlap the two chains.  Each state sees exactly the
    operations of :func:`rk4_vehicle`, so the numbers are the same.
    ``xa``, ``xb`` are 6-tuples ``(η, ν)``, ``taua``, ``taub`` the held ``(τ_u, τ_r)``; returns the
    two new 6-tuples."""
    dta = h_a / substeps
    dtb = h_b / substeps
    for step in range(substeps):
        s0a = step * dta
        s0b = step * dtb
        ta = t0a + s0a
        tb = t0b + s0b
        wa = disturbance_value(DK_SINE1, 0, dpa, _NO_WAVES, ta, s0a)
        wb = disturbance_value(DK_SINE1, 0, dpb, _NO_WAVES, tb, s0b)
        a, e = _rates_pair(xa, xb, taua, taub, wa, wb, Pa, Pb)
        wa = disturbance_value(DK_SINE1, 0, dpa, _NO_WAVES, ta + 0.5 * dta, s0a + 0.5 * dta)
        wb = disturbance_value(DK_SINE1, 0, dpb, _NO_WAVES, tb + 0.5 * dtb, s0b + 0.5 * dtb)
        b, f = _rates_pair(_axpy6(xa, 0.5 * dta, a), _axpy6(xb, 0.5 * dtb, e), taua, taub, wa, wb, Pa, Pb)
        c, g = _rates_pair(_axpy6(xa, 0.5 * dta, b), _axpy6(xb, 0.5 * dtb, f), taua, taub, wa, wb, Pa, Pb)
        wa = disturbance_value(DK_SINE1, 0, dpa, _NO_WAVES, ta + dta, s0a + dta)
        wb = disturbance_value(DK_SINE1, 0, dpb, _NO_WAVES, tb + dtb, s0b + dtb)
        d, h = _rates_pair(_axpy6(xa, dta, c), _axpy6(xb, dtb, g), taua, taub, wa, wb, Pa, Pb)
        xa = _rk4_sum6(xa, dta / 6.0, a, b, c, d)
        xb = _rk4_sum6(xb, dtb / 6.0, e, f, g, h)
    return xa, xb


# One compiled RK4 per disturbance kind (the kind a constant, so each holds only its terms and
# the wave-free kinds never touch the slot tuple); rk4_vehicle picks one per vehicle and period.


@numba.njit(cache=True)
def _plant_vehicle(i, eta, nu, tau, t0, h, substeps, P, dk, slots, G, c, amp, omega, phase, gm_T, gm_b, gm_w):
    dp = disturbance_params(i, G, c, amp, omega, phase, gm_T, gm_b, gm_w)
    wv = wave_params(dk[i], i, amp, omega, phase)
    x = rk4_vehicle((eta[i, 0], eta[i, 1], eta[i, 2], nu[i, 0], nu[i, 1], nu[i, 2]), (tau[i, 0], tau[i, 1]), t0[i],
                    h, substeps, P[i], dk[i], slots[i], dp, wv)  # fmt: skip
    eta[i, 0], eta[i, 1], eta[i, 2] = x[0], x[1], x[2]
    nu[i, 0], nu[i, 1], nu[i, 2] = x[3], x[4], x[5]


@numba.njit(cache=True)
def plant_kernel(eta, nu, tau, t0, h, substeps, P, dk, slots, G, c, amp, omega, phase, gm_T, gm_b, gm_w):
    """Integrate ``N`` vehicles over one control period ``h`` with ``substeps`` RK4 steps, in place.

    This is the plant alone. ``P`` is ``(N, 19)`` (:meth:`VesselParams.packed`), ``t0`` is
    ``(N,)``, ``dk`` and ``slots`` (N,) the disturbance kinds
    (:func:`usv_gym.disturbances.disturbance_kinds`).
    """
    waiting = -1  # the paper's load two vehicles at a time (rk4_sine1_pair), as the engine does
    for i in range(eta.shape[0]):
        if dk[i] == DK_SINE1 and waiting < 0:
            waiting = i
            continue
        if dk[i] == DK_SINE1:
            w = waiting
            waiting = -1
            xw, xi = rk4_sine1_pair(
                (eta[w, 0], eta[w, 1], eta[w, 2], nu[w, 0], nu[w, 1], nu[w, 2]),
                (eta[i, 0], eta[i, 1], eta[i, 2], nu[i, 0], nu[i, 1], nu[i, 2]),
                (tau[w, 0], tau[w, 1]), (tau[i, 0], tau[i, 1]), t0[w], t0[i], h, h, substeps, P[w], P[i],
                disturbance_params(w, G, c, amp, omega, phase, gm_T, gm_b, gm_w),
                disturbance_params(i, G, c, amp, omega, phase, gm_T, gm_b, gm_w),
            )  # fmt: skip
            eta[w, 0], eta[w, 1], eta[w, 2], nu[w, 0], nu[w, 1], nu[w, 2] = xw
            eta[i, 0], eta[i, 1], eta[i, 2], nu[i, 0], nu[i, 1], nu[i, 2] = xi
            continue
        _plant_vehicle(i, eta, nu, tau, t0, h, substeps, P, dk, slots, G, c, amp, omega, phase, gm_T, gm_b, gm_w)
    if waiting >= 0:
        _plant_vehicle(waiting, eta, nu, tau, t0, h, substeps, P, dk, slots, G, c, amp, omega, phase, gm_T, gm_b,
                       gm_w)  # fmt: skip


def rk4_period(
    eta: np.ndarray,
    nu: np.ndarray,
    tau: np.ndarray,
    t0: np.ndarray,
    h: float,
    substeps: int,
    P: np.ndarray,
    dist: DisturbanceState,
) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(η, ν)`` after one control period (copies; the inputs are not changed).

    Parameters
    ----------
    eta, nu : (N, 3) positions/heading (m, m, rad) and body velocities (m/s, m/s, rad/s).
    tau : (N, 2) held controls ``[τ_u, τ_r]`` (N, N·m).
    t0 : (N,) start time of the period (s).
    h : control period (s); ``substeps`` RK4 steps of ``h / substeps`` each.
    P : (N, 19) packed vessel parameters.
    dist : disturbance arrays (the Gauss-Markov state is that of the start of the period).
    """
    e = np.array(eta, dtype=np.float64, copy=True)
    v = np.array(nu, dtype=np.float64, copy=True)
    dk, slots = disturbance_kinds(dist)
    plant_kernel(
        e, v, np.ascontiguousarray(tau, dtype=np.float64), np.ascontiguousarray(t0, dtype=np.float64),
        float(h), int(substeps), P, dk, slots, dist.G, dist.c, dist.amp, dist.omega, dist.phase,
        dist.gm_T, dist.gm_b, dist.gm_w,
    )  # fmt: skip
    return e, v

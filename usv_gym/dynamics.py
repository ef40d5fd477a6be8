"""CyberShip II kinematics and kinetics, eq. (1), and the fixed-step RK4 plant integrator.

Two forms of the same model live here:

* the matrix form of eq. (1), ``M ν̇ = -C(ν)ν - D(ν)ν + τ + τ_w``, written with the matrices
  exactly as the paper defines them (:func:`mass_matrix`, :func:`coriolis_matrix`,
  :func:`damping_matrix`, :func:`vessel_acceleration`); it is the readable reference;
* the expanded form (11)-(12) with ``φ_u, φ_v, φ_r`` and ``f_u, f_v, f_r``
  (:func:`expanded_terms`), which the controllers of §3-4 are written in, and the compiled
  kernel (:func:`rk4_period`) that integrates the plant for ``N`` vehicles at once.

Tests check the forms against each other.  Arrays are batched: ``nu`` has shape ``(N, 3)``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from usv_gym.disturbances import DisturbanceState, disturbance_force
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


@numba.njit(cache=True)
def _deriv(out, eta_psi, nu, tau_u, tau_r, tw, P):
    """State derivative of eq. (1) for one vehicle, written as (11)-(12) solved for ``ν̇``."""
    m11, m22, m23, m33 = P[0], P[1], P[2], P[3]
    u, v, r = nu[0], nu[1], nu[2]
    au, av, ar = abs(u), abs(v), abs(r)
    d11 = -(P[4] + P[5] * au + P[6] * u * u)
    d22 = -(P[7] + P[8] * av + P[9] * ar)
    d23 = -(P[10] + P[11] * av + P[12] * ar)
    d32 = -(P[13] + P[14] * av + P[15] * ar)
    d33 = -(P[16] + P[17] * av + P[18] * ar)
    c = math.cos(eta_psi)
    s = math.sin(eta_psi)
    out[0] = u * c - v * s
    out[1] = u * s + v * c
    out[2] = r
    # Row 1 of eq. (1): m11 u̇ = (m22 v + m23 r) r - d11 u + τ_u + τ_wu.
    out[3] = ((m22 * v + m23 * r) * r - d11 * u + tau_u + tw[0]) / m11
    # Rows 2-3: the (v, r) block [[m22, m23], [m23, m33]] solved in closed form (m̄33 = det).
    rv = -m11 * u * r - (d22 * v + d23 * r) + tw[1]
    rr = -(m22 - m11) * u * v - m23 * u * r - (d32 * v + d33 * r) + tau_r + tw[2]
    det = m22 * m33 - m23 * m23
    out[4] = (m33 * rv - m23 * rr) / det
    out[5] = (m22 * rr - m23 * rv) / det


@numba.njit(cache=True)
def rk4_vehicle(x, tu, tr, t0, h, substeps, Pi, i, G, c, amp, omega, phase, gm_T, gm_b, gm_w, work):  # noqa: PLR0913
    """Integrate vehicle ``i``'s state ``x = [η, ν]`` (6,) in place over one period ``h``.

    ``τ`` is held (zero-order hold); the disturbance is evaluated at every RK4 stage time.
    ``work`` is scratch space of shape (6, 6).
    """
    dt = h / substeps
    k1, k2, k3, k4, xs = work[0], work[1], work[2], work[3], work[4]
    tw = work[5, :3]
    for step in range(substeps):
        s0 = step * dt
        t = t0 + s0
        disturbance_force(tw, i, t, s0, G, c, amp, omega, phase, gm_T, gm_b, gm_w)
        _deriv(k1, x[2], x[3:], tu, tr, tw, Pi)
        for j in range(6):
            xs[j] = x[j] + 0.5 * dt * k1[j]
        disturbance_force(tw, i, t + 0.5 * dt, s0 + 0.5 * dt, G, c, amp, omega, phase, gm_T, gm_b, gm_w)
        _deriv(k2, xs[2], xs[3:], tu, tr, tw, Pi)
        for j in range(6):
            xs[j] = x[j] + 0.5 * dt * k2[j]
        _deriv(k3, xs[2], xs[3:], tu, tr, tw, Pi)
        for j in range(6):
            xs[j] = x[j] + dt * k3[j]
        disturbance_force(tw, i, t + dt, s0 + dt, G, c, amp, omega, phase, gm_T, gm_b, gm_w)
        _deriv(k4, xs[2], xs[3:], tu, tr, tw, Pi)
        for j in range(6):
            x[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


@numba.njit(cache=True)
def plant_kernel(eta, nu, tau, t0, h, substeps, P, G, c, amp, omega, phase, gm_T, gm_b, gm_w):  # noqa: PLR0913
    """Integrate ``N`` vehicles over one control period ``h`` with ``substeps`` RK4 steps, in place.

    This is the plant alone (the benchmark's machine limit). ``P`` is ``(N, 19)``
    (:meth:`VesselParams.packed`), ``t0`` is ``(N,)``.
    """
    x = np.empty(6)
    work = np.empty((6, 6))
    for i in range(eta.shape[0]):
        for j in range(3):
            x[j] = eta[i, j]
            x[3 + j] = nu[i, j]
        rk4_vehicle(
            x, tau[i, 0], tau[i, 1], t0[i], h, substeps, P[i], i, G, c, amp, omega, phase, gm_T, gm_b, gm_w, work
        )
        for j in range(3):
            eta[i, j] = x[j]
            nu[i, j] = x[3 + j]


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
    plant_kernel(
        e, v, np.ascontiguousarray(tau, dtype=np.float64), np.ascontiguousarray(t0, dtype=np.float64),
        float(h), int(substeps), P, dist.G, dist.c, dist.amp, dist.omega, dist.phase,
        dist.gm_T, dist.gm_b, dist.gm_w,
    )  # fmt: skip
    return e, v

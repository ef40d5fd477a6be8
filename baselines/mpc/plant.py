"""The CyberShip II plant of :mod:`usv_gym.dynamics` as CasADi expressions (the MPC's model).

The same equations as the compiled plant, from the same packed parameters, so a model
predictive controller can differentiate them:

* :func:`state_derivative`: eq. (1), ``η̇ = J(ψ)ν``, ``M ν̇ = -C(ν)ν - D(ν)ν + τ + τ_w``, written
  as (11)-(12) solved for ``ν̇`` exactly as the compiled ``usv_gym.dynamics._deriv``;
* :func:`disturbance`: the parametric load ``τ_w(t) = G [c + Σ_k a_k ∘ sin(ω_k t + φ_k) + b(t)]``
  with the Gauss-Markov part ``b(t_k + s) = b_k e^{-s/T} + T w_k (1 - e^{-s/T})`` of
  :mod:`usv_gym.disturbances`, packed by :func:`pack_disturbance`;
* :func:`rk4_period`: one control period of ``substeps`` classical RK4 steps with ``τ`` held and
  the disturbance evaluated at every stage time, as ``usv_gym.dynamics.rk4_vehicle``;
* :func:`rk4_period_sampled`: the same step with the disturbance given at the stage times
  (what the MPC uses: the disturbance is evaluated once, numerically, by ``usv_gym``'s own code).

Every function works on ``casadi.SX``/``MX`` and on plain floats alike; tests check them
against the compiled plant to 1e-12.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from usv_gym.disturbances import MAX_SINES, DisturbanceState
from usv_gym.params import N_PACKED

__all__ = [
    "N_DIST",
    "state_derivative",
    "pack_disturbance",
    "disturbance",
    "stage_offsets",
    "rk4_period",
    "rk4_period_sampled",
    "period_function",
]

#: Length of a packed disturbance vector: G (9), c (3), amp, omega, phase (3 K each), T, b, w (3 each).
N_DIST = 9 + 3 + 9 * MAX_SINES + 9


def _vcat(items):
    return ca.vertcat(*items)


def state_derivative(x, tau, tw, P):
    """``[η̇, ν̇]`` of eq. (1) for state ``x = [x, y, ψ, u, v, r]``.

    Parameters
    ----------
    x : (6,) state (m, m, rad, m/s, m/s, rad/s).
    tau : (2,) held controls ``[τ_u, τ_r]`` (N, N·m); the sway force is zero.
    tw : (3,) disturbance ``[τ_wu, τ_wv, τ_wr]`` (N, N, N·m).
    P : (19,) packed vessel parameters (:meth:`usv_gym.params.VesselParams.packed`).
    """
    m11, m22, m23, m33 = P[0], P[1], P[2], P[3]
    psi, u, v, r = x[2], x[3], x[4], x[5]
    au, av, ar = ca.fabs(u), ca.fabs(v), ca.fabs(r)
    # The damping entries d_ij of D(ν) under eq. (1).
    d11 = -(P[4] + P[5] * au + P[6] * u * u)
    d22 = -(P[7] + P[8] * av + P[9] * ar)
    d23 = -(P[10] + P[11] * av + P[12] * ar)
    d32 = -(P[13] + P[14] * av + P[15] * ar)
    d33 = -(P[16] + P[17] * av + P[18] * ar)
    c, s = ca.cos(psi), ca.sin(psi)
    du = ((m22 * v + m23 * r) * r - d11 * u + tau[0] + tw[0]) / m11
    rv = -m11 * u * r - (d22 * v + d23 * r) + tw[1]
    rr = -(m22 - m11) * u * v - m23 * u * r - (d32 * v + d33 * r) + tau[1] + tw[2]
    det = m22 * m33 - m23 * m23  # m̄_33 of (11)
    return _vcat([u * c - v * s, u * s + v * c, r, du, (m33 * rv - m23 * rr) / det, (m22 * rr - m23 * rv) / det])


def pack_disturbance(dist: DisturbanceState, i: int) -> np.ndarray:
    """Vehicle ``i``'s disturbance arrays as one flat vector of length :data:`N_DIST`.

    The Gauss-Markov part is packed as it stands (``b`` at the start of the current period and the
    held forcing ``w``); :func:`disturbance` then gives ``τ_w`` exactly for as long as ``w`` is held.
    """
    return np.concatenate(
        [
            dist.G[i].ravel(), dist.c[i], dist.amp[i].ravel(), dist.omega[i].ravel(), dist.phase[i].ravel(),
            dist.gm_T[i], dist.gm_b[i], dist.gm_w[i],
        ]
    )  # fmt: skip


def disturbance(t, s, D):
    """``τ_w`` at time ``t`` (s), ``s`` seconds after the packed Gauss-Markov state, for packed ``D``."""
    K = MAX_SINES
    G = [D[j] for j in range(9)]
    base = 12
    w = [D[9 + a] for a in range(3)]
    for k in range(K):
        for a in range(3):
            amp = D[base + 3 * k + a]
            om = D[base + 3 * K + 3 * k + a]
            ph = D[base + 6 * K + 3 * k + a]
            w[a] = w[a] + amp * ca.sin(om * t + ph)
    g = base + 9 * K
    for a in range(3):
        T, b, f = D[g + a], D[g + 3 + a], D[g + 6 + a]
        e = ca.exp(-s / T)
        w[a] = w[a] + (b * e + T * f * (1.0 - e))
    return _vcat([G[3 * a] * w[0] + G[3 * a + 1] * w[1] + G[3 * a + 2] * w[2] for a in range(3)])


def stage_offsets(h: float, substeps: int) -> np.ndarray:
    """The distinct RK4 stage times of one period, as offsets from its start: ``j h / (2 substeps)``."""
    return np.arange(2 * substeps + 1) * (h / (2 * substeps))


def _rk4(x, tau, h, substeps, P, tw_at):
    dt = h / substeps
    for step in range(substeps):
        tw0, tw_half, tw1 = tw_at(2 * step), tw_at(2 * step + 1), tw_at(2 * step + 2)
        k1 = state_derivative(x, tau, tw0, P)
        k2 = state_derivative(x + 0.5 * dt * k1, tau, tw_half, P)
        k3 = state_derivative(x + 0.5 * dt * k2, tau, tw_half, P)
        k4 = state_derivative(x + dt * k3, tau, tw1, P)
        x = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def rk4_period(x, tau, t0, h: float, substeps: int, P, D, s0=0.0):
    """``x`` after one period ``h`` from time ``t0``: ``substeps`` RK4 steps, ``τ`` held (ZOH), the
    disturbance (packed ``D``) evaluated at every stage time; ``s0`` is the time since ``D``'s
    Gauss-Markov state was packed."""
    offsets = stage_offsets(h, substeps)

    def tw_at(j):
        return disturbance(t0 + offsets[j], s0 + offsets[j], D)

    return _rk4(x, tau, h, substeps, P, tw_at)


def rk4_period_sampled(x, tau, h: float, substeps: int, P, TW):
    """As :func:`rk4_period`, with the disturbance given at the stage times: ``TW`` is
    ``(3, 2 substeps + 1)`` (column ``j`` at offset ``j h / (2 substeps)``, :func:`stage_offsets`)."""
    return _rk4(x, tau, h, substeps, P, lambda j: TW[:, j])


def period_function(h: float, substeps: int, *, sampled: bool = True) -> ca.Function:
    """A compiled-graph ``casadi.Function`` of one period.

    ``sampled``: ``F(x, tau, P, TW) -> x_next`` (:func:`rk4_period_sampled`); otherwise
    ``F(x, tau, t0, P, D) -> x_next`` (:func:`rk4_period` with ``s0 = 0``).
    """
    x = ca.SX.sym("x", 6)
    tau = ca.SX.sym("tau", 2)
    P = ca.SX.sym("P", N_PACKED)
    if sampled:
        TW = ca.SX.sym("TW", 3, 2 * substeps + 1)
        return ca.Function("period", [x, tau, P, TW], [rk4_period_sampled(x, tau, h, substeps, P, TW)])
    t0 = ca.SX.sym("t0")
    D = ca.SX.sym("D", N_DIST)
    return ca.Function("period", [x, tau, t0, P, D], [rk4_period(x, tau, t0, h, substeps, P, D)])

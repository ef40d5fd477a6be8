"""Pieces shared by both controllers of Dai, He and Lin (2019).

* Step 1 of the backstepping design: the virtual controls ``α_1, α_2, α_3`` of (22)-(24) and
  their total time derivatives in closed form, ``α̇ = ∂α/∂η · J(ψ)ν + ∂α/∂t`` (ERRATA), from the
  measured ``η, ν``, the reference (with ``η̇_d, η̈_d``) and the bounds (with two derivatives);
* the transverse functions ``h_1, h_2`` of (30), their derivatives (31), ``Q`` (28) and
  ``Q⁻¹`` (32);
* the barrier's edge: a measured error at or past its bound is saturated just inside the band
  (``edge``), so the controllers never see an infinite ``z`` or ``p``.

All functions are batched over ``N`` vehicles and use ``usv_gym``'s bounds and references.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from usv_gym.bounds import BoundValues, barrier_partials
from usv_gym.params import VesselParams
from usv_gym.references import ReferenceValues

__all__ = ["VirtualControl", "virtual_control", "Transverse", "transverse", "q_matrix", "q_inverse"]


class VirtualControl(NamedTuple):
    """Step-1 quantities, each ``(N, 3)`` unless noted."""

    alpha: np.ndarray  # α_1, α_2, α_3 of (22)-(24): m/s, m/s, rad/s
    dalpha: np.ndarray  # their total time derivatives
    z1: np.ndarray  # transformed errors z_11, z_12, z_13 of (10)
    p: np.ndarray  # p_i of (19)
    l: np.ndarray  # l_i of (20)  # noqa: E741
    e: np.ndarray  # tracking errors (after the edge saturation)
    saturated: np.ndarray  # bool (N, 3): the measured error was at or past the edge


def virtual_control(
    eta: np.ndarray, nu: np.ndarray, ref: ReferenceValues, b: BoundValues, k1: np.ndarray, *, edge: float = 1e-3
) -> VirtualControl:
    """Virtual controls (22)-(24) and their closed-form time derivatives.

    Parameters
    ----------
    eta, nu : (N, 3) measured ``η`` and ``ν``.
    ref : reference values at the sample time.
    b : bound values (with first and second derivatives) at the sample time.
    k1 : (3,) gains ``k_11, k_12, k_13``.
    edge : the error is kept inside ``[-(1-edge) e_low, (1-edge) e_up]``; outside that the barrier
        is saturated and ``saturated`` says so (eq. (10) is undefined on and past the bound).
    """
    e_raw = eta - ref.eta
    lo, hi = -(1.0 - edge) * b.low, (1.0 - edge) * b.up
    e = np.clip(e_raw, lo, hi)
    saturated = (e_raw <= lo) | (e_raw >= hi)
    bp = barrier_partials(e, b)
    psi = eta[:, 2]
    c, s = np.cos(psi), np.sin(psi)
    u, v, r = nu[:, 0], nu[:, 1], nu[:, 2]
    # ė of (14)-(16) from the measured velocities.
    edot = np.stack([u * c - v * s, u * s + v * c, r], axis=1) - ref.deta
    zdot = bp.p * edot + bp.l
    pdot = bp.p_e * edot + bp.p_t
    ldot = bp.l_e * edot + bp.l_t
    num = -k1 * bp.z - bp.l
    # Ψ_1, Ψ_2 and α_3 share one form: p⁻¹(-k z - l) + η̇_d (22)-(24).
    Psi = num / bp.p + ref.deta
    dPsi = -pdot / bp.p**2 * num + (-k1 * zdot - ldot) / bp.p + ref.ddeta
    a1 = c * Psi[:, 0] + s * Psi[:, 1]
    a2 = -s * Psi[:, 0] + c * Psi[:, 1]
    da1 = r * a2 + c * dPsi[:, 0] + s * dPsi[:, 1]
    da2 = -r * a1 - s * dPsi[:, 0] + c * dPsi[:, 1]
    alpha = np.stack([a1, a2, Psi[:, 2]], axis=1)
    dalpha = np.stack([da1, da2, dPsi[:, 2]], axis=1)
    return VirtualControl(alpha, dalpha, bp.z, bp.p, bp.l, e, saturated)


class Transverse(NamedTuple):
    """Transverse functions (30) and their ``β``-derivatives (31), each ``(N,)``."""

    h0: np.ndarray  # h̄_0 = ε_2 arctan β
    h1: np.ndarray
    h2: np.ndarray
    dh1: np.ndarray
    dh2: np.ndarray


def transverse(beta: np.ndarray, p: VesselParams, eps1: float, eps2: float) -> Transverse:
    """``h_1, h_2`` of (30) with ``h̄_0 = ε_2 arctan β`` and ``∂h/∂β`` of (31)."""
    h0 = eps2 * np.arctan(beta)
    sc = np.sin(h0) * np.cos(h0)
    g = eps1 * eps2 / (1.0 + beta * beta)
    return Transverse(
        h0=h0,
        h1=eps1 / (2.0 * p.m22) * (h0 + sc),
        h2=eps1 / (2.0 * p.m23) * (h0 - sc),
        dh1=g * np.cos(h0) ** 2 / p.m22,
        dh2=g * np.sin(h0) ** 2 / p.m23,
    )


def q_matrix(tr: Transverse, p: VesselParams) -> np.ndarray:
    """``Q`` of (28), shape ``(N, 2, 2)``; ``det Q = ε_1 ε_2 / (m̄_33 (1 + β²))`` (31)."""
    Q = np.empty(tr.h0.shape + (2, 2))
    Q[:, 0, 0] = -p.m23 / p.mbar33
    Q[:, 0, 1] = -tr.dh1
    Q[:, 1, 0] = p.m22 / p.mbar33
    Q[:, 1, 1] = -tr.dh2
    return Q


def q_inverse(beta: np.ndarray, tr: Transverse, p: VesselParams, eps1: float, eps2: float) -> np.ndarray:
    """``Q⁻¹`` in the closed form (32), shape ``(N, 2, 2)``."""
    Qi = np.empty(beta.shape + (2, 2))
    g = (1.0 + beta * beta) / (eps1 * eps2)
    Qi[:, 0, 0] = -p.mbar33 * np.sin(tr.h0) ** 2 / p.m23
    Qi[:, 0, 1] = p.mbar33 * np.cos(tr.h0) ** 2 / p.m22
    Qi[:, 1, 0] = -p.m22 * g
    Qi[:, 1, 1] = -p.m23 * g
    return Qi

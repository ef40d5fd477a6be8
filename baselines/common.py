"""Pieces shared by both controllers of Dai, He and Lin (2019).

* Step 1 of the backstepping design: the virtual controls ``α_1, α_2, α_3`` of (22)-(24) and
  their total time derivatives in closed form, ``α̇ = ∂α/∂η · J(ψ)ν + ∂α/∂t`` (docs/paper-notes.md), from the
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

from baselines import kernels as BK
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
    l: np.ndarray  # l_i of (20)
    e: np.ndarray  # tracking errors (after the edge saturation)
    saturated: np.ndarray  # bool (N, 3): the measured error was at or past the edge


def virtual_control(
    eta: np.ndarray, nu: np.ndarray, ref: ReferenceValues, b: BoundValues, k1: np.ndarray, *, edge: float = 1e-3
) -> VirtualControl:
    """Virtual controls (22)-(24) and their closed-form time derivatives, for ``N`` vehicles.

    A batched front of the compiled :func:`baselines.kernels.virtual_control1` the controllers use.

    Parameters
    ----------
    eta, nu : (N, 3) measured ``η`` and ``ν``.
    ref : reference values at the sample time.
    b : bound values (with first and second derivatives) at the sample time.
    k1 : (3,) gains ``k_11, k_12, k_13``.
    edge : the error is kept inside ``[-(1-edge) e_low, (1-edge) e_up]``; outside that the barrier
        is saturated and ``saturated`` says so (eq. (10) is undefined on and past the bound).
    """
    eta = np.ascontiguousarray(eta, dtype=float)
    nu = np.ascontiguousarray(nu, dtype=float)
    n = eta.shape[0]
    refv = np.ascontiguousarray(np.concatenate([ref.eta, ref.deta, ref.ddeta], axis=1))
    bv = np.ascontiguousarray(np.stack(list(b), axis=1))
    k1 = np.ascontiguousarray(k1, dtype=float)
    T = np.zeros((n, BK.N_TERMS))
    for i in range(n):
        BK.virtual_control1(eta[i], nu[i], refv[i], bv[i], k1, float(edge), T[i], np.empty(16))
    e = np.clip(eta - ref.eta, -(1.0 - edge) * b.low, (1.0 - edge) * b.up)
    bp = barrier_partials(e, b)
    return VirtualControl(
        alpha=T[:, BK.T_ALPHA : BK.T_ALPHA_END], dalpha=T[:, BK.T_DALPHA : BK.T_DALPHA_END],
        z1=bp.z, p=bp.p, l=bp.l, e=e, saturated=T[:, BK.T_SAT : BK.T_SAT_END] > 0.5,
    )  # fmt: skip


class Transverse(NamedTuple):
    """Transverse functions (30) and their ``β``-derivatives (31), each ``(N,)``."""

    h0: np.ndarray  # h̄_0 = ε_2 arctan β
    h1: np.ndarray
    h2: np.ndarray
    dh1: np.ndarray
    dh2: np.ndarray


def transverse(beta: np.ndarray, p: VesselParams, eps1: float, eps2: float) -> Transverse:
    """``h_1, h_2`` of (30) with ``h̄_0 = ε_2 arctan β`` and ``∂h/∂β`` of (31) (kernel ``transverse1``)."""
    beta = np.atleast_1d(np.asarray(beta, dtype=float))
    out = np.empty((beta.shape[0], 5))
    m22 = np.broadcast_to(p.m22, beta.shape)
    m23 = np.broadcast_to(p.m23, beta.shape)
    for i in range(beta.shape[0]):
        BK.transverse1(beta[i], float(m22[i]), float(m23[i]), float(eps1), float(eps2), out[i])
    return Transverse(*out.T)


def q_matrix(tr: Transverse, p: VesselParams) -> np.ndarray:
    """``Q`` of (28), shape ``(N, 2, 2)``; ``det Q = ε_1 ε_2 / (m̄_33 (1 + β²))`` (31)."""
    Q = np.empty(tr.h0.shape + (2, 2))
    Q[:, 0, 0] = -p.m23 / p.mbar33
    Q[:, 0, 1] = -tr.dh1
    Q[:, 1, 0] = p.m22 / p.mbar33
    Q[:, 1, 1] = -tr.dh2
    return Q


def q_inverse(beta: np.ndarray, tr: Transverse, p: VesselParams, eps1: float, eps2: float) -> np.ndarray:
    """``Q⁻¹`` in the closed form (32), shape ``(N, 2, 2)`` (kernel ``q_inverse1``)."""
    beta = np.atleast_1d(np.asarray(beta, dtype=float))
    Qi = np.empty(beta.shape + (2, 2))
    m22 = np.broadcast_to(p.m22, beta.shape)
    m23 = np.broadcast_to(p.m23, beta.shape)
    mb33 = np.broadcast_to(p.mbar33, beta.shape)
    for i in range(beta.shape[0]):
        BK.q_inverse1(beta[i], float(tr.h0[i]), float(m22[i]), float(m23[i]), float(mb33[i]), float(eps1),
                      float(eps2), Qi[i])  # fmt: skip
    return Qi

"""Model-based transverse-function control with prescribed performance, §3 of the paper."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from baselines.common import q_inverse, q_matrix, transverse, virtual_control
from baselines.policy import ReferenceController
from usv_gym import _validate as _v
from usv_gym.core import ControllerInput
from usv_gym.dynamics import expanded_terms
from usv_gym.scenarios import Scenario

__all__ = ["MBCParams", "MBC"]


@dataclass(frozen=True)
class MBCParams:
    """Gains and initial conditions of the model-based controller; defaults are §5's.

    Units: gains in 1/s except ``eps1`` (m/s · kg scale of (30)) and ``eps2`` (dimensionless).
    """

    k1: tuple[float, float, float] = (0.1, 0.4, 0.8)  # k_11, k_12, k_13 of (22)-(24)
    k2: tuple[float, float] = (2.0, 5.0)  # K_2 = diag(k_21, k_22) of (38)-(39)
    k31: float = 10.0  # surge gain of (37)
    kd1: float = 2.0  # surge observer gain of (33)
    kd2: tuple[float, float] = (2.0, 2.0)  # K_d2 = diag of (35)
    eps1: float = 6.0  # ε_1 of (30)
    eps2: float = 4.0  # ε_2 of (30)
    beta0: float = 0.0  # β(0) (ERRATA: the paper's "β̇(0) = 0" read as β(0) = 0)
    xi1_0: float = 0.0  # ξ_1(0)
    xi2_0: tuple[float, float] = (9.0, 2.0)  # ξ_2(0)
    edge: float = 1e-3  # measured errors are kept inside (1 - edge) of the band

    def __post_init__(self) -> None:
        o = "MBCParams"
        object.__setattr__(self, "k1", _v.vector(o, "k1", self.k1, 3, positive_only=True))
        object.__setattr__(self, "k2", _v.vector(o, "k2", self.k2, 2, positive_only=True))
        object.__setattr__(self, "kd2", _v.vector(o, "kd2", self.kd2, 2, positive_only=True))
        object.__setattr__(self, "xi2_0", _v.vector(o, "xi2_0", self.xi2_0, 2))
        for n in ("k31", "kd1", "eps1", "eps2"):
            _v.positive(o, n, getattr(self, n))
        _v.finite(o, "beta0", self.beta0)
        _v.finite(o, "xi1_0", self.xi1_0)
        e = _v.positive(o, "edge", self.edge)
        if e >= 0.5:
            raise ValueError(f"{o}.edge must be in (0, 0.5), got {self.edge!r}")


class MBC(ReferenceController):
    """Control laws (37)-(39) with disturbance observers (33), (35).

    State per vehicle: ``[β, ξ_1, ξ_21, ξ_22]``.  The damping terms ``f_u, f_v, f_r`` use the
    scenario's ``controller_model`` (the true vessel unless a mismatch is set).

    Examples
    --------
    >>> import gymnasium as gym, usv_gym
    >>> env = gym.make("UnderactuatedUSV-v0")
    >>> obs, info = env.reset(seed=0)
    >>> mbc = MBC(env)
    >>> action, _ = mbc.predict(obs)
    >>> action.shape, bool(abs(action).max() <= 1)
    ((2,), True)
    """

    n_state = 4
    name = "MBC"

    def __init__(self, env, params: MBCParams | None = None, *, substeps: int = 4) -> None:
        super().__init__(env, substeps=substeps)
        self.params = MBCParams() if params is None else params
        if not isinstance(self.params, MBCParams):
            raise ValueError(f"params must be an MBCParams, got {self.params!r}")

    def initial_state(self, n: int) -> np.ndarray:
        p = self.params
        x = np.zeros((n, 4))
        x[:, 0] = p.beta0
        x[:, 1] = p.xi1_0
        x[:, 2:4] = p.xi2_0
        return x

    def sample_terms(self, ci: ControllerInput, scenarios: list[Scenario]) -> dict[str, np.ndarray]:
        ref, b = self.time_functions(ci, scenarios)
        vc = virtual_control(ci.eta, ci.nu, ref, b, np.asarray(self.params.k1), edge=self.params.edge)
        ex = expanded_terms(ci.nu, self.model)
        psi = ci.eta[:, 2]
        c, s = np.cos(psi), np.sin(psi)
        zp = vc.z1 * vc.p
        return {
            "u": ci.nu[:, 0], "v": ci.nu[:, 1], "r": ci.nu[:, 2],
            "alpha": vc.alpha, "dalpha": vc.dalpha,
            "z21": ci.nu[:, 0] - vc.alpha[:, 0],
            # Cross terms of (37)-(39) that cancel the z_2 coupling of (25).
            "cross_u": -zp[:, 0] * c - zp[:, 1] * s,
            "cross_v": zp[:, 0] * s - zp[:, 1] * c,
            "cross_r": -zp[:, 2],
            "phi_u": ex.phi_u, "phi_v": ex.phi_v, "phi_r": ex.phi_r,
            "f_u": ex.f_u, "f_v": ex.f_v, "f_r": ex.f_r,
            "saturated": vc.saturated,
        }  # fmt: skip

    def _laws(self, x: np.ndarray, T: dict[str, np.ndarray]):
        p, m = self.params, self.model
        beta = x[:, 0]
        tr = transverse(beta, m, p.eps1, p.eps2)
        z22 = T["v"] - T["alpha"][:, 1] - tr.h1
        z23 = T["r"] - T["alpha"][:, 2] - tr.h2
        tw_u = x[:, 1] + p.kd1 * T["z21"]  # (33)
        tw_v = x[:, 2] + p.kd2[0] * z22  # (35)
        tw_r = x[:, 3] + p.kd2[1] * z23
        da = T["dalpha"]
        tau_u = m.m11 * (-p.k31 * T["z21"] - T["phi_u"] + T["f_u"] - tw_u + da[:, 0] + T["cross_u"])  # (37)
        zb22 = -p.k2[0] * z22 - T["phi_v"] + T["f_v"] + da[:, 1] - tw_v + T["cross_v"]
        zb31 = -p.k2[1] * z23 - T["phi_r"] + T["f_r"] + da[:, 2] - tw_r + T["cross_r"]
        Qi = q_inverse(beta, tr, m, p.eps1, p.eps2)
        tau_r = Qi[:, 0, 0] * zb22 + Qi[:, 0, 1] * zb31  # (38)
        beta_dot = Qi[:, 1, 0] * zb22 + Qi[:, 1, 1] * zb31  # (39)
        return tr, z22, z23, tw_u, tw_v, tw_r, tau_u, tau_r, beta_dot

    def control(self, x, terms):
        _, _, _, _, _, _, tau_u, tau_r, beta_dot = self._laws(x, terms)
        return np.stack([tau_u, tau_r], axis=1), beta_dot

    def derivative(self, x, T, tau):
        p, m = self.params, self.model
        tr, z22, z23, tw_u, tw_v, tw_r, _, _, beta_dot = self._laws(x, T)
        da = T["dalpha"]
        Q = q_matrix(tr, m)
        q_v = Q[:, 0, 0] * tau[:, 1] + Q[:, 0, 1] * beta_dot
        q_r = Q[:, 1, 0] * tau[:, 1] + Q[:, 1, 1] * beta_dot
        dx = np.empty_like(x)
        dx[:, 0] = beta_dot
        dx[:, 1] = T["z21"] - p.kd1 * (T["phi_u"] - T["f_u"] + tau[:, 0] / m.m11 - da[:, 0] + tw_u)  # (33)
        dx[:, 2] = z22 - p.kd2[0] * (T["phi_v"] - T["f_v"] + q_v - da[:, 1]) - p.kd2[0] * tw_v  # (35)
        dx[:, 3] = z23 - p.kd2[1] * (T["phi_r"] - T["f_r"] + q_r - da[:, 2]) - p.kd2[1] * tw_r
        return dx

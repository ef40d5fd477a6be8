"""Adaptive neural-network transverse-function control with prescribed performance, §4."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from baselines.common import q_inverse, q_matrix, transverse, virtual_control
from baselines.policy import ReferenceController
from baselines.rbf import grid_centres, rbf_features
from usv_gym import _validate as _v
from usv_gym.core import ControllerInput
from usv_gym.dynamics import expanded_terms
from usv_gym.scenarios import Scenario

__all__ = ["ANNCParams", "ANNC"]


@dataclass(frozen=True)
class ANNCParams:
    """Gains, network layout and initial conditions of the adaptive controller; defaults are §5's
    and, where the paper is silent, ERRATA's (RBF width convention, grid shape, end points)."""

    k1: tuple[float, float, float] = (0.1, 0.1, 0.4)  # k_11, k_12, k_13 of (22)-(24)
    k41: float = 2.0  # surge gain of (55)
    k5: tuple[float, float] = (3.0, 3.0)  # K_5 = diag(k_51, k_52) of (56)-(57)
    gamma: tuple[float, float, float] = (2.0, 10.0, 4.0)  # Γ_1, Γ_2, Γ_3 of (58) (scalar gains)
    sigma: tuple[float, float, float] = (0.2, 0.2, 0.4)  # σ-modification of (58)
    kd3: float = 4.0  # observer gain of (51)
    kd4: tuple[float, float] = (3.0, 1.0)  # K_d4 = diag of (53)
    kwu: float = 2.0  # k_wu of (49)-(51)
    kwvr: tuple[float, float] = (6.0, 10.0)  # K_wvr = diag(k_wv, k_wr) of (53)
    eps1: float = 6.0
    eps2: float = 4.0
    beta0: float = 0.0
    xi3_0: float = -2.0  # ξ_3(0) (ERRATA: the paper's "ξ_1(0) = -2")
    xi4_0: tuple[float, float] = (6.0, 9.0)  # ξ_4(0)
    # Network S_1(u): nodes evenly spaced on u_range, endpoints included.
    u_range: tuple[float, float] = (-2.4, 0.0)  # m/s
    u_nodes: int = 9
    u_width: float = 0.4  # m/s
    # Networks S_2, S_3(v, r): a v_nodes x r_nodes grid on v_range x r_range.
    v_range: tuple[float, float] = (0.0, 1.5)  # m/s
    r_range: tuple[float, float] = (-3.0, 4.0)  # rad/s
    v_nodes: int = 6
    r_nodes: int = 10
    vr_width: float = 0.6
    width_factor: float = 1.0  # s_j = exp(-|Z - c_j|^2 / (width_factor w^2)); 1 or 2
    edge: float = 1e-3

    def __post_init__(self) -> None:
        o = "ANNCParams"
        for n, size in (("k1", 3), ("k5", 2), ("gamma", 3), ("sigma", 3), ("kd4", 2), ("kwvr", 2)):
            object.__setattr__(self, n, _v.vector(o, n, getattr(self, n), size, positive_only=True))
        object.__setattr__(self, "xi4_0", _v.vector(o, "xi4_0", self.xi4_0, 2))
        for n in ("u_range", "v_range", "r_range"):
            lo, hi = _v.vector(o, n, getattr(self, n), 2)
            if hi <= lo:
                raise ValueError(f"{o}.{n} must be increasing, got {getattr(self, n)!r}")
        for n in ("k41", "kd3", "kwu", "eps1", "eps2", "u_width", "vr_width"):
            _v.positive(o, n, getattr(self, n))
        for n in ("u_nodes", "v_nodes", "r_nodes"):
            val = getattr(self, n)
            if isinstance(val, bool) or not isinstance(val, int) or val < 2:
                raise ValueError(f"{o}.{n} must be an int >= 2, got {val!r}")
        if self.width_factor not in (1.0, 2.0):
            raise ValueError(f"{o}.width_factor must be 1 or 2, got {self.width_factor!r}")
        _v.finite(o, "beta0", self.beta0)
        _v.finite(o, "xi3_0", self.xi3_0)
        e = _v.positive(o, "edge", self.edge)
        if e >= 0.5:
            raise ValueError(f"{o}.edge must be in (0, 0.5), got {self.edge!r}")


class ANNC(ReferenceController):
    """Control laws (55)-(57), observers (51), (53), adaptation (58) with σ-modification.

    The masses are known (Remark 1); the damping ``f_u, f_v, f_r`` is unknown and learned by
    the RBF networks ``Ŵ_1ᵀS_1(u)``, ``Ŵ_2ᵀS_2(v, r)``, ``Ŵ_3ᵀS_3(v, r)``.  State per vehicle:
    ``[β, ξ_3, ξ_41, ξ_42, Ŵ_1, Ŵ_2, Ŵ_3]``.

    Examples
    --------
    >>> import gymnasium as gym, usv_gym
    >>> env = gym.make("UnderactuatedUSV-v0")
    >>> obs, info = env.reset(seed=0)
    >>> annc = ANNC(env)
    >>> action, _ = annc.predict(obs)
    >>> annc.state.shape
    (1, 133)
    """

    name = "ANNC"

    def __init__(self, env, params: ANNCParams | None = None, *, substeps: int = 4) -> None:
        super().__init__(env, substeps=substeps)
        self.params = p = ANNCParams() if params is None else params
        if not isinstance(p, ANNCParams):
            raise ValueError(f"params must be an ANNCParams, got {p!r}")
        self.c1 = grid_centres([p.u_range], [p.u_nodes])
        self.c2 = grid_centres([p.v_range, p.r_range], [p.v_nodes, p.r_nodes])
        self.n1, self.n2 = self.c1.shape[0], self.c2.shape[0]
        self.n_state = 4 + self.n1 + 2 * self.n2
        self._w1 = slice(4, 4 + self.n1)
        self._w2 = slice(4 + self.n1, 4 + self.n1 + self.n2)
        self._w3 = slice(4 + self.n1 + self.n2, self.n_state)

    def initial_state(self, n: int) -> np.ndarray:
        p = self.params
        x = np.zeros((n, self.n_state))  # Ŵ_i(0) = 0
        x[:, 0] = p.beta0
        x[:, 1] = p.xi3_0
        x[:, 2:4] = p.xi4_0
        return x

    def sample_terms(self, ci: ControllerInput, scenarios: list[Scenario]) -> dict[str, np.ndarray]:
        p = self.params
        ref, b = self.time_functions(ci, scenarios)
        vc = virtual_control(ci.eta, ci.nu, ref, b, np.asarray(p.k1), edge=p.edge)
        ex = expanded_terms(ci.nu, self.model)  # only φ (mass terms) is used: damping is unknown
        psi = ci.eta[:, 2]
        c, s = np.cos(psi), np.sin(psi)
        zp = vc.z1 * vc.p
        return {
            "u": ci.nu[:, 0], "v": ci.nu[:, 1], "r": ci.nu[:, 2],
            "alpha": vc.alpha, "dalpha": vc.dalpha,
            "z21": ci.nu[:, 0] - vc.alpha[:, 0],
            "cross_u": -zp[:, 0] * c - zp[:, 1] * s,
            "cross_v": zp[:, 0] * s - zp[:, 1] * c,
            "cross_r": -zp[:, 2],
            "phi_u": ex.phi_u, "phi_v": ex.phi_v, "phi_r": ex.phi_r,
            "S1": rbf_features(ci.nu[:, :1], self.c1, p.u_width, factor=p.width_factor),
            "S2": rbf_features(ci.nu[:, 1:3], self.c2, p.vr_width, factor=p.width_factor),
            "saturated": vc.saturated,
        }  # fmt: skip

    def _laws(self, x: np.ndarray, T: dict[str, np.ndarray]):
        p, m = self.params, self.model
        beta = x[:, 0]
        tr = transverse(beta, m, p.eps1, p.eps2)
        z22 = T["v"] - T["alpha"][:, 1] - tr.h1
        z23 = T["r"] - T["alpha"][:, 2] - tr.h2
        d_u = x[:, 1] + p.kd3 * T["z21"]  # (51)
        d_v = x[:, 2] + p.kd4[0] * z22  # (53)
        d_r = x[:, 3] + p.kd4[1] * z23
        nn1 = np.einsum("nj,nj->n", x[:, self._w1], T["S1"])
        nn2 = np.einsum("nj,nj->n", x[:, self._w2], T["S2"])
        nn3 = np.einsum("nj,nj->n", x[:, self._w3], T["S2"])
        da = T["dalpha"]
        tau_u = m.m11 * (-p.k41 * T["z21"] - T["phi_u"] + nn1 - p.kwu * d_u + da[:, 0] + T["cross_u"])  # (55)
        zb22 = -p.k5[0] * z22 - T["phi_v"] + nn2 + da[:, 1] - p.kwvr[0] * d_v + T["cross_v"]  # (56)
        zb31 = -p.k5[1] * z23 - T["phi_r"] + nn3 + da[:, 2] - p.kwvr[1] * d_r + T["cross_r"]
        Qi = q_inverse(beta, tr, m, p.eps1, p.eps2)
        tau_r = Qi[:, 0, 0] * zb22 + Qi[:, 0, 1] * zb31
        beta_dot = Qi[:, 1, 0] * zb22 + Qi[:, 1, 1] * zb31  # (57)
        return tr, z22, z23, d_u, d_v, d_r, nn1, nn2, nn3, tau_u, tau_r, beta_dot

    def control(self, x, terms):
        *_, tau_u, tau_r, beta_dot = self._laws(x, terms)
        return np.stack([tau_u, tau_r], axis=1), beta_dot

    def derivative(self, x, T, tau):
        p, m = self.params, self.model
        tr, z22, z23, d_u, d_v, d_r, nn1, nn2, nn3, _, _, beta_dot = self._laws(x, T)
        da = T["dalpha"]
        Q = q_matrix(tr, m)
        q_v = Q[:, 0, 0] * tau[:, 1] + Q[:, 0, 1] * beta_dot
        q_r = Q[:, 1, 0] * tau[:, 1] + Q[:, 1, 1] * beta_dot
        dx = np.empty_like(x)
        dx[:, 0] = beta_dot
        dx[:, 1] = p.kwu * T["z21"] - p.kd3 * (T["phi_u"] - nn1 + tau[:, 0] / m.m11 - da[:, 0]) - p.kd3 * p.kwu * d_u
        dx[:, 2] = p.kwvr[0] * z22 - p.kd4[0] * (T["phi_v"] - da[:, 1] + p.kwvr[0] * d_v) - p.kd4[0] * (-nn2 + q_v)
        dx[:, 3] = p.kwvr[1] * z23 - p.kd4[1] * (T["phi_r"] - da[:, 2] + p.kwvr[1] * d_r) - p.kd4[1] * (-nn3 + q_r)
        g1, g2, g3 = p.gamma
        s1, s2, s3 = p.sigma
        dx[:, self._w1] = -g1 * (T["S1"] * T["z21"][:, None] + s1 * x[:, self._w1])  # (58), i = 1
        dx[:, self._w2] = -g2 * (T["S2"] * z22[:, None] + s2 * x[:, self._w2])  # i = 2 with z_22
        dx[:, self._w3] = -g3 * (T["S2"] * z23[:, None] + s3 * x[:, self._w3])  # i = 3 with z_23
        return dx

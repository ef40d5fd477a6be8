"""Adaptive neural-network transverse-function control with prescribed performance, §4."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from baselines import kernels as BK
from baselines.policy import ReferenceController
from baselines.rbf import grid_centres
from usv_gym import _validate as _v

__all__ = ["ANNCParams", "ANNC"]


@dataclass(frozen=True)
class ANNCParams:
    """Gains, network layout and initial conditions of the adaptive controller; defaults are §5's
    and, where the paper is silent, the readings of docs/paper-notes.md (RBF width convention,
    grid shape, end points)."""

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
    xi3_0: float = -2.0  # ξ_3(0): §5's "ξ_1(0) = -2" names ANNC's surge observer ξ_3 (docs/paper-notes.md)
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

    kind = 1
    name = "ANNC"
    n_terms = 0  # set per instance: N_TERMS + the RBF features

    def __init__(self, env, params: ANNCParams | None = None, *, substeps: int = 4) -> None:
        super().__init__(env, substeps=substeps)
        self.params = p = ANNCParams() if params is None else params
        if not isinstance(p, ANNCParams):
            raise ValueError(f"params must be an ANNCParams, got {p!r}")
        self.c1 = grid_centres([p.u_range], [p.u_nodes])
        self.c2 = grid_centres([p.v_range, p.r_range], [p.v_nodes, p.r_nodes])
        self.n1, self.n2 = self.c1.shape[0], self.c2.shape[0]
        self.n_terms = BK.N_TERMS + self.n1 + self.n2
        self.q = np.array(
            [*p.k1, p.k41, *p.k5, *p.gamma, *p.sigma, p.kd3, *p.kd4, p.kwu, *p.kwvr, p.eps1, p.eps2, p.edge,
             p.u_width, p.vr_width, p.width_factor], dtype=float,
        )  # fmt: skip
        self.x0 = np.zeros(4 + self.n1 + 2 * self.n2)  # Ŵ_i(0) = 0
        self.x0[:4] = (p.beta0, p.xi3_0, *p.xi4_0)
        self._w1 = slice(4, 4 + self.n1)
        self._w2 = slice(4 + self.n1, 4 + self.n1 + self.n2)
        self._w3 = slice(4 + self.n1 + self.n2, self.x0.shape[0])

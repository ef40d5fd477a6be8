"""Model-based transverse-function control with prescribed performance, §3 of the paper."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from baselines.policy import ReferenceController
from usv_gym import _validate as _v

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
    beta0: float = 0.0  # β(0): §5's "β̇(0) = 0" read as β(0) = 0 (docs/paper-notes.md)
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
    scenario's ``controller_model`` (the true vessel unless a mismatch is set).  The laws are
    compiled in :mod:`baselines.kernels` (``mbc_laws``, ``mbc_deriv``).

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

    kind = 0
    name = "MBC"

    def __init__(self, env, params: MBCParams | None = None, *, substeps: int = 4) -> None:
        super().__init__(env, substeps=substeps)
        self.params = p = MBCParams() if params is None else params
        if not isinstance(p, MBCParams):
            raise ValueError(f"params must be an MBCParams, got {p!r}")
        self.q = np.array([*p.k1, *p.k2, p.k31, p.kd1, *p.kd2, p.eps1, p.eps2, p.edge], dtype=float)
        self.x0 = np.array([p.beta0, p.xi1_0, *p.xi2_0], dtype=float)

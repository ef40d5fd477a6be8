"""Prescribed-performance bounds and the error transformation of §2.3.

The constraint (3) is ``-e_low_i(t) < e_i(t) < e_up_i(t)`` with asymmetric, time-varying,
exponentially shrinking bounds (4), (63)::

    e_up_i(t)  = (e_up0_i  - e_upinf_i)  exp(-κ_up_i t)  + e_upinf_i
    e_low_i(t) = (e_low0_i - e_lowinf_i) exp(-κ_low_i t) + e_lowinf_i

The transformed error ``z_1i`` of (7)/(10) (the corrected form derived in docs/paper-notes.md), its
inverse ``T`` (9), and ``p_i, l_i`` (19)-(20) with ``ż_1i = p_i ė_i + l_i`` are pure functions over arrays.  The partial
derivatives of ``p`` and ``l`` that the controllers need for ``α̇`` in closed form are here too,
so there is one source of truth for every barrier quantity.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from usv_gym import _validate as _v
from usv_gym import kernels as K

__all__ = [
    "BoundValues",
    "PerformanceBounds",
    "PAPER_BOUNDS",
    "transform",
    "transformed_error",
    "barrier_p",
    "barrier_l",
    "barrier_partials",
    "margin",
    "normalised_error",
    "Z_CLIP",
]

#: Transformed errors reported by the env are clipped to ``±Z_CLIP`` (finite outside the band).
Z_CLIP = 5.0


class BoundValues(NamedTuple):
    """Bound magnitudes and their first two time derivatives, each ``(N, 3)``."""

    low: np.ndarray
    up: np.ndarray
    dlow: np.ndarray
    dup: np.ndarray
    ddlow: np.ndarray
    ddup: np.ndarray


@dataclass(frozen=True)
class PerformanceBounds:
    """Asymmetric exponential bounds (4)/(63) on the three tracking errors.

    Each tuple holds the ``(e_1, e_2, e_3)`` entries: metres, metres, radians; rates in 1/s.
    """

    up0: tuple[float, float, float] = (1.0, 5.0, 3.0)
    up_inf: tuple[float, float, float] = (0.1, 0.1, 0.05)
    low0: tuple[float, float, float] = (1.0, 1.0, 6.0)
    low_inf: tuple[float, float, float] = (0.1, 0.1, 3.2)
    rate_up: tuple[float, float, float] = (0.5, 0.5, 0.5)
    rate_low: tuple[float, float, float] = (0.5, 0.5, 0.5)

    def __post_init__(self) -> None:
        o = "PerformanceBounds"
        for name in ("up0", "up_inf", "low0", "low_inf"):
            object.__setattr__(self, name, _v.vector(o, name, getattr(self, name), 3, positive_only=True))
        for name in ("rate_up", "rate_low"):
            object.__setattr__(
                self, name, _v.vector(o, name, getattr(self, name), 3, positive_only=True, allow_zero=True)
            )

    def params(self) -> np.ndarray:
        """Kernel parameters (6, 3): rows ``up0, up_inf, low0, low_inf, rate_up, rate_low``."""
        return np.array([self.up0, self.up_inf, self.low0, self.low_inf, self.rate_up, self.rate_low])

    def evaluate(self, t: np.ndarray) -> BoundValues:
        """Bounds and derivatives at times ``t`` of shape ``(N,)``."""
        t = np.ascontiguousarray(t, dtype=float).reshape(-1)
        out = np.empty((t.shape[0], 6, 3))
        K.bound_eval_batch(np.broadcast_to(self.params(), (t.shape[0], 6, 3)), t, out)
        return BoundValues(*(out[:, k] for k in range(6)))

    def check_encloses(self, e0: np.ndarray, *, owner: str = "Scenario") -> None:
        """Raise ``ValueError`` unless ``-e_low(0) < e0 < e_up(0)`` (Assumption 2)."""
        e0 = np.asarray(e0, dtype=float)
        low, up = np.asarray(self.low0), np.asarray(self.up0)
        for i in range(3):
            if not -low[i] < e0[i] < up[i]:
                raise ValueError(
                    f"{owner}: initial error e_{i + 1}(0) = {e0[i]!r} is not inside "
                    f"(-low0[{i}], up0[{i}]) = ({-low[i]!r}, {up[i]!r}); Assumption 2 requires it"
                )

    def scaled(self, factor: float) -> PerformanceBounds:
        """Every magnitude multiplied by ``factor`` (rates unchanged)."""
        f = _v.positive("PerformanceBounds.scaled", "factor", factor)

        def times(v: tuple[float, float, float]) -> tuple[float, float, float]:
            a, b, c = v
            return (f * a, f * b, f * c)

        return PerformanceBounds(
            up0=times(self.up0), up_inf=times(self.up_inf), low0=times(self.low0), low_inf=times(self.low_inf),
            rate_up=self.rate_up, rate_low=self.rate_low,
        )  # fmt: skip


#: The bounds (63) of §5.
PAPER_BOUNDS = PerformanceBounds()


def transform(z: np.ndarray, gamma: np.ndarray) -> np.ndarray:
    """``T(z, γ) = (e^z - e^-z) / (e^z + γ⁻¹ e^-z)`` of (9); ``e = e_up T``, ``-γ < T < 1``."""
    ez, emz = np.exp(z), np.exp(-z)
    return (ez - emz) / (ez + emz / gamma)


def transformed_error(e: np.ndarray, low: np.ndarray, up: np.ndarray) -> np.ndarray:
    """``z = ½ ln((e_low + e) / (γ (e_up - e)))``, (10) as docs/paper-notes.md derives it; finite inside the band."""
    gamma = low / up
    return 0.5 * np.log((low + e) / (gamma * (up - e)))


def barrier_p(e: np.ndarray, low: np.ndarray, up: np.ndarray) -> np.ndarray:
    """``p = ½ [1/(e_low + e) + 1/(e_up - e)]`` of (19): ``∂z/∂e``."""
    return 0.5 * (1.0 / (low + e) + 1.0 / (up - e))


def barrier_l(e: np.ndarray, b: BoundValues) -> np.ndarray:
    """``l = ½ [ė_low/(e_low + e) - ė_up/(e_up - e) - γ̇/γ]`` of (20): ``∂z/∂t``."""
    return barrier_partials(e, b).l


class BarrierPartials(NamedTuple):
    """``z, p, l`` and the partials of ``p`` and ``l`` in ``e`` and ``t``, each ``(N, 3)``."""

    z: np.ndarray
    p: np.ndarray
    l: np.ndarray  # the paper's symbol
    p_e: np.ndarray
    p_t: np.ndarray
    l_e: np.ndarray
    l_t: np.ndarray


def barrier_partials(e: np.ndarray, b: BoundValues) -> BarrierPartials:
    """All barrier quantities at once (kernel :func:`usv_gym.kernels.barrier`); the total
    derivatives are ``ṗ = p_e ė + p_t`` and ``l̇ = l_e ė + l_t``."""
    e = np.ascontiguousarray(e, dtype=float)
    out = np.empty((7,) + e.shape)
    low, up, dlow, dup, ddlow, ddup = (np.ascontiguousarray(np.broadcast_to(x, e.shape), dtype=float) for x in b)
    K.barrier_batch(e, low, up, dlow, dup, ddlow, ddup, out)
    return BarrierPartials(*out)


def margin(e: np.ndarray, low: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Distance to the nearer bound over half the band width: 1 mid-band, 0 on a bound, < 0 outside."""
    half = 0.5 * (up + low)
    return np.minimum(e + low, up - e) / half


def normalised_error(e: np.ndarray, low: np.ndarray, up: np.ndarray) -> np.ndarray:
    """``e/e_up`` for ``e ≥ 0`` and ``e/e_low`` for ``e < 0``: 0 at zero error, ±1 on the bounds."""
    return np.where(e >= 0.0, e / up, e / low)


def clipped_transformed_error(e: np.ndarray, low: np.ndarray, up: np.ndarray) -> np.ndarray:
    """``z`` of (10) where finite, ``±Z_CLIP`` at and beyond the bounds (never NaN)."""
    inside = (e > -low) & (e < up)
    safe_e = np.where(inside, e, 0.0)
    z = np.where(inside, transformed_error(safe_e, low, up), np.where(e >= up, Z_CLIP, -Z_CLIP))
    return np.clip(z, -Z_CLIP, Z_CLIP)

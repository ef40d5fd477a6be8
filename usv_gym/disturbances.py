"""Environmental disturbances ``τ_w(t)`` acting on the body axes (surge N, sway N, yaw N·m).

Every model is continuous in time and is evaluated inside every RK4 stage by the compiled
plant kernel.  All of them reduce to one parametric form, so one kernel serves them all::

    τ_w(t) = G [ c + Σ_k a_k ∘ sin(ω_k t + φ_k) + b(t) ]

with ``G`` a 3x3 gain (``0.5 M`` for the paper's load of §5), ``c`` a bias, a sum of at most
``MAX_SINES`` sinusoids per axis, and ``b`` a first-order Gauss-Markov state.  Over one control
period ``[t_k, t_k + h]`` the Gauss-Markov forcing ``w_k`` is held, so the state is known in
closed form, ``b(t_k + s) = b_k e^{-s/T} + T w_k (1 - e^{-s/T})``, continuous in time, with rate
``|ḃ| ≤ |b|/T + |w| ≤ 2 w_max`` when ``|b_k| ≤ T w_max`` and ``|w_k| ≤ w_max`` (the rate bound).
Random draws (phases, the Gauss-Markov forcing) come only from the generator passed in, which
the env takes from its ``np_random``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numba
import numpy as np

from usv_gym import _validate as _v
from usv_gym.params import VesselParams

__all__ = [
    "MAX_SINES",
    "Disturbance",
    "NoDisturbance",
    "PaperDisturbance",
    "ConstantDisturbance",
    "GaussMarkovDisturbance",
    "WaveDisturbance",
    "DisturbanceState",
    "DISTURBANCES",
    "disturbance_force",
]

MAX_SINES = 8


@dataclass
class DisturbanceState:
    """Arrays of the parametric form for ``N`` vehicles (the mutable part is ``gm_b, gm_w``)."""

    G: np.ndarray  # (N, 3, 3)
    c: np.ndarray  # (N, 3)
    amp: np.ndarray  # (N, K, 3)
    omega: np.ndarray  # (N, K, 3)
    phase: np.ndarray  # (N, K, 3)
    gm_T: np.ndarray  # (N, 3)  s
    gm_sigma_w: np.ndarray  # (N, 3) std of the held forcing
    gm_wmax: np.ndarray  # (N, 3) bound of the held forcing
    gm_b: np.ndarray  # (N, 3) state at the start of the period
    gm_w: np.ndarray  # (N, 3) forcing held over the period
    gm_hold: np.ndarray  # (N,) s, how long a forcing draw is held
    gm_elapsed: np.ndarray  # (N,) s since the last draw

    @classmethod
    def zeros(cls, n: int) -> DisturbanceState:
        z3 = np.zeros((n, 3))
        zk = np.zeros((n, MAX_SINES, 3))
        return cls(
            G=np.zeros((n, 3, 3)), c=z3.copy(), amp=zk.copy(), omega=zk.copy(), phase=zk.copy(),
            gm_T=np.ones((n, 3)), gm_sigma_w=z3.copy(), gm_wmax=z3.copy(),
            gm_b=z3.copy(), gm_w=z3.copy(), gm_hold=np.ones(n), gm_elapsed=np.zeros(n),
        )  # fmt: skip

    @property
    def gm_active(self) -> np.ndarray:
        """(N,) bool: which vehicles have a Gauss-Markov component (and so draw numbers)."""
        return np.any(self.gm_sigma_w > 0, axis=1)

    def draws_due(self, h: np.ndarray | float) -> np.ndarray:
        """(N,) bool: the vehicles that draw a new forcing at the end of a period of length ``h``."""
        return self.gm_active & (self.gm_elapsed + h >= self.gm_hold - 1e-9)

    def advance(self, h: float, rngs: list[np.random.Generator]) -> None:
        """Move the Gauss-Markov state over one period and, when its hold time is up, draw the
        next held forcing."""
        draws = np.zeros((len(rngs), 3))
        due = self.draws_due(h)
        for i in np.flatnonzero(due):
            draws[i] = rngs[i].normal(0.0, 1.0, 3)
        for i in range(len(rngs)):
            gm_advance(i, h, self.gm_T, self.gm_sigma_w, self.gm_wmax, self.gm_b, self.gm_w,
                       self.gm_hold, self.gm_elapsed, draws[i])  # fmt: skip

    def force(self, t: np.ndarray, t_k: np.ndarray) -> np.ndarray:
        """``τ_w`` at times ``t`` (N,) for periods starting at ``t_k`` (N,), shape (N, 3)."""
        t = np.asarray(t, dtype=np.float64)
        t_k = np.asarray(t_k, dtype=np.float64)
        n = self.G.shape[0]
        if t.shape != (n,) or t_k.shape != (n,):
            # The compiled kernel does not check bounds: a longer t would read past the arrays.
            raise ValueError(f"DisturbanceState.force: t and t_k must have shape ({n},), got {t.shape} and {t_k.shape}")
        out = np.empty((n, 3))
        for i in range(t.shape[0]):
            _force_into(out[i], i, t[i], t[i] - t_k[i], self.G, self.c, self.amp, self.omega,
                        self.phase, self.gm_T, self.gm_b, self.gm_w)  # fmt: skip
        return out


@numba.njit(cache=True, fastmath=False)
def _force_into(out, i, t, s, G, c, amp, omega, phase, gm_T, gm_b, gm_w):  # noqa: PLR0913
    w0 = c[i, 0]
    w1 = c[i, 1]
    w2 = c[i, 2]
    for k in range(amp.shape[1]):
        if amp[i, k, 0] != 0.0:
            w0 += amp[i, k, 0] * math.sin(omega[i, k, 0] * t + phase[i, k, 0])
        if amp[i, k, 1] != 0.0:
            w1 += amp[i, k, 1] * math.sin(omega[i, k, 1] * t + phase[i, k, 1])
        if amp[i, k, 2] != 0.0:
            w2 += amp[i, k, 2] * math.sin(omega[i, k, 2] * t + phase[i, k, 2])
    for a in range(3):  # the Gauss-Markov part, skipped (no exp) where it is identically zero
        if gm_b[i, a] != 0.0 or gm_w[i, a] != 0.0:
            ea = math.exp(-s / gm_T[i, a])
            wa = gm_b[i, a] * ea + gm_T[i, a] * gm_w[i, a] * (1.0 - ea)
            if a == 0:
                w0 += wa
            elif a == 1:
                w1 += wa
            else:
                w2 += wa
    for a in range(3):
        out[a] = G[i, a, 0] * w0 + G[i, a, 1] * w1 + G[i, a, 2] * w2


disturbance_force = _force_into


@numba.njit(cache=True)
def gm_advance(i, h, gm_T, gm_sigma_w, gm_wmax, gm_b, gm_w, gm_hold, gm_elapsed, draw):
    """Gauss-Markov state of vehicle ``i`` over one period ``h`` (exact for the held forcing);
    when the hold time is up, the next forcing is ``clip(σ_w · draw, ±w_max)`` from standard
    normals ``draw`` (3,)."""
    for a in range(3):
        phi = math.exp(-h / gm_T[i, a])
        gm_b[i, a] = gm_b[i, a] * phi + gm_T[i, a] * gm_w[i, a] * (1.0 - phi)
    gm_elapsed[i] += h
    if gm_elapsed[i] >= gm_hold[i] - 1e-9:
        gm_elapsed[i] = 0.0
        for a in range(3):
            if gm_sigma_w[i, a] > 0.0:
                w = draw[a] * gm_sigma_w[i, a]
                gm_w[i, a] = min(max(w, -gm_wmax[i, a]), gm_wmax[i, a])


@dataclass(frozen=True)
class Disturbance:
    """Base class: a named disturbance model with an overall ``scale`` (dimensionless)."""

    scale: float = 1.0
    name: ClassVar[str] = "base"

    def __post_init__(self) -> None:
        _v.positive(type(self).__name__, "scale", self.scale, allow_zero=True)

    def fill(self, st: DisturbanceState, i: int, rng: np.random.Generator, vessel: VesselParams) -> None:
        """Write vehicle ``i``'s arrays into ``st`` (drawing random parts from ``rng``)."""
        st.G[i] = 0.0
        st.c[i] = 0.0
        st.amp[i] = 0.0
        st.omega[i] = 0.0
        st.phase[i] = 0.0
        st.gm_T[i] = 1.0
        st.gm_sigma_w[i] = 0.0
        st.gm_wmax[i] = 0.0
        st.gm_b[i] = 0.0
        st.gm_w[i] = 0.0
        st.gm_hold[i] = 1.0
        st.gm_elapsed[i] = 0.0


@dataclass(frozen=True)
class NoDisturbance(Disturbance):
    """``τ_w ≡ 0``."""

    name: ClassVar[str] = "none"


@dataclass(frozen=True)
class PaperDisturbance(Disturbance):
    """The load of §5: ``τ_w = 0.5 M [1.5 + sin t, 1.5 + cos t, 1.5 + sin t]ᵀ`` times ``scale``."""

    name: ClassVar[str] = "paper"

    def fill(self, st, i, rng, vessel):
        super().fill(st, i, rng, vessel)
        st.G[i] = 0.5 * self.scale * vessel.mass_matrix()
        st.c[i] = 1.5
        st.amp[i, 0] = 1.0
        st.omega[i, 0] = 1.0
        st.phase[i, 0] = (0.0, 0.5 * math.pi, 0.0)  # cos t = sin(t + pi/2)


@dataclass(frozen=True)
class ConstantDisturbance(Disturbance):
    """A constant body-frame load ``scale · force``."""

    force: tuple[float, float, float] = (1.0, 0.5, 0.1)  # N, N, N·m
    name: ClassVar[str] = "constant"

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "force", _v.vector("ConstantDisturbance", "force", self.force, 3))

    def fill(self, st, i, rng, vessel):
        super().fill(st, i, rng, vessel)
        st.G[i] = self.scale * np.eye(3)
        st.c[i] = self.force


@dataclass(frozen=True)
class GaussMarkovDisturbance(Disturbance):
    """A current-like first-order Gauss-Markov load, ``ḃ = -b/T + w``, plus a mean.

    The forcing ``w`` is a Gaussian draw held for ``hold`` seconds (rounded up to whole control
    periods), so the load is continuous with a bounded rate: ``|w| ≤ max_rate/2`` and
    ``|b| ≤ T max_rate/2`` give ``|ḃ| ≤ max_rate``.  ``std`` is the stationary standard deviation
    of ``b`` (the forcing's std is set from it, ``T`` and ``hold``); ``max_rate`` must leave the
    forcing at least 2.5 of its standard deviations before it clips, or construction fails.
    """

    mean: tuple[float, float, float] = (0.0, 0.0, 0.0)  # N, N, N·m
    std: tuple[float, float, float] = (0.3, 0.3, 0.1)  # N, N, N·m
    time_constant: tuple[float, float, float] = (20.0, 20.0, 20.0)  # s
    max_rate: tuple[float, float, float] = (0.4, 0.4, 0.14)  # N/s, N/s, N·m/s
    hold: float = 2.0  # s
    name: ClassVar[str] = "gauss-markov"

    def __post_init__(self) -> None:
        super().__post_init__()
        o = "GaussMarkovDisturbance"
        object.__setattr__(self, "mean", _v.vector(o, "mean", self.mean, 3))
        object.__setattr__(self, "std", _v.vector(o, "std", self.std, 3, positive_only=True, allow_zero=True))
        object.__setattr__(
            self, "time_constant", _v.vector(o, "time_constant", self.time_constant, 3, positive_only=True)
        )
        object.__setattr__(self, "max_rate", _v.vector(o, "max_rate", self.max_rate, 3, positive_only=True))
        _v.positive(o, "hold", self.hold)
        need = 2.0 * 2.5 * self.forcing_std(self.hold)
        if np.any(np.asarray(self.max_rate) < need):
            raise ValueError(
                f"{o}.max_rate {self.max_rate!r} is too small for std {self.std!r} with time_constant "
                f"{self.time_constant!r} and hold {self.hold!r}: the held forcing would clip and the "
                f"load would not reach its std; use max_rate >= {tuple(round(float(x), 4) for x in need)}"
            )

    def forcing_std(self, hold: float) -> np.ndarray:
        """Std of the held forcing that makes ``std`` the stationary std of ``b`` (exact for a
        piecewise-constant forcing: ``var b = T² σ_w² (1 - φ)/(1 + φ)``, ``φ = e^{-hold/T}``)."""
        T = np.asarray(self.time_constant)
        phi = np.exp(-hold / T)
        return np.asarray(self.std) / (T * np.sqrt((1.0 - phi) / (1.0 + phi)))

    def fill(self, st, i, rng, vessel, *, period: float = 0.02):
        super().fill(st, i, rng, vessel)
        T = np.asarray(self.time_constant)
        std = np.asarray(self.std)
        hold = period * max(1, math.ceil(self.hold / period - 1e-9))
        st.G[i] = self.scale * np.eye(3)
        st.c[i] = self.mean
        st.gm_T[i] = T
        st.gm_sigma_w[i] = self.forcing_std(hold)
        st.gm_wmax[i] = 0.5 * np.asarray(self.max_rate)
        st.gm_hold[i] = hold
        st.gm_elapsed[i] = 0.0
        st.gm_b[i] = np.clip(rng.normal(0.0, 1.0, 3) * std, -T * st.gm_wmax[i], T * st.gm_wmax[i])
        st.gm_w[i] = np.clip(rng.normal(0.0, 1.0, 3) * st.gm_sigma_w[i], -st.gm_wmax[i], st.gm_wmax[i])


@dataclass(frozen=True)
class WaveDisturbance(Disturbance):
    """A wave-like load: ``n_components`` sinusoids per axis with random phases.

    Frequencies are spread evenly over ``omega_range`` with a random jitter of up to half a bin;
    each axis has RMS ``rms`` (amplitudes ``rms sqrt(2/K)``), on top of a mean drift ``mean``.
    """

    rms: tuple[float, float, float] = (0.5, 0.5, 0.2)  # N, N, N·m
    mean: tuple[float, float, float] = (0.0, 0.0, 0.0)  # N, N, N·m
    omega_range: tuple[float, float] = (0.5, 1.5)  # rad/s
    n_components: int = 6
    name: ClassVar[str] = "wave"

    def __post_init__(self) -> None:
        super().__post_init__()
        o = "WaveDisturbance"
        object.__setattr__(self, "rms", _v.vector(o, "rms", self.rms, 3, positive_only=True, allow_zero=True))
        object.__setattr__(self, "mean", _v.vector(o, "mean", self.mean, 3))
        lo, hi = _v.vector(o, "omega_range", self.omega_range, 2, positive_only=True)
        if hi < lo:
            raise ValueError(f"{o}.omega_range must be increasing, got {self.omega_range!r}")
        object.__setattr__(self, "omega_range", (lo, hi))
        k = self.n_components
        if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= MAX_SINES:
            raise ValueError(f"{o}.n_components must be an int in [1, {MAX_SINES}], got {self.n_components!r}")

    def fill(self, st, i, rng, vessel):
        super().fill(st, i, rng, vessel)
        k = self.n_components
        lo, hi = self.omega_range
        width = (hi - lo) / k
        centres = lo + width * (np.arange(k) + 0.5)
        st.G[i] = self.scale * np.eye(3)
        st.c[i] = self.mean
        st.omega[i, :k] = centres[:, None] + width * rng.uniform(-0.5, 0.5, (k, 3))
        st.phase[i, :k] = rng.uniform(0.0, 2.0 * math.pi, (k, 3))
        st.amp[i, :k] = np.asarray(self.rms)[None, :] * math.sqrt(2.0 / k)


DISTURBANCES: dict[str, type[Disturbance]] = {
    cls.name: cls
    for cls in (NoDisturbance, PaperDisturbance, ConstantDisturbance, GaussMarkovDisturbance, WaveDisturbance)
}


def fill_state(
    dist: Disturbance,
    st: DisturbanceState,
    i: int,
    rng: np.random.Generator,
    vessel: VesselParams,
    period: float,
) -> None:
    """Fill vehicle ``i`` of ``st`` from ``dist`` (the period sets the Gauss-Markov discretisation)."""
    if isinstance(dist, GaussMarkovDisturbance):
        dist.fill(st, i, rng, vessel, period=period)
    else:
        dist.fill(st, i, rng, vessel)

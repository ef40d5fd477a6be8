"""Environmental disturbances ``τ_w(t)`` acting on the body axes (surge N, sway N, yaw N·m).

Every model is continuous in time and is evaluated inside every RK4 stage by the compiled
plant kernel.  All of them reduce to one parametric form::

    τ_w(t) = G [ c + Σ_k a_k ∘ sin(ω_k t + φ_k) + b(t) ]

with ``G`` a 3x3 gain (``0.5 M`` for the paper's load of §5), ``c`` a bias, a sum of at most
``MAX_SINES`` sinusoids per axis, and ``b`` a first-order Gauss-Markov state.  Over one control
period ``[t_k, t_k + h]`` the Gauss-Markov forcing ``w_k`` is held, so the state is known in
closed form, ``b(t_k + s) = b_k e^{-s/T} + T w_k (1 - e^{-s/T})``, continuous in time, with rate
``|ḃ| ≤ |b|/T + |w| ≤ 2 w_max`` when ``|b_k| ≤ T w_max`` and ``|w_k| ≤ w_max`` (the rate bound).
Random draws (phases, the Gauss-Markov forcing) come only from the generator passed in, which
the env takes from its ``np_random``.

The plant evaluates the form per *kind* (:func:`disturbance_kinds`, read from the arrays): no
load, a constant, one sinusoid per axis (the paper's load), Gauss-Markov plus a mean, sinusoids
in the slots in use, or all of it.  Each kind leaves out only terms that are identically zero
and keeps the others in the same order, so its values are those of the general form
(:func:`disturbance_force`), bit for bit (tested); a vehicle's terms are read once per period
into a tuple, so the stages run from registers.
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
    "DK_NONE",
    "DK_CONSTANT",
    "DK_SINE1",
    "DK_GAUSS_MARKOV",
    "DK_WAVE",
    "DK_GENERAL",
    "disturbance_kinds",
    "disturbance_at",
    "disturbance_params",
    "wave_params",
    "disturbance_value",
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
        for j in range(len(rngs)):
            gm_advance(j, h, self.gm_T, self.gm_sigma_w, self.gm_wmax, self.gm_b, self.gm_w,
                       self.gm_hold, self.gm_elapsed, draws[j])  # fmt: skip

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
def _force_into(out, i, t, s, G, c, amp, omega, phase, gm_T, gm_b, gm_w):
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

# -- the same form, specialised per kind -------------------------------------------------------
#: Kinds of the parametric form, read off its arrays (:func:`disturbance_kinds`): no load; a
#: constant load (no sinusoid, no Gauss-Markov state); one sinusoid per axis, in slot 0, with
#: axes 1 and 3 in phase (the paper's load of §5); Gauss-Markov plus a mean, no sinusoid; sinusoids
#: in the first ``n`` slots, no Gauss-Markov state; and the general form.
DK_NONE, DK_CONSTANT, DK_SINE1, DK_GAUSS_MARKOV, DK_WAVE, DK_GENERAL = 0, 1, 2, 3, 4, 5


def disturbance_kinds(st: DisturbanceState, rows: slice | np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(kind, slots)``, each (N,) int64 (or for ``rows``): which specialisation of the form evaluates vehicle
    ``i`` exactly as :func:`disturbance_force` does, and how many sinusoid slots are in use.

    The kind is read from the arrays (not from the model's class), so whatever filled them, the
    specialised evaluation is the general one with terms that are identically zero left out.
    A Gauss-Markov component counts as present when its forcing std or its state is non-zero
    (its state can only become non-zero through a draw, which needs a non-zero std).
    """
    r = slice(None) if rows is None else rows
    amp, omega, phase = st.amp[r], st.omega[r], st.phase[r]
    n = amp.shape[0]
    any_slot = (amp != 0.0).any(axis=2)  # (n, K)
    slots = np.where(any_slot.any(axis=1), MAX_SINES - np.argmax(any_slot[:, ::-1], axis=1), 0).astype(np.int64)
    gm = (st.gm_sigma_w[r] > 0).any(axis=1) | (st.gm_b[r] != 0).any(axis=1) | (st.gm_w[r] != 0).any(axis=1)
    g_zero = ~(st.G[r] != 0).any(axis=(1, 2))
    in_phase = (omega[:, 0, 2] == omega[:, 0, 0]) & (phase[:, 0, 2] == phase[:, 0, 0])
    kind = np.full(n, DK_GENERAL, dtype=np.int64)
    kind[~gm & (slots > 0)] = DK_WAVE
    kind[~gm & (slots == 1) & in_phase] = DK_SINE1
    kind[gm & (slots == 0)] = DK_GAUSS_MARKOV
    kind[~gm & (slots == 0)] = DK_CONSTANT
    kind[g_zero] = DK_NONE  # G = 0 zeroes the whole load, whatever the rest holds
    return kind, slots


@numba.njit(cache=True, inline="always")
def disturbance_params(i, G, c, amp, omega, phase, gm_T, gm_b, gm_w):
    """Vehicle ``i``'s gain, bias, sinusoid slot 0 and Gauss-Markov terms as one tuple (30 floats:
    ``G`` row-major, ``c``, ``a_0, ω_0, φ_0``, ``T, b, w``), read once per period so the stages
    evaluate ``τ_w`` from registers."""
    return (
        G[i, 0, 0], G[i, 0, 1], G[i, 0, 2], G[i, 1, 0], G[i, 1, 1], G[i, 1, 2], G[i, 2, 0], G[i, 2, 1], G[i, 2, 2],
        c[i, 0], c[i, 1], c[i, 2], amp[i, 0, 0], amp[i, 0, 1], amp[i, 0, 2],
        omega[i, 0, 0], omega[i, 0, 1], omega[i, 0, 2], phase[i, 0, 0], phase[i, 0, 1], phase[i, 0, 2],
        gm_T[i, 0], gm_T[i, 1], gm_T[i, 2], gm_b[i, 0], gm_b[i, 1], gm_b[i, 2], gm_w[i, 0], gm_w[i, 1], gm_w[i, 2],
    )  # fmt: skip


_NO_WAVES = (0.0,) * (9 * MAX_SINES)


@numba.njit(cache=True, inline="always")
def wave_params(kind, i, amp, omega, phase):
    """Vehicle ``i``'s sinusoid slots as one tuple (slot ``k`` at ``9k``: ``a, ω, φ`` per axis),
    read only for the kinds that loop over slots (zeros otherwise)."""
    if kind != DK_WAVE and kind != DK_GENERAL:
        return _NO_WAVES
    return (
        amp[i, 0, 0], amp[i, 0, 1], amp[i, 0, 2], omega[i, 0, 0], omega[i, 0, 1], omega[i, 0, 2],
        phase[i, 0, 0], phase[i, 0, 1], phase[i, 0, 2],
        amp[i, 1, 0], amp[i, 1, 1], amp[i, 1, 2], omega[i, 1, 0], omega[i, 1, 1], omega[i, 1, 2],
        phase[i, 1, 0], phase[i, 1, 1], phase[i, 1, 2],
        amp[i, 2, 0], amp[i, 2, 1], amp[i, 2, 2], omega[i, 2, 0], omega[i, 2, 1], omega[i, 2, 2],
        phase[i, 2, 0], phase[i, 2, 1], phase[i, 2, 2],
        amp[i, 3, 0], amp[i, 3, 1], amp[i, 3, 2], omega[i, 3, 0], omega[i, 3, 1], omega[i, 3, 2],
        phase[i, 3, 0], phase[i, 3, 1], phase[i, 3, 2],
        amp[i, 4, 0], amp[i, 4, 1], amp[i, 4, 2], omega[i, 4, 0], omega[i, 4, 1], omega[i, 4, 2],
        phase[i, 4, 0], phase[i, 4, 1], phase[i, 4, 2],
        amp[i, 5, 0], amp[i, 5, 1], amp[i, 5, 2], omega[i, 5, 0], omega[i, 5, 1], omega[i, 5, 2],
        phase[i, 5, 0], phase[i, 5, 1], phase[i, 5, 2],
        amp[i, 6, 0], amp[i, 6, 1], amp[i, 6, 2], omega[i, 6, 0], omega[i, 6, 1], omega[i, 6, 2],
        phase[i, 6, 0], phase[i, 6, 1], phase[i, 6, 2],
        amp[i, 7, 0], amp[i, 7, 1], amp[i, 7, 2], omega[i, 7, 0], omega[i, 7, 1], omega[i, 7, 2],
        phase[i, 7, 0], phase[i, 7, 1], phase[i, 7, 2],
    )  # fmt: skip


# Not inlined: the slot loop indexes the tuple by a run-time number, which compiles to a switch
# over all its elements at every read; compiled once here, not in every RK4 stage of every kernel.
@numba.njit(cache=True)
def _wave_sum(slots, wv, t, w0, w1, w2):
    """``(w0, w1, w2)`` plus the sinusoids at time ``t`` of the first ``slots`` slots of ``wv``
    (:func:`wave_params`), added to each axis in slot order."""
    for k in range(slots):
        b = 9 * k
        if wv[b] != 0.0:
            w0 += wv[b] * math.sin(wv[b + 3] * t + wv[b + 6])
        if wv[b + 1] != 0.0:
            w1 += wv[b + 1] * math.sin(wv[b + 4] * t + wv[b + 7])
        if wv[b + 2] != 0.0:
            w2 += wv[b + 2] * math.sin(wv[b + 5] * t + wv[b + 8])
    return w0, w1, w2


@numba.njit(cache=True, inline="always")
def disturbance_value(kind, slots, p, wv, t, s):
    """``τ_w`` at time ``t``, ``s`` into the period, as a tuple (3 floats), from the tuples of
    :func:`disturbance_params` and :func:`wave_params`.

    The terms each kind leaves out are identically zero, and the terms it keeps are evaluated in
    the same order as in :func:`disturbance_force`, so the values are the same.
    """
    if kind == DK_NONE:
        return 0.0, 0.0, 0.0
    w0 = p[9]
    w1 = p[10]
    w2 = p[11]
    if kind == DK_SINE1:
        # The paper's load: axes 1 and 3 share one argument, so one sine serves both.
        s02 = math.sin(p[15] * t + p[18])
        if p[12] != 0.0:
            w0 += p[12] * s02
        if p[13] != 0.0:
            w1 += p[13] * math.sin(p[16] * t + p[19])
        if p[14] != 0.0:
            w2 += p[14] * s02
    elif kind == DK_WAVE or kind == DK_GENERAL:
        w0, w1, w2 = _wave_sum(slots, wv, t, w0, w1, w2)
    if kind == DK_GAUSS_MARKOV or kind == DK_GENERAL:
        if p[24] != 0.0 or p[27] != 0.0:
            e0 = math.exp(-s / p[21])
            w0 += p[24] * e0 + p[21] * p[27] * (1.0 - e0)
        if p[25] != 0.0 or p[28] != 0.0:
            e1 = math.exp(-s / p[22])
            w1 += p[25] * e1 + p[22] * p[28] * (1.0 - e1)
        if p[26] != 0.0 or p[29] != 0.0:
            e2 = math.exp(-s / p[23])
            w2 += p[26] * e2 + p[23] * p[29] * (1.0 - e2)
    return (
        p[0] * w0 + p[1] * w1 + p[2] * w2,
        p[3] * w0 + p[4] * w1 + p[5] * w2,
        p[6] * w0 + p[7] * w1 + p[8] * w2,
    )


@numba.njit(cache=True)
def disturbance_at(kind, slots, i, t, s, G, c, amp, omega, phase, gm_T, gm_b, gm_w):
    """:func:`disturbance_value` for vehicle ``i`` of the arrays (the per-kind form, checked
    against :func:`disturbance_force` by the tests)."""
    p = disturbance_params(i, G, c, amp, omega, phase, gm_T, gm_b, gm_w)
    return disturbance_value(kind, slots, p, wave_params(kind, i, amp, omega, phase), t, s)


@numba.njit(cache=True)
def gm_advance(i, h, gm_T, gm_sigma_w, gm_wmax, gm_b, gm_w, gm_hold, gm_elapsed, draw):
    """Gauss-Markov state of vehicle ``i`` over one period ``h`` (exact for the held forcing);
    when the hold time is up, the next forcing is ``clip(σ_w · draw, ±w_max)`` from standard
    normals ``draw`` (3,)."""
    for a in range(3):
        if gm_b[i, a] != 0.0 or gm_w[i, a] != 0.0:  # a zero state with zero forcing stays zero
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

"""Reference trajectories ``η_d(t) = [x_d, y_d, ψ_d]`` with analytic first and second derivatives.

Assumption 2 of the paper asks for ``η_d, η̇_d, η̈_d``; every reference here returns all three in
closed form (tests compare them with finite differences).  Evaluation is batched: ``t`` has
shape ``(N,)`` and each returned array ``(N, 3)``.  Headings are continuous (never wrapped), as
the error ``e_3 = ψ - ψ_d`` of (2) is.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np

from usv_gym import _validate as _v

__all__ = [
    "ReferenceValues",
    "Reference",
    "PaperLineEllipse",
    "StraightLine",
    "Circle",
    "FigureEight",
    "FixedPoint",
    "UserReference",
    "REFERENCES",
]


class ReferenceValues(NamedTuple):
    """``η_d``, ``η̇_d``, ``η̈_d``, each ``(N, 3)`` (m, m, rad and their time derivatives)."""

    eta: np.ndarray
    deta: np.ndarray
    ddeta: np.ndarray


class Reference:
    """Base class; subclasses implement :meth:`evaluate`."""

    name: ClassVar[str] = "base"

    def evaluate(self, t: np.ndarray) -> ReferenceValues:  # pragma: no cover - abstract
        raise NotImplementedError


def _zeros(t: np.ndarray) -> np.ndarray:
    return np.zeros((t.shape[0], 3))


@dataclass(frozen=True)
class PaperLineEllipse(Reference):
    """The reference of §5: ``x_d = V t, y_d = ψ_d = 0`` for ``t ≤ t_c``; afterwards the ellipse
    ``x_d = V t_c + a sin(ω s)``, ``y_d = b - b cos(ω s)``, ``ψ_d = ω s`` with ``s = t - t_c``.

    With the paper's numbers (``V = 3, a = 30, b = 20, ω = 0.1``) position and velocity are
    continuous at ``t_c`` but ``ψ̇_d`` and ``ÿ_d`` step there (ERRATA).
    """

    t_c: float = 10.0  # s
    speed: float = 3.0  # m/s
    a: float = 30.0  # m
    b: float = 20.0  # m
    omega: float = 0.1  # rad/s
    name: ClassVar[str] = "paper"

    def __post_init__(self) -> None:
        _v.positive("PaperLineEllipse", "t_c", self.t_c, allow_zero=True)
        for n in ("speed", "a", "b", "omega"):
            _v.finite("PaperLineEllipse", n, getattr(self, n))

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        eta, de, dde = _zeros(t), _zeros(t), _zeros(t)
        line = t <= self.t_c
        s = np.where(line, 0.0, t - self.t_c)
        w = self.omega
        sn, cs = np.sin(w * s), np.cos(w * s)
        eta[:, 0] = np.where(line, self.speed * t, self.speed * self.t_c + self.a * sn)
        eta[:, 1] = np.where(line, 0.0, self.b - self.b * cs)
        eta[:, 2] = np.where(line, 0.0, w * s)
        de[:, 0] = np.where(line, self.speed, self.a * w * cs)
        de[:, 1] = np.where(line, 0.0, self.b * w * sn)
        de[:, 2] = np.where(line, 0.0, w)
        dde[:, 0] = np.where(line, 0.0, -self.a * w * w * sn)
        dde[:, 1] = np.where(line, 0.0, self.b * w * w * cs)
        return ReferenceValues(eta, de, dde)


@dataclass(frozen=True)
class StraightLine(Reference):
    """``(x_d, y_d) = origin + V t (cos θ, sin θ)``, ``ψ_d = θ``: a feasible path."""

    origin: tuple[float, float] = (0.0, 0.0)  # m
    speed: float = 0.5  # m/s
    heading: float = 0.0  # rad
    name: ClassVar[str] = "line"

    def __post_init__(self) -> None:
        object.__setattr__(self, "origin", _v.vector("StraightLine", "origin", self.origin, 2))
        _v.finite("StraightLine", "speed", self.speed)
        _v.finite("StraightLine", "heading", self.heading)

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        eta, de = _zeros(t), _zeros(t)
        c, s = math.cos(self.heading), math.sin(self.heading)
        eta[:, 0] = self.origin[0] + self.speed * c * t
        eta[:, 1] = self.origin[1] + self.speed * s * t
        eta[:, 2] = self.heading
        de[:, 0] = self.speed * c
        de[:, 1] = self.speed * s
        return ReferenceValues(eta, de, _zeros(t))


@dataclass(frozen=True)
class Circle(Reference):
    """A circle of ``radius`` started at ``origin`` with heading 0, angular rate ``omega``
    (positive: counter-clockwise); ``ψ_d = ω t`` is the tangent heading."""

    origin: tuple[float, float] = (0.0, 0.0)  # m
    radius: float = 5.0  # m
    omega: float = 0.08  # rad/s
    name: ClassVar[str] = "circle"

    def __post_init__(self) -> None:
        object.__setattr__(self, "origin", _v.vector("Circle", "origin", self.origin, 2))
        _v.positive("Circle", "radius", self.radius)
        _v.finite("Circle", "omega", self.omega)

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        eta, de, dde = _zeros(t), _zeros(t), _zeros(t)
        R, w = self.radius, self.omega
        sgn = 1.0 if w >= 0 else -1.0
        sn, cs = np.sin(w * t), np.cos(w * t)
        # Start at origin heading +x; turn left (w > 0) or right (w < 0).
        eta[:, 0] = self.origin[0] + sgn * R * sn
        eta[:, 1] = self.origin[1] + sgn * R * (1.0 - cs)
        eta[:, 2] = w * t
        de[:, 0] = sgn * R * w * cs
        de[:, 1] = sgn * R * w * sn
        de[:, 2] = w
        dde[:, 0] = -sgn * R * w * w * sn
        dde[:, 1] = sgn * R * w * w * cs
        return ReferenceValues(eta, de, dde)


@dataclass(frozen=True)
class FigureEight(Reference):
    """The lemniscate of Gerono ``x_d = a sin(ωt)``, ``y_d = (a/2) sin(2ωt)`` (shifted by
    ``origin``), with ``ψ_d`` the continuous tangent heading, in ``[-5π/4, π/4]``."""

    origin: tuple[float, float] = (0.0, 0.0)  # m
    a: float = 6.0  # m
    omega: float = 0.05  # rad/s
    name: ClassVar[str] = "figure-eight"

    def __post_init__(self) -> None:
        object.__setattr__(self, "origin", _v.vector("FigureEight", "origin", self.origin, 2))
        _v.positive("FigureEight", "a", self.a)
        _v.positive("FigureEight", "omega", self.omega)

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        a, w = self.a, self.omega
        s1, c1 = np.sin(w * t), np.cos(w * t)
        s2, c2 = np.sin(2 * w * t), np.cos(2 * w * t)
        x, y = a * s1, 0.5 * a * s2
        xd, yd = a * w * c1, a * w * c2
        xdd, ydd = -a * w * w * s1, -2 * a * w * w * s2
        xddd, yddd = -a * w**3 * c1, -4 * a * w**3 * c2
        # The heading sweeps [-5π/4, π/4]; measuring it from -π/2 keeps it off the branch cut.
        psi = -0.5 * math.pi + np.angle(np.exp(1j * (np.arctan2(yd, xd) + 0.5 * math.pi)))
        den = xd * xd + yd * yd
        num = xd * ydd - yd * xdd
        dpsi = num / den
        ddpsi = ((xd * yddd - yd * xddd) * den - num * 2.0 * (xd * xdd + yd * ydd)) / den**2
        eta = np.stack([self.origin[0] + x, self.origin[1] + y, psi], axis=1)
        return ReferenceValues(eta, np.stack([xd, yd, dpsi], 1), np.stack([xdd, ydd, ddpsi], 1))


@dataclass(frozen=True)
class FixedPoint(Reference):
    """Station keeping at ``(x, y)`` with a fixed heading ``psi``: the infeasible case of the
    paper's introduction when the heading is not aligned with the current."""

    x: float = 0.0  # m
    y: float = 0.0  # m
    psi: float = 0.0  # rad
    name: ClassVar[str] = "fixed-point"

    def __post_init__(self) -> None:
        for n in ("x", "y", "psi"):
            _v.finite("FixedPoint", n, getattr(self, n))

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        eta = _zeros(t)
        eta[:] = (self.x, self.y, self.psi)
        return ReferenceValues(eta, _zeros(t), _zeros(t))


@dataclass(frozen=True)
class UserReference(Reference):
    """A user-supplied reference: ``fn(t)`` with ``t`` of shape ``(N,)`` returns
    ``(η_d, η̇_d, η̈_d)``, each ``(N, 3)``. Checked at construction for shape and finiteness.

    For pickling (vector envs, checkpoints) ``fn`` must be a module-level function.
    """

    fn: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]] = None  # type: ignore[assignment]
    name: ClassVar[str] = "user"

    def __post_init__(self) -> None:
        if not callable(self.fn):
            raise ValueError(f"UserReference.fn must be callable, got {self.fn!r}")
        self.evaluate(np.array([0.0, 1.0]))

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        out = self.fn(t)
        if not isinstance(out, tuple) or len(out) != 3:
            raise ValueError(f"UserReference.fn must return (eta_d, deta_d, ddeta_d), got {type(out)!r}")
        arrs = []
        for name, a in zip(("eta_d", "deta_d", "ddeta_d"), out, strict=True):
            a = np.asarray(a, dtype=float)
            if a.shape != (t.shape[0], 3):
                raise ValueError(f"UserReference.fn: {name} must have shape {(t.shape[0], 3)}, got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"UserReference.fn: {name} is not finite at t={t!r}")
            arrs.append(a)
        return ReferenceValues(*arrs)


REFERENCES: dict[str, type[Reference]] = {
    c.name: c for c in (PaperLineEllipse, StraightLine, Circle, FigureEight, FixedPoint)
}

"""Reference trajectories ``η_d(t) = [x_d, y_d, ψ_d]`` with analytic first and second derivatives.

Assumption 2 of the paper asks for ``η_d, η̇_d, η̈_d``; every reference here returns all three in
closed form (tests compare them with finite differences).  Evaluation is batched: ``t`` has
shape ``(N,)`` and each returned array ``(N, 3)``.  Headings are continuous (never wrapped), as
the error ``e_3 = ψ - ψ_d`` of (2) is.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np

from usv_gym import _validate as _v
from usv_gym import kernels as K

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
    """Base class. Built-in references are evaluated by the compiled kernel
    :func:`usv_gym.kernels.ref_eval` from ``(kind, params())``; a user reference overrides
    :meth:`evaluate` and has ``kind = -1``."""

    name: ClassVar[str] = "base"
    kind: ClassVar[int] = K.REF_USER

    def params(self) -> np.ndarray:
        """The parameter vector of the kernel, shape (8,)."""
        raise NotImplementedError  # pragma: no cover

    def evaluate(self, t: np.ndarray) -> ReferenceValues:
        t = np.ascontiguousarray(t, dtype=float).reshape(-1)
        n = t.shape[0]
        out = np.empty((n, 9))
        K.ref_eval_batch(np.full(n, self.kind, dtype=np.int64), np.tile(self.params(), (n, 1)), t, out)
        return ReferenceValues(out[:, 0:3], out[:, 3:6], out[:, 6:9])


def _pad(*values: float) -> np.ndarray:
    out = np.zeros(K.N_REF_PARAMS)
    out[: len(values)] = values
    return out


@dataclass(frozen=True)
class PaperLineEllipse(Reference):
    """The reference of §5: ``x_d = V t, y_d = ψ_d = 0`` for ``t ≤ t_c``; afterwards the ellipse
    ``x_d = V t_c + a sin(ω s)``, ``y_d = b - b cos(ω s)``, ``ψ_d = ω s`` with ``s = t - t_c``.

    With the paper's numbers (``V = 3, a = 30, b = 20, ω = 0.1``) position and velocity are
    continuous at ``t_c`` but ``ψ̇_d`` and ``ÿ_d`` step there (docs/paper-notes.md).
    """

    t_c: float = 10.0  # s
    speed: float = 3.0  # m/s
    a: float = 30.0  # m
    b: float = 20.0  # m
    omega: float = 0.1  # rad/s
    name: ClassVar[str] = "paper"
    kind: ClassVar[int] = K.REF_PAPER

    def __post_init__(self) -> None:
        _v.positive("PaperLineEllipse", "t_c", self.t_c, allow_zero=True)
        for n in ("speed", "a", "b", "omega"):
            _v.finite("PaperLineEllipse", n, getattr(self, n))

    def params(self) -> np.ndarray:
        return _pad(self.t_c, self.speed, self.a, self.b, self.omega)


@dataclass(frozen=True)
class StraightLine(Reference):
    """``(x_d, y_d) = origin + V t (cos θ, sin θ)``, ``ψ_d = θ``: a feasible path."""

    origin: tuple[float, float] = (0.0, 0.0)  # m
    speed: float = 0.5  # m/s
    heading: float = 0.0  # rad
    name: ClassVar[str] = "line"
    kind: ClassVar[int] = K.REF_LINE

    def __post_init__(self) -> None:
        object.__setattr__(self, "origin", _v.vector("StraightLine", "origin", self.origin, 2))
        _v.finite("StraightLine", "speed", self.speed)
        _v.finite("StraightLine", "heading", self.heading)

    def params(self) -> np.ndarray:
        return _pad(self.origin[0], self.origin[1], self.speed, self.heading)


@dataclass(frozen=True)
class Circle(Reference):
    """A circle of ``radius`` started at ``origin`` with heading 0, angular rate ``omega``
    (positive: counter-clockwise); ``ψ_d = ω t`` is the tangent heading."""

    origin: tuple[float, float] = (0.0, 0.0)  # m
    radius: float = 5.0  # m
    omega: float = 0.08  # rad/s
    name: ClassVar[str] = "circle"
    kind: ClassVar[int] = K.REF_CIRCLE

    def __post_init__(self) -> None:
        object.__setattr__(self, "origin", _v.vector("Circle", "origin", self.origin, 2))
        _v.positive("Circle", "radius", self.radius)
        _v.finite("Circle", "omega", self.omega)

    def params(self) -> np.ndarray:
        return _pad(self.origin[0], self.origin[1], self.radius, self.omega)


@dataclass(frozen=True)
class FigureEight(Reference):
    """The lemniscate of Gerono ``x_d = a sin(ωt)``, ``y_d = (a/2) sin(2ωt)`` (shifted by
    ``origin``), with ``ψ_d`` the continuous tangent heading, in ``[-5π/4, π/4]``."""

    origin: tuple[float, float] = (0.0, 0.0)  # m
    a: float = 6.0  # m
    omega: float = 0.05  # rad/s
    name: ClassVar[str] = "figure-eight"
    kind: ClassVar[int] = K.REF_EIGHT

    def __post_init__(self) -> None:
        object.__setattr__(self, "origin", _v.vector("FigureEight", "origin", self.origin, 2))
        _v.positive("FigureEight", "a", self.a)
        _v.positive("FigureEight", "omega", self.omega)

    def params(self) -> np.ndarray:
        return _pad(self.origin[0], self.origin[1], self.a, self.omega)


@dataclass(frozen=True)
class FixedPoint(Reference):
    """Station keeping at ``(x, y)`` with a fixed heading ``psi``: the infeasible case of the
    paper's introduction when the heading is not aligned with the current."""

    x: float = 0.0  # m
    y: float = 0.0  # m
    psi: float = 0.0  # rad
    name: ClassVar[str] = "fixed-point"
    kind: ClassVar[int] = K.REF_FIXED

    def __post_init__(self) -> None:
        for n in ("x", "y", "psi"):
            _v.finite("FixedPoint", n, getattr(self, n))

    def params(self) -> np.ndarray:
        return _pad(self.x, self.y, self.psi)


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

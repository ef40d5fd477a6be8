"""Scenarios: named, frozen bundles of vessel, reference, bounds, disturbance, sensors,
actuators, initial state and horizon; and random scenario draws for training.

A scenario is plain data.  ``get_scenario(name, **overrides)`` returns a named one with any field
replaced; every field is validated at construction, including Assumption 2 (the bounds enclose
the initial error).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from usv_gym import _validate as _v
from usv_gym.bounds import PAPER_BOUNDS, PerformanceBounds
from usv_gym.disturbances import (
    ConstantDisturbance,
    Disturbance,
    GaussMarkovDisturbance,
    NoDisturbance,
    PaperDisturbance,
    WaveDisturbance,
)
from usv_gym.params import PAPER_TABLE1, VesselParams
from usv_gym.references import (
    Circle,
    FigureEight,
    FixedPoint,
    PaperLineEllipse,
    Reference,
    StraightLine,
)

__all__ = [
    "SensorNoise",
    "Actuator",
    "Scenario",
    "SCENARIOS",
    "get_scenario",
    "ScenarioSampler",
    "PAPER_ACTION_SCALE",
    "STRESS_KINDS",
    "stressed",
]

#: Action scale of the paper scenario (N, N·m): wide enough that the paper's controllers, which ask
#: for several hundred N and N·m during the transient, are never clipped (checked in the tests).
PAPER_ACTION_SCALE = (2000.0, 2000.0)


@dataclass(frozen=True)
class SensorNoise:
    """Additive Gaussian noise on the measured ``η`` (m, m, rad) and ``ν`` (m/s, m/s, rad/s)."""

    eta_std: tuple[float, float, float] = (0.0, 0.0, 0.0)
    nu_std: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for n in ("eta_std", "nu_std"):
            object.__setattr__(
                self, n, _v.vector("SensorNoise", n, getattr(self, n), 3, positive_only=True, allow_zero=True)
            )

    @property
    def enabled(self) -> bool:
        return any(self.eta_std) or any(self.nu_std)


@dataclass(frozen=True)
class Actuator:
    """Maps the normalised action ``a ∈ [-1, 1]²`` to ``τ = sat(a ∘ scale)``.

    ``scale`` (N, N·m) is the force and moment at ``a = ±1``; ``limit`` (N, N·m), if given, is the
    physical saturation ``|τ_u| ≤ limit_u, |τ_r| ≤ limit_r`` (it may be tighter than ``scale``).
    """

    scale: tuple[float, float] = PAPER_ACTION_SCALE
    limit: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "scale", _v.vector("Actuator", "scale", self.scale, 2, positive_only=True))
        if self.limit is not None:
            object.__setattr__(self, "limit", _v.vector("Actuator", "limit", self.limit, 2, positive_only=True))

    def apply(self, action: np.ndarray) -> np.ndarray:
        """``τ`` (N, 2) for normalised actions (N, 2) already inside ``[-1, 1]``."""
        tau = action * np.asarray(self.scale)
        if self.limit is not None:
            lim = np.asarray(self.limit)
            tau = np.clip(tau, -lim, lim)
        return tau

    @property
    def cap(self) -> tuple[float, float]:
        """What this actuator can produce, ``|τ_u|, |τ_r|`` (N, N·m): ``scale``, then ``limit``."""
        if self.limit is None:
            return self.scale
        return (min(self.scale[0], self.limit[0]), min(self.scale[1], self.limit[1]))

    def saturate(self, tau: np.ndarray) -> np.ndarray:
        """Clip physical ``τ`` to what this actuator can produce (:attr:`cap`)."""
        cap = np.asarray(self.cap)
        return np.clip(tau, -cap, cap)


@dataclass(frozen=True)
class Scenario:
    """Everything that defines an episode except the seed.

    ``vessel`` is the true plant; ``nominal`` the model the reference controllers believe
    (``None``: the true one).  ``dt`` is the control period (s), integrated with ``substeps``
    RK4 steps; ``horizon`` (s) is the episode length (``round(horizon / dt)`` steps).
    """

    name: str = "custom"
    vessel: VesselParams = PAPER_TABLE1
    nominal: VesselParams | None = None
    reference: Reference = field(default_factory=PaperLineEllipse)
    bounds: PerformanceBounds = PAPER_BOUNDS
    disturbance: Disturbance = field(default_factory=PaperDisturbance)
    noise: SensorNoise = field(default_factory=SensorNoise)
    actuator: Actuator = field(default_factory=Actuator)
    eta0: tuple[float, float, float] = (0.0, 3.0, -2.0)  # m, m, rad
    nu0: tuple[float, float, float] = (0.5, 2.0, -0.5)  # m/s, m/s, rad/s
    horizon: float = 80.0  # s
    dt: float = 0.02  # s
    substeps: int = 4

    def __post_init__(self) -> None:
        o = "Scenario"
        checks = (
            ("vessel", VesselParams), ("reference", Reference), ("bounds", PerformanceBounds),
            ("disturbance", Disturbance), ("noise", SensorNoise), ("actuator", Actuator),
        )  # fmt: skip
        for n, typ in checks:
            if not isinstance(getattr(self, n), typ):
                raise ValueError(f"{o}.{n} must be a {typ.__name__}, got {getattr(self, n)!r}")
        if self.nominal is not None and not isinstance(self.nominal, VesselParams):
            raise ValueError(f"{o}.nominal must be a VesselParams or None, got {self.nominal!r}")
        object.__setattr__(self, "eta0", _v.vector(o, "eta0", self.eta0, 3))
        object.__setattr__(self, "nu0", _v.vector(o, "nu0", self.nu0, 3))
        _v.positive(o, "horizon", self.horizon)
        _v.positive(o, "dt", self.dt)
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, int) or self.substeps < 1:
            raise ValueError(f"{o}.substeps must be an int >= 1, got {self.substeps!r}")
        if self.horizon < self.dt:
            raise ValueError(f"{o}.horizon ({self.horizon!r}) must be at least one period dt ({self.dt!r})")
        ref0 = self.reference.evaluate(np.zeros(1)).eta[0]
        self.bounds.check_encloses(np.asarray(self.eta0) - ref0, owner=f"Scenario {self.name!r}")

    @property
    def controller_model(self) -> VesselParams:
        """The vessel model a reference controller designs with."""
        return self.vessel if self.nominal is None else self.nominal

    @property
    def horizon_steps(self) -> int:
        return int(round(self.horizon / self.dt))

    def replace(self, **changes: Any) -> Scenario:
        """A validated copy with ``changes`` (unknown field names raise ``ValueError``)."""
        names = {f.name for f in dataclasses.fields(self)}
        unknown = set(changes) - names
        if unknown:
            raise ValueError(f"Scenario has no field(s) {sorted(unknown)}; fields are {sorted(names)}")
        return dataclasses.replace(self, **changes)


def _paper() -> Scenario:
    return Scenario(name="paper")


def _lab() -> Scenario:
    # The real 1:70 model ship: a tenth of the paper's lengths at the same time scale (speeds of
    # 0.2-0.3 m/s), the actuator limits of CyberShip II control designs (2 N, 1.5 N·m), a slow
    # Gauss-Markov current, and position bounds a lab basin can hold (1 m shrinking to 0.1 m);
    # the heading bounds are the paper's, since its reference heading is not the path tangent.
    return Scenario(
        name="cybership-lab",
        reference=PaperLineEllipse(t_c=10.0, speed=0.3, a=3.0, b=2.0, omega=0.1),
        bounds=PerformanceBounds(
            up0=(1.0, 1.0, 3.0),
            up_inf=(0.1, 0.1, 0.05),
            low0=(1.0, 1.0, 6.0),
            low_inf=(0.1, 0.1, 3.2),
            rate_up=(0.2, 0.2, 0.5),
            rate_low=(0.2, 0.2, 0.5),
        ),  # fmt: skip
        disturbance=GaussMarkovDisturbance(
            mean=(0.2, 0.1, 0.0),
            std=(0.2, 0.2, 0.05),
            time_constant=(30.0, 30.0, 30.0),
            max_rate=(0.25, 0.25, 0.06),
        ),  # fmt: skip
        actuator=Actuator(scale=(2.0, 1.5), limit=(2.0, 1.5)),
        eta0=(0.0, 0.3, -0.5),
        nu0=(0.3, 0.0, 0.0),
    )


def _station() -> Scenario:
    # Hold a point with heading 0 against a steady body-frame sway load.  The vessel produces no
    # sway force, so it cannot hold still: it must keep moving (circling, oscillating) inside the
    # 0.5 m bands, which unlimited actuators allow.
    return Scenario(
        name="station-keeping",
        reference=FixedPoint(0.0, 0.0, 0.0),
        bounds=PerformanceBounds(
            up0=(2.0, 2.0, 2.0),
            up_inf=(0.5, 0.5, 1.0),
            low0=(2.0, 2.0, 2.0),
            low_inf=(0.5, 0.5, 1.0),
        ),
        disturbance=ConstantDisturbance(force=(0.0, 2.0, 0.0)),
        eta0=(0.5, -0.5, 0.3),
        nu0=(0.0, 0.0, 0.0),
    )


def _station_lab() -> Scenario:
    # Station keeping on the real ship: 2 N / 1.5 N·m, bands shrinking to 5 cm and 0.2 rad, and a
    # 3 N body-frame sway load.  Opposing a body-frame sway load takes sway drag or the Coriolis
    # force of a turn; at 2 N of thrust neither fits in 5 cm with the heading held, so this is
    # the suite's infeasible station-keeping case.
    return Scenario(
        name="station-keeping-lab",
        reference=FixedPoint(0.0, 0.0, 0.0),
        bounds=PerformanceBounds(
            up0=(0.3, 0.3, 0.5),
            up_inf=(0.05, 0.05, 0.2),
            low0=(0.3, 0.3, 0.5),
            low_inf=(0.05, 0.05, 0.2),
        ),
        disturbance=ConstantDisturbance(force=(0.0, 3.0, 0.0)),
        actuator=Actuator(scale=(2.0, 1.5), limit=(2.0, 1.5)),
        eta0=(0.05, -0.05, 0.1),
        nu0=(0.0, 0.0, 0.0),
    )


def _paper_limited() -> Scenario:
    # The paper's scenario with actuator limits a controller can live with: holding the 3 m/s
    # line needs about 155 N of surge force, so 200 N / 75 N·m leaves a margin, but the paper's
    # controllers, which ask for several hundred N in the transient, saturate.
    return Scenario(name="paper-limited", actuator=Actuator(scale=PAPER_ACTION_SCALE, limit=(200.0, 75.0)))


#: Stress variants of a base scenario, the degraded cases the residual agents are asked to improve.
STRESS_KINDS = ("saturated", "noisy", "mismatch", "2x", "4x", "calm")


def stressed(base: Scenario, kind: str) -> Scenario:
    """``base`` under one stress: ``saturated`` (actuator limits the paper's controllers exceed),
    ``noisy`` (sensor noise), ``mismatch`` (the controllers believe half the true damping),
    ``2x``/``4x`` (the disturbance scaled), ``calm`` (no disturbance at all).  Noise and limits
    follow the scenario's length scale."""
    if kind not in STRESS_KINDS:
        raise ValueError(f"unknown stress {kind!r}; choose one of {STRESS_KINDS}")
    # Length scale: 1 for the paper (3 m/s), 0.1 for the lab (0.3 m/s).
    ell = base.reference.speed / 3.0 if isinstance(base.reference, PaperLineEllipse) else 1.0
    name = f"{base.name}-{kind}"
    if kind == "saturated":
        cap = np.asarray(base.actuator.limit if base.actuator.limit is not None else (300.0, 300.0))
        # Actuator.limit holds two entries (validated), so half of it does too.
        limit = (
            (100.0, 50.0)
            if base.actuator.limit is None
            else cast("tuple[float, float]", tuple(float(x) for x in 0.5 * cap))
        )
        return base.replace(name=name, actuator=Actuator(scale=base.actuator.scale, limit=limit))
    if kind == "noisy":
        noise = SensorNoise(eta_std=(0.01 * ell, 0.01 * ell, 0.005), nu_std=(0.02 * ell, 0.02 * ell, 0.01))
        return base.replace(name=name, noise=noise)
    if kind == "mismatch":
        return base.replace(name=name, nominal=base.vessel.scaled_damping(0.5))
    if kind == "calm":
        return base.replace(name=name, disturbance=NoDisturbance())
    factor = 2.0 if kind == "2x" else 4.0
    return base.replace(
        name=name, disturbance=dataclasses.replace(base.disturbance, scale=base.disturbance.scale * factor)
    )


SCENARIOS: dict[str, Callable[[], Scenario]] = {
    "paper": _paper,
    "paper-limited": _paper_limited,
    "cybership-lab": _lab,
    "station-keeping": _station,
    "station-keeping-lab": _station_lab,
}
for _kind in STRESS_KINDS:
    # mypy cannot infer a lambda whose parameter has a default (the default binds this _kind).
    SCENARIOS[f"paper-{_kind}"] = lambda k=_kind: stressed(_paper(), k)  # type: ignore[misc]


def get_scenario(name: str | Scenario = "paper", **overrides: Any) -> Scenario:
    """A named scenario (``paper``, ``paper-limited``, ``cybership-lab``, ``station-keeping``,
    ``station-keeping-lab``, ``paper-<stress>`` for each of :data:`STRESS_KINDS`) with
    ``overrides`` applied."""
    if isinstance(name, Scenario):
        base = name
    else:
        if name not in SCENARIOS:
            raise ValueError(f"unknown scenario {name!r}; choose one of {sorted(SCENARIOS)}")
        base = SCENARIOS[name]()
    return base.replace(**overrides) if overrides else base


@dataclass(frozen=True)
class ScenarioSampler:
    """Random scenario draws for training, from a generator (the env's ``np_random``).

    Each draw starts from ``base`` and picks: a reference among ``references`` (random
    parameters), an initial error uniformly inside ``initial_fraction`` of the initial band, an
    initial velocity, a disturbance type and ``disturbance_scale``, and a controller-model damping
    mismatch factor in ``damping_mismatch`` (the plant keeps ``base.vessel``).
    """

    base: str = "paper"
    references: tuple[str, ...] = ("paper", "line", "circle", "figure-eight")
    initial_fraction: float = 0.5
    disturbance_types: tuple[str, ...] = ("paper", "gauss-markov", "wave", "none")
    disturbance_scale: tuple[float, float] = (0.0, 1.5)
    damping_mismatch: tuple[float, float] = (0.8, 1.2)

    def __post_init__(self) -> None:
        o = "ScenarioSampler"
        if self.base not in SCENARIOS:
            raise ValueError(f"{o}.base must be one of {sorted(SCENARIOS)}, got {self.base!r}")
        allowed_refs = {"paper", "line", "circle", "figure-eight", "fixed-point"}
        if not self.references or not set(self.references) <= allowed_refs:
            raise ValueError(
                f"{o}.references must be a non-empty subset of {sorted(allowed_refs)}, got {self.references!r}"
            )
        allowed_d = {"paper", "gauss-markov", "wave", "none", "constant"}
        if not self.disturbance_types or not set(self.disturbance_types) <= allowed_d:
            raise ValueError(
                f"{o}.disturbance_types must be a non-empty subset of {sorted(allowed_d)}, "
                f"got {self.disturbance_types!r}"
            )
        f = _v.positive(o, "initial_fraction", self.initial_fraction)
        if f >= 1:
            raise ValueError(f"{o}.initial_fraction must be in (0, 1), got {self.initial_fraction!r}")
        lo, hi = _v.vector(o, "disturbance_scale", self.disturbance_scale, 2, positive_only=True, allow_zero=True)
        if hi < lo:
            raise ValueError(f"{o}.disturbance_scale must be increasing, got {self.disturbance_scale!r}")
        lo, hi = _v.vector(o, "damping_mismatch", self.damping_mismatch, 2, positive_only=True)
        if hi < lo:
            raise ValueError(f"{o}.damping_mismatch must be increasing, got {self.damping_mismatch!r}")

    def sample(self, rng: np.random.Generator) -> Scenario:
        base = get_scenario(self.base)
        # Length scale of the base scenario: the paper's reference runs at 3 m/s, the lab's at 0.3.
        speed = base.reference.speed if isinstance(base.reference, PaperLineEllipse) else 1.0
        kind = self.references[rng.integers(len(self.references))]
        if kind == "paper":
            t_c = float(rng.uniform(5.0, 15.0))
            if isinstance(base.reference, PaperLineEllipse):
                ref: Reference = dataclasses.replace(base.reference, t_c=t_c)
            else:  # a base without the §5 reference (station keeping): §5's shape at this length scale
                ref = PaperLineEllipse(t_c=t_c, speed=speed, a=10.0 * speed, b=20.0 / 3.0 * speed, omega=0.1)
        elif kind == "line":
            ref = StraightLine(
                speed=float(speed * rng.uniform(0.3, 1.0)), heading=float(rng.uniform(-math.pi, math.pi))
            )
        elif kind == "circle":
            ref = Circle(
                radius=float(10 * speed * rng.uniform(0.5, 1.5)),
                omega=float(rng.choice([-1, 1]) * rng.uniform(0.05, 0.12)),
            )
        elif kind == "figure-eight":
            ref = FigureEight(a=float(10 * speed * rng.uniform(0.5, 1.5)), omega=float(rng.uniform(0.04, 0.08)))
        else:
            ref = FixedPoint(psi=float(rng.uniform(-math.pi, math.pi)))
        eta_d0 = ref.evaluate(np.zeros(1)).eta[0]
        frac = self.initial_fraction
        b = base.bounds
        e0 = np.array([rng.uniform(-frac * b.low0[i], frac * b.up0[i]) for i in range(3)])
        d_kind = self.disturbance_types[rng.integers(len(self.disturbance_types))]
        scale = float(rng.uniform(*self.disturbance_scale))
        dist: Disturbance = {
            "paper": lambda: PaperDisturbance(scale=scale),
            "gauss-markov": lambda: GaussMarkovDisturbance(scale=scale),
            "wave": lambda: WaveDisturbance(scale=scale),
            "constant": lambda: ConstantDisturbance(scale=scale),
            "none": NoDisturbance,
        }[d_kind]()
        mismatch = float(rng.uniform(*self.damping_mismatch))
        ref_vel = ref.evaluate(np.zeros(1)).deta[0]
        c, s = math.cos(eta_d0[2] + e0[2]), math.sin(eta_d0[2] + e0[2])
        u_d = c * ref_vel[0] + s * ref_vel[1]
        nu0 = (
            float(u_d + speed * rng.uniform(-0.2, 0.2)),
            float(speed * rng.uniform(-0.2, 0.2)),
            float(rng.uniform(-0.2, 0.2)),
        )
        return base.replace(
            name=f"{self.base}-random",
            reference=ref,
            eta0=tuple(float(x) for x in eta_d0 + e0),
            nu0=nu0,
            disturbance=dist,
            nominal=base.vessel.scaled_damping(mismatch) if mismatch != 1.0 else None,
        )

"""Training mixes: random scenario draws that cover what the benchmark asks of a learned policy.

Each mix is a function ``draw(rng) -> Scenario`` used by :class:`agents.envs.ScenarioMix` at every
reset with the env's own ``np_random``; a config selects one with ``env_kwargs.mix: <name>``.
Unlike the ``degraded`` mix of :mod:`agents.envs` (one stress per episode), every factor is drawn
independently, so episodes combine them (a current *and* noise *and* a model error):

================  ==========================================================================
factor            ``lab`` (base ``cybership-lab``)          ``paper-wide`` (base ``paper``)
================  ==========================================================================
reference         §5 line-ellipse (t_c, speed, a, b, ω      §5 line-ellipse (t_c U(5, 15)) 0.5,
                  varied) 0.6, straight line 0.2,           straight line (1-3 m/s) 0.25,
                  circle 0.2                                circle 0.25
actuator limit    p 0.5: U(1.5, 3) N x U(0.6, 2) N·m,       p 0.4: U(150, 400) N x U(75, 400) N·m
                  else the lab's (2, 1.5)                   (the paper's 100 / 50 is infeasible)
load              Gauss-Markov current (mean x U(0, 2),     paper x U(0.5, 4.5) 0.5, Gauss-Markov
                  std x U(0.5, 2)) 0.6, waves 0.25,         U(0.5, 3) 0.25, waves U(0.5, 3) 0.25
                  constant 0.15
sensor noise      p 0.5: the noisy stress x U(0.5, 1.5)     same
model error       p 0.5: believed damping x U(0.6, 1.4)     p 0.5: x U(0.5, 1.5)
initial error     uniform in half the initial band, velocity near the reference's
================  ==========================================================================

The actuator ``scale`` equals its limit in ``lab`` draws (an action of ±1 is the limit).

``lab-ship`` is ``lab`` on the lab ship's own hardware and controller model: every draw keeps the
lab's actuator, and the model error is the *true* hull's damping × U(0.6, 1.4) while controllers
design with the lab's model; every other factor is drawn as in ``lab``, from the same generator
calls (a seed gives the same reference, load, noise and initial error in both mixes).  It is the
mix for a policy distilled from a model-based teacher: in ``lab`` the actuator limit and the
teacher's believed model change between draws while the observation shows neither, so one
observation asks for different normalised actions (a force ``F`` is the action ``F / limit``), and
a student fitted by least squares averages them.  In ``lab-ship`` the teacher's decision is a
function of what the student observes, and the benchmark's lab cases (the lab ship's actuator and
model) are the ones it trains on.

``paper-wide-full`` is ``paper-wide`` on the paper's own actuator (2 000 N, 2 000 N·m) in every
draw, from the same generator calls.  It is the mix for a student of the NMPC on the paper's
scale: where ``paper-wide`` lowers the limits, the NMPC rides them and hands its real-time solves
to IPOPT far more often (up to 42 calls of 200 in a 20 s draw, against at most 2 on the paper's
actuator), which makes labels there dearer; the benchmark's strong-load, noise and model-error
cases keep the paper's actuator.

What is *never* drawn here is what the generalisation suite (:mod:`agents.evaluation.suites`) tests:
figure-eight and fixed-point references, speeds outside these ranges, stronger loads, noise above
x 1.5, damping errors beyond these ranges.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from usv_gym.disturbances import (
    ConstantDisturbance,
    Disturbance,
    GaussMarkovDisturbance,
    PaperDisturbance,
    WaveDisturbance,
)
from usv_gym.references import Circle, PaperLineEllipse, Reference, StraightLine
from usv_gym.scenarios import Actuator, Scenario, SensorNoise, get_scenario, stressed

__all__ = ["MIXES", "draw_lab", "draw_lab_ship", "draw_paper_wide", "draw_paper_wide_full", "with_initial_error"]


def _pick(rng: np.random.Generator, options: tuple[tuple[str, float], ...]) -> str:
    w = np.array([p for _, p in options])
    return options[int(rng.choice(len(options), p=w / w.sum()))][0]


def with_initial_error(base: Scenario, ref: Reference, rng: np.random.Generator, *, fraction: float = 0.5,
                       speed: float) -> tuple[tuple, tuple]:  # fmt: skip
    """``(η0, ν0)``: an initial error uniform in ``fraction`` of the initial band around the
    reference's start, a surge near the reference's speed along the initial heading (``speed`` the
    length scale of the perturbation)."""
    eta_d0 = ref.evaluate(np.zeros(1)).eta[0]
    b = base.bounds
    e0 = np.array([rng.uniform(-fraction * b.low0[i], fraction * b.up0[i]) for i in range(3)])
    dv = ref.evaluate(np.zeros(1)).deta[0]
    c, s = math.cos(eta_d0[2] + e0[2]), math.sin(eta_d0[2] + e0[2])
    u_d = c * dv[0] + s * dv[1]
    nu0 = (float(u_d + speed * rng.uniform(-0.2, 0.2)), float(speed * rng.uniform(-0.2, 0.2)),
           float(rng.uniform(-0.2, 0.2)))  # fmt: skip
    return tuple(float(x) for x in eta_d0 + e0), nu0


def _noise(base: Scenario, rng: np.random.Generator) -> SensorNoise:
    ref = stressed(base, "noisy").noise
    f = float(rng.uniform(0.5, 1.5))
    return SensorNoise(eta_std=tuple(f * x for x in ref.eta_std), nu_std=tuple(f * x for x in ref.nu_std))


def draw_lab(rng: np.random.Generator, *, ship: bool = False) -> Scenario:
    """One draw of the ``lab`` mix (see the module docstring); ``ship``: of ``lab-ship``, the same
    generator calls with the lab's actuator kept and the model error moved to the true hull."""
    s = get_scenario("cybership-lab")
    kind = _pick(rng, (("paper", 0.6), ("line", 0.2), ("circle", 0.2)))
    v = float(rng.uniform(0.2, 0.35))
    if kind == "paper":
        ref: Reference = PaperLineEllipse(
            t_c=float(rng.uniform(5, 15)), speed=v, a=float(rng.uniform(2.5, 3.5)), b=float(rng.uniform(1.5, 2.5)),
            omega=float(rng.uniform(0.08, 0.12)),
        )  # fmt: skip
    elif kind == "line":
        ref = StraightLine(speed=float(rng.uniform(0.1, 0.3)), heading=float(rng.uniform(-math.pi, math.pi)))
    else:
        ref = Circle(radius=float(rng.uniform(1.5, 3.0)), omega=float(rng.choice([-1, 1]) * rng.uniform(0.06, 0.1)))
    changes: dict = {"reference": ref}
    if rng.random() < 0.5:
        # drawn in lab-ship too, unused, so that every later factor comes from the same calls
        lim = (float(rng.uniform(1.5, 3.0)), float(rng.uniform(0.6, 2.0)))
        if not ship:
            changes["actuator"] = Actuator(scale=lim, limit=lim)
    load = _pick(rng, (("current", 0.6), ("wave", 0.25), ("constant", 0.15)))
    gm = s.disturbance
    assert isinstance(gm, GaussMarkovDisturbance)
    if load == "current":
        m, f = float(rng.uniform(0, 2)), float(rng.uniform(0.5, 2))
        # the rate limit scales with the std (the held forcing must reach the std)
        dist: Disturbance = dataclasses.replace(gm, mean=tuple(m * x for x in gm.mean),
                                                std=tuple(f * x for x in gm.std),
                                                max_rate=tuple(f * x for x in gm.max_rate))  # fmt: skip
    elif load == "wave":
        f = float(rng.uniform(0.5, 2.0))
        dist = WaveDisturbance(rms=(0.1 * f, 0.1 * f, 0.03 * f), mean=tuple(float(x) for x in gm.mean))
    else:
        dist = ConstantDisturbance(force=(float(rng.uniform(-0.3, 0.3)), float(rng.uniform(-0.3, 0.3)),
                                          float(rng.uniform(-0.05, 0.05))))  # fmt: skip
    changes["disturbance"] = dist
    if rng.random() < 0.5:
        changes["noise"] = _noise(s, rng)
    if rng.random() < 0.5:
        f = float(rng.uniform(0.6, 1.4))
        if ship:
            changes["vessel"], changes["nominal"] = s.vessel.scaled_damping(f), s.controller_model
        else:
            changes["nominal"] = s.vessel.scaled_damping(f)
    eta0, nu0 = with_initial_error(s, ref, rng, speed=0.3)
    name = "lab-ship-train" if ship else "lab-train"
    return s.replace(name=f"{name}-{kind}-{load}", eta0=eta0, nu0=nu0, **changes)


def draw_lab_ship(rng: np.random.Generator) -> Scenario:
    """One draw of the ``lab-ship`` mix (see the module docstring)."""
    return draw_lab(rng, ship=True)


def draw_paper_wide(rng: np.random.Generator, *, full: bool = False) -> Scenario:
    """One draw of the ``paper-wide`` mix (see the module docstring); ``full``: of
    ``paper-wide-full``, the same generator calls with the paper's actuator kept."""
    s = get_scenario("paper")
    kind = _pick(rng, (("paper", 0.5), ("line", 0.25), ("circle", 0.25)))
    if kind == "paper":
        ref: Reference = dataclasses.replace(s.reference, t_c=float(rng.uniform(5, 15)))
    elif kind == "line":
        ref = StraightLine(speed=float(rng.uniform(1.0, 3.0)), heading=float(rng.uniform(-math.pi, math.pi)))
    else:
        ref = Circle(radius=float(rng.uniform(15, 30)), omega=float(rng.choice([-1, 1]) * rng.uniform(0.05, 0.1)))
    changes: dict = {"reference": ref}
    if rng.random() < 0.4:
        # drawn in paper-wide-full too, unused, so that every later factor comes from the same calls
        lim = (float(rng.uniform(150, 400)), float(rng.uniform(75, 400)))
        if not full:
            changes["actuator"] = Actuator(scale=s.actuator.scale, limit=lim)
    load = _pick(rng, (("paper", 0.5), ("current", 0.25), ("wave", 0.25)))
    if load == "paper":
        dist: Disturbance = PaperDisturbance(scale=float(rng.uniform(0.5, 4.5)))
    elif load == "current":
        dist = GaussMarkovDisturbance(scale=float(rng.uniform(0.5, 3.0)))
    else:
        dist = WaveDisturbance(scale=float(rng.uniform(0.5, 3.0)))
    changes["disturbance"] = dist
    if rng.random() < 0.5:
        changes["noise"] = _noise(s, rng)
    if rng.random() < 0.5:
        changes["nominal"] = s.vessel.scaled_damping(float(rng.uniform(0.5, 1.5)))
    eta0, nu0 = with_initial_error(s, ref, rng, speed=3.0)
    name = "paper-full-train" if full else "paper-train"
    return s.replace(name=f"{name}-{kind}-{load}", eta0=eta0, nu0=nu0, **changes)


def draw_paper_wide_full(rng: np.random.Generator) -> Scenario:
    """One draw of the ``paper-wide-full`` mix (see the module docstring)."""
    return draw_paper_wide(rng, full=True)


#: Mixes by name (``env_kwargs.mix``).
MIXES: dict[str, Callable[[np.random.Generator], Scenario]] = {
    "lab": draw_lab,
    "lab-ship": draw_lab_ship,
    "paper-wide": draw_paper_wide,
    "paper-wide-full": draw_paper_wide_full,
}

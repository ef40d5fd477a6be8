"""The batched engine: ``N`` vehicles stepped together; the single env is ``N = 1`` of it.

Everything here is plain arrays; Gymnasium lives one layer up (:mod:`usv_gym.env`).  One step
follows ARCHITECTURE's data flow: saturate ``τ``, integrate the plant over the control period
(RK4, disturbance inside every stage), advance the disturbance state, measure, then evaluate the
reference and bounds at the new time and report the constraint check and the reward terms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from usv_gym import _validate as _v
from usv_gym.bounds import (
    Z_CLIP,
    BoundValues,
    clipped_transformed_error,
    margin,
    normalised_error,
)
from usv_gym.disturbances import DisturbanceState, fill_state
from usv_gym.dynamics import plant_kernel
from usv_gym.references import ReferenceValues
from usv_gym.scenarios import Scenario

__all__ = ["OBS_LAYOUT", "OBS_DIM", "RewardWeights", "Engine", "ControllerInput", "observe", "time_functions"]

#: Observation elements: (name, unit, meaning). Errors use the *measured* state.
OBS_LAYOUT: tuple[tuple[str, str, str], ...] = (
    ("n_e1", "-", "e_1/e_up_1 if e_1 >= 0 else e_1/e_low_1 (±1 on the bounds), clipped to ±10"),
    ("n_e2", "-", "same for e_2"),
    ("n_e3", "-", "same for e_3"),
    ("z_1", "-", f"transformed error z_11 of eq. (10), clipped to ±{Z_CLIP:g}"),
    ("z_2", "-", "z_12"),
    ("z_3", "-", "z_13"),
    ("u", "m/s", "measured surge velocity"),
    ("v", "m/s", "measured sway velocity"),
    ("r", "rad/s", "measured yaw rate"),
    ("u_d", "m/s", "reference velocity in the body frame, J(ψ)ᵀ η̇_d, surge"),
    ("v_d", "m/s", "same, sway"),
    ("r_d", "rad/s", "ψ̇_d"),
    ("e_low_1", "m", "lower bound magnitude e_low_1(t)"),
    ("e_low_2", "m", "e_low_2(t)"),
    ("e_low_3", "rad", "e_low_3(t)"),
    ("e_up_1", "m", "upper bound e_up_1(t)"),
    ("e_up_2", "m", "e_up_2(t)"),
    ("e_up_3", "rad", "e_up_3(t)"),
    ("e_b1", "m", "position error in the body frame, surge axis"),
    ("e_b2", "m", "position error in the body frame, sway axis"),
    ("e_3", "rad", "heading error e_3 = ψ - ψ_d"),
)
OBS_DIM = len(OBS_LAYOUT)
OBS_CLIP = 1e3  # every element is finite and within ±OBS_CLIP


@dataclass(frozen=True)
class RewardWeights:
    """``r = -w_track · mean_i n_ei² - w_effort · mean_j a_j² - w_violation · 1[violation]``."""

    tracking: float = 1.0
    effort: float = 0.01
    violation: float = 10.0

    def __post_init__(self) -> None:
        for n in ("tracking", "effort", "violation"):
            _v.positive("RewardWeights", n, getattr(self, n), allow_zero=True)


class ControllerInput(NamedTuple):
    """What a reference controller reads from the env: the *measured* state, never the truth.

    ``t`` (N,) s; ``eta`` (N, 3) m, m, rad; ``nu`` (N, 3) m/s, m/s, rad/s; ``tau`` (N, 2) the
    force and moment actually applied over the previous period (N, N·m).
    """

    t: np.ndarray
    eta: np.ndarray
    nu: np.ndarray
    tau: np.ndarray


def observe(eta_m: np.ndarray, nu_m: np.ndarray, ref: ReferenceValues, b: BoundValues) -> np.ndarray:
    """The observation of :data:`OBS_LAYOUT` for ``N`` vehicles, float32 ``(N, OBS_DIM)``."""
    e = eta_m - ref.eta
    psi = eta_m[:, 2]
    c, s = np.cos(psi), np.sin(psi)
    obs = np.empty((eta_m.shape[0], OBS_DIM))
    obs[:, 0:3] = np.clip(normalised_error(e, b.low, b.up), -10.0, 10.0)
    obs[:, 3:6] = clipped_transformed_error(e, b.low, b.up)
    obs[:, 6:9] = nu_m
    obs[:, 9] = c * ref.deta[:, 0] + s * ref.deta[:, 1]
    obs[:, 10] = -s * ref.deta[:, 0] + c * ref.deta[:, 1]
    obs[:, 11] = ref.deta[:, 2]
    obs[:, 12:15] = b.low
    obs[:, 15:18] = b.up
    obs[:, 18] = c * e[:, 0] + s * e[:, 1]
    obs[:, 19] = -s * e[:, 0] + c * e[:, 1]
    obs[:, 20] = e[:, 2]
    return np.clip(np.nan_to_num(obs, nan=0.0), -OBS_CLIP, OBS_CLIP).astype(np.float32)


def time_functions(
    scenarios: list[Scenario], t: np.ndarray, *, uniform: bool | None = None
) -> tuple[ReferenceValues, BoundValues]:
    """Reference and bounds of vehicle ``i`` from ``scenarios[i]`` at ``t[i]`` (one call when shared)."""
    if uniform is None:
        uniform = all(s is scenarios[0] for s in scenarios)
    if uniform:
        s = scenarios[0]
        return s.reference.evaluate(t), s.bounds.evaluate(t)
    parts = [(s.reference.evaluate(t[i : i + 1]), s.bounds.evaluate(t[i : i + 1])) for i, s in enumerate(scenarios)]
    ref = ReferenceValues(*(np.concatenate([p[0][k] for p in parts]) for k in range(3)))
    bnd = BoundValues(*(np.concatenate([p[1][k] for p in parts]) for k in range(6)))
    return ref, bnd


class Engine:
    """State and step of ``N`` vehicles. Vehicle ``i`` follows ``scenarios[i]``.

    The engine owns no random generator: callers pass one generator per vehicle (the envs pass
    their ``np_random``), so every random number flows from the env's seed.
    """

    def __init__(self, scenarios: list[Scenario], *, reward: RewardWeights, max_speed: float = 100.0) -> None:
        self.n = len(scenarios)
        self.scenarios = list(scenarios)
        self.reward_weights = reward
        self.max_speed = _v.positive("Engine", "max_speed", max_speed)
        n = self.n
        self.t = np.zeros(n)
        self.k = np.zeros(n, dtype=np.int64)  # steps since reset; t = k dt without drift
        self.eta = np.zeros((n, 3))
        self.nu = np.zeros((n, 3))
        self.eta_m = np.zeros((n, 3))
        self.nu_m = np.zeros((n, 3))
        self.tau = np.zeros((n, 2))
        self.dist = DisturbanceState.zeros(n)
        self._refresh_static()

    def _refresh_static(self) -> None:
        self.P = np.stack([s.vessel.packed() for s in self.scenarios])
        self._uniform = all(s is self.scenarios[0] for s in self.scenarios)
        s0 = self.scenarios[0]
        self._uniform_dt = all(s.dt == s0.dt and s.substeps == s0.substeps for s in self.scenarios)

    # -- reset --------------------------------------------------------------------------------
    def reset_vehicle(self, i: int, scenario: Scenario, rng: np.random.Generator) -> None:
        """Put vehicle ``i`` at the start of ``scenario`` and take its first measurement."""
        if scenario is not self.scenarios[i]:
            self.scenarios[i] = scenario
            self._refresh_static()
        self.t[i] = 0.0
        self.k[i] = 0
        self.eta[i] = scenario.eta0
        self.nu[i] = scenario.nu0
        self.tau[i] = 0.0
        fill_state(scenario.disturbance, self.dist, i, rng, scenario.vessel, scenario.dt)
        self._measure(np.array([i]), [rng])

    def _measure(self, idx: np.ndarray, rngs: list[np.random.Generator]) -> None:
        for k, i in enumerate(idx):
            noise = self.scenarios[i].noise
            self.eta_m[i] = self.eta[i]
            self.nu_m[i] = self.nu[i]
            if noise.enabled:
                self.eta_m[i] += rngs[k].normal(0.0, 1.0, 3) * np.asarray(noise.eta_std)
                self.nu_m[i] += rngs[k].normal(0.0, 1.0, 3) * np.asarray(noise.nu_std)

    # -- evaluation of time functions -----------------------------------------------------------
    def reference_and_bounds(self) -> tuple[ReferenceValues, BoundValues]:
        return time_functions(self.scenarios, self.t, uniform=self._uniform)

    def controller_input(self) -> ControllerInput:
        return ControllerInput(self.t.copy(), self.eta_m.copy(), self.nu_m.copy(), self.tau.copy())

    # -- step ---------------------------------------------------------------------------------
    def step(self, action: np.ndarray, rngs: list[np.random.Generator]) -> dict:
        """Advance all vehicles one control period with normalised actions ``(N, 2)`` in [-1, 1].

        Returns a dict of arrays (leading axis ``N``): ``obs, reward, reward_<term>, violation,
        cost, margin, z, fault`` (0: none, 1: non-finite, 2: diverged).
        """
        n = self.n
        tau = np.empty((n, 2))
        for i, s in enumerate(self.scenarios):
            tau[i] = s.actuator.apply(action[i : i + 1])[0]
        eta_new = self.eta.copy()
        nu_new = self.nu.copy()
        dts = np.array([s.dt for s in self.scenarios])
        subs = [s.substeps for s in self.scenarios]
        d = self.dist
        if self._uniform_dt:
            plant_kernel(eta_new, nu_new, tau, self.t, float(dts[0]), int(subs[0]), self.P,
                         d.G, d.c, d.amp, d.omega, d.phase, d.gm_T, d.gm_b, d.gm_w)  # fmt: skip
        else:
            for i in range(n):
                sl = slice(i, i + 1)
                plant_kernel(eta_new[sl], nu_new[sl], tau[sl], self.t[sl], float(dts[i]), int(subs[i]),
                             self.P[sl], d.G[sl], d.c[sl], d.amp[sl], d.omega[sl], d.phase[sl],
                             d.gm_T[sl], d.gm_b[sl], d.gm_w[sl])  # fmt: skip
        finite = np.all(np.isfinite(eta_new), axis=1) & np.all(np.isfinite(nu_new), axis=1)
        fast = np.any(np.abs(nu_new) > self.max_speed, axis=1)
        fault = np.where(~finite, 1, np.where(fast, 2, 0))
        ok = fault == 0
        # A faulted vehicle keeps its last finite state, so nothing non-finite leaves the engine.
        self.eta[ok] = eta_new[ok]
        self.nu[ok] = nu_new[ok]
        self.tau = tau
        if self._uniform_dt:
            d.advance(float(dts[0]), rngs)
        else:
            for i in range(n):
                sub = DisturbanceState(*(getattr(d, f)[i : i + 1] for f in d.__dataclass_fields__))
                sub.advance(float(dts[i]), [rngs[i]])
                d.gm_b[i], d.gm_w[i] = sub.gm_b[0], sub.gm_w[0]
        self.k = self.k + 1
        self.t = self.k * dts
        self._measure(np.arange(n), rngs)
        out = self.report()
        w = self.reward_weights
        out["reward_tracking"] = -w.tracking * np.mean(np.minimum(out["n_e"], 10.0) ** 2, axis=1)
        out["reward_effort"] = -w.effort * np.mean(action**2, axis=1)
        out["reward_violation"] = -w.violation * out["violation"].astype(float)
        out["reward"] = out["reward_tracking"] + out["reward_effort"] + out["reward_violation"]
        out["fault"] = fault
        return out

    def report(self) -> dict:
        """Observation and constraint check at the current time (true state for the check)."""
        ref, b = self.reference_and_bounds()
        e = self.eta - ref.eta
        m = margin(e, b.low, b.up)
        violation = np.any(m <= 0.0, axis=1)
        return {
            "obs": observe(self.eta_m, self.nu_m, ref, b),
            "ref": ref,
            "bounds": b,
            "e": e,
            "margin": m,
            "z": clipped_transformed_error(e, b.low, b.up),
            "n_e": np.abs(normalised_error(e, b.low, b.up)),
            "violation": violation,
            "cost": violation.astype(float),
        }


FAULTS = {0: None, 1: "non-finite state", 2: "diverged: a body velocity exceeded max_speed"}


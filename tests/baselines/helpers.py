"""Shared machinery of the baselines tests: a closed-loop recorder and the paper's quantities
recomputed from public functions only (so a test never checks the controller against itself)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

import usv_gym
from baselines.common import transverse, virtual_control
from usv_gym.core import ControllerInput, time_functions
from usv_gym.disturbances import (
    DisturbanceState,
    GaussMarkovDisturbance,
    WaveDisturbance,
    fill_state,
)
from usv_gym.params import VesselParams

ENV_ID = usv_gym.ENV_ID


@dataclass
class Snapshot:
    """Everything at one sample ``t_k``: true state (= measurement, no noise), the controller state
    and outputs at ``t_k``, the force applied over ``[t_k, t_k+1]`` and the disturbance arrays."""

    t: float
    eta: np.ndarray
    nu: np.ndarray
    x: np.ndarray  # controller state at t_k (after its advance to t_k)
    tau_cmd: np.ndarray  # physical τ the controller asked for at t_k
    beta_dot: float
    tau: np.ndarray | None = None  # force actually applied over the next period
    dist: Any = None  # DisturbanceState (a copy, valid from t_k)
    P: np.ndarray | None = None

    def ci(self) -> ControllerInput:
        return ControllerInput(np.array([self.t]), self.eta[None].copy(), self.nu[None].copy(), np.zeros((1, 2)))


@dataclass
class Rollout:
    env: Any
    ctrl: Any
    rec: dict[str, np.ndarray]
    snaps: dict[int, Snapshot] = field(default_factory=dict)
    terminated: bool = False

    @property
    def scenario(self):
        return self.env.unwrapped.scenario


def deterministic_disturbance(scenario) -> DisturbanceState:
    """The disturbance arrays of ``scenario`` (one vehicle) for the plant integrator and for τ_w(t);
    only for loads without random parts (none, constant, the paper's), so they equal the env's."""
    st = DisturbanceState.zeros(1)
    fill_state(scenario.disturbance, st, 0, np.random.default_rng(0), scenario.vessel, scenario.dt)
    assert not isinstance(scenario.disturbance, (GaussMarkovDisturbance, WaveDisturbance))
    return st


def run(cls, n_steps: int, *, params=None, substeps: int = 4, snapshots=(), seed: int = 0, **env_kwargs) -> Rollout:
    """Run controller ``cls`` in the loop for ``n_steps`` (stopping at termination) and record it from the
    env's documented ``info`` (true state, applied force) and the controller's ``state``/``diagnostics``.

    ``rec[k]`` rows: ``t, eta, nu, x, tau_cmd, clipped, edge, non_finite`` at the sample ``t_k``;
    ``tau`` (applied over ``[t_k, t_k+1]``), ``error, margin, violation, t_next`` at ``t_{k+1}``.
    """
    env = gym.make(ENV_ID, max_episode_steps=n_steps, **env_kwargs)
    obs, info = env.reset(seed=seed)
    ctrl = cls(env, params, substeps=substeps)
    scen = env.unwrapped.scenario
    keys = ("t", "eta", "nu", "x", "tau_cmd", "clipped", "edge", "non_finite", "tau", "error", "margin", "violation",
            "t_next")  # fmt: skip
    rec: dict[str, list] = {k: [] for k in keys}
    snaps: dict[int, Snapshot] = {}
    want = set(snapshots)
    terminated = False
    for k in range(n_steps):
        t, eta, nu = float(info["t"]), np.array(info["state"]["eta"]), np.array(info["state"]["nu"])
        action, _ = ctrl.predict(obs)
        d = ctrl.diagnostics
        rec["t"].append(t)
        rec["eta"].append(eta)
        rec["nu"].append(nu)
        rec["x"].append(ctrl.state[0].copy())
        rec["tau_cmd"].append(d["tau"][0].copy())
        rec["clipped"].append(bool(d["clipped"][0]))
        rec["edge"].append(np.array(d["edge_saturated"][0]))
        rec["non_finite"].append(bool(d["non_finite"][0]))
        if k in want:
            snaps[k] = Snapshot(t, eta, nu, ctrl.state[0].copy(), d["tau"][0].copy(), float(d["beta_dot"][0]),
                                dist=deterministic_disturbance(scen), P=scen.vessel.packed()[None])  # fmt: skip
        obs, _, term, trunc, info = env.step(action)
        rec["tau"].append(np.array(info["tau"]))
        rec["error"].append(np.array(info["error"]))
        rec["margin"].append(np.array(info["margin"]))
        rec["violation"].append(bool(info["violation"]))
        rec["t_next"].append(float(info["t"]))
        if k in want:
            snaps[k].tau = np.array(info["tau"])
        if term or trunc:
            terminated = bool(term)
            break
    return Rollout(env, ctrl, {k: np.asarray(v) for k, v in rec.items()}, snaps, terminated)


def tau_bar(vessel: VesselParams, tau_w: np.ndarray) -> np.ndarray:
    """``τ̄_w = M⁻¹ τ_w`` as defined after (11): ``τ̄_wu = τ_wu/m11``, ``τ̄_wv = (m33 τ_wv − m23 τ_wr)/m̄33``,
    ``τ̄_wr = (m22 τ_wr − m23 τ_wv)/m̄33``; ``tau_w`` is ``(..., 3)``."""
    p = vessel
    tw = np.asarray(tau_w, dtype=float)
    return np.stack(
        [
            tw[..., 0] / p.m11,
            (p.m33 * tw[..., 1] - p.m23 * tw[..., 2]) / p.mbar33,
            (p.m22 * tw[..., 2] - p.m23 * tw[..., 1]) / p.mbar33,
        ],
        axis=-1,
    )


@dataclass
class StepTwo:
    """The step-2 errors (13) and step-1 quantities at one or more samples, from public functions."""

    vc: Any  # VirtualControl
    tr: Any  # Transverse
    z2: np.ndarray  # (N, 3): z_21, z_22, z_23 of (13)


def step_two(scenario, t, eta, nu, beta, k1, eps1, eps2, edge=1e-3) -> StepTwo:
    """``α`` (22)-(24), ``h(β)`` (30) and ``z_21, z_22, z_23`` (13) for ``N`` samples of one scenario."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    eta, nu = np.atleast_2d(eta), np.atleast_2d(nu)
    ref, b = time_functions([scenario] * len(t), t, uniform=True)
    vc = virtual_control(eta, nu, ref, b, np.asarray(k1), edge=edge)
    tr = transverse(np.atleast_1d(beta), scenario.controller_model, eps1, eps2)
    z2 = np.stack([nu[:, 0] - vc.alpha[:, 0], nu[:, 1] - vc.alpha[:, 1] - tr.h1, nu[:, 2] - vc.alpha[:, 2] - tr.h2], 1)
    return StepTwo(vc, tr, z2)


def mbc_estimates(r: Rollout) -> tuple[np.ndarray, np.ndarray]:
    """``τ̂_wu = ξ_1 + k_d1 z_21`` (33) and ``τ̂_wvr = ξ_2 + K_d2 z_3`` (35) along a recorded MBC rollout,
    recomputed from the recorded state ``[β, ξ_1, ξ_2]`` and the sample; returns ``(t, τ̂ (K, 3))``."""
    p = r.ctrl.params
    rec = r.rec
    s2 = step_two(r.scenario, rec["t"], rec["eta"], rec["nu"], rec["x"][:, 0], p.k1, p.eps1, p.eps2, p.edge)
    kd = np.array([p.kd1, *p.kd2])
    return rec["t"], rec["x"][:, 1:4] + kd * s2.z2

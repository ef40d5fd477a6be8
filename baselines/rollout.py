"""Closed-loop rollouts of a reference controller on an env, recorded step by step."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

import usv_gym
from baselines.policy import ReferenceController
from usv_gym.scenarios import Scenario

__all__ = ["Trajectory", "rollout", "CSV_COLUMNS"]

CSV_COLUMNS = ("t", "x", "y", "psi", "u", "v", "r", "e1", "e2", "e3", "tau_u", "tau_r")


@dataclass
class Trajectory:
    """One episode: row ``k`` holds the state at ``t_k`` and the force applied over ``[t_k, t_k+1]``;
    ``margin``/``violation`` are the env's constraint report at ``t_{k+1}``."""

    t: np.ndarray
    eta: np.ndarray
    nu: np.ndarray
    error: np.ndarray
    tau: np.ndarray
    tau_cmd: np.ndarray  # what the controller asked for, before the action box and saturation
    margin: np.ndarray
    violation: np.ndarray
    low: np.ndarray
    up: np.ndarray
    eta_d: np.ndarray
    fault: str | None
    wall_time: float
    edge_saturated: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), bool))

    @property
    def violated(self) -> bool:
        return bool(self.violation.any())

    @property
    def first_violation(self) -> float | None:
        idx = np.flatnonzero(self.violation)
        return float(self.t[idx[0]] + (self.t[1] - self.t[0] if len(self.t) > 1 else 0.0)) if idx.size else None

    def steady_mask(self, t_steady: float) -> np.ndarray:
        return self.t > t_steady

    def summary(self, t_steady: float = 30.0) -> dict:
        m = self.steady_mask(t_steady)
        dt = float(self.t[1] - self.t[0]) if len(self.t) > 1 else 0.0
        e_ss = self.error[m] if m.any() else self.error[-1:]
        return {
            "violated": self.violated,
            "first_violation_s": self.first_violation,
            "fault": self.fault,
            "duration_s": float(self.t[-1] + dt),
            "min_margin": [float(x) for x in self.margin.min(axis=0)],
            "steady_max_abs_error": [float(x) for x in np.abs(e_ss).max(axis=0)],
            "steady_rms_error": [float(x) for x in np.sqrt((e_ss**2).mean(axis=0))],
            "steady_e3_range": [float(e_ss[:, 2].min()), float(e_ss[:, 2].max())],
            "max_abs_tau": [float(x) for x in np.abs(self.tau).max(axis=0)],
            "max_abs_tau_commanded": [float(x) for x in np.abs(self.tau_cmd).max(axis=0)],
            "effort": float(((self.tau**2).sum(axis=1) * dt).sum()),
            "edge_saturated_steps": int(self.edge_saturated.any(axis=1).sum()),
            "wall_time_s": self.wall_time,
        }

    def write_csv(self, path) -> None:
        data = np.column_stack([self.t, self.eta, self.nu, self.error, self.tau])
        np.savetxt(path, data, delimiter=",", header=",".join(CSV_COLUMNS), comments="", fmt="%.10g")


def rollout(
    controller_cls: type[ReferenceController],
    scenario: str | Scenario = "paper",
    *,
    seed: int = 0,
    controller_kwargs: dict | None = None,
    terminate_on_violation: bool = False,
    max_steps: int | None = None,
    progress: bool = False,
    **env_kwargs,
) -> Trajectory:
    """Run ``controller_cls`` on a fresh env for one episode (the whole horizon by default:
    violations are recorded, not fatal, so the summary shows what happens afterwards)."""
    scen = usv_gym.get_scenario(scenario, **{k: v for k, v in env_kwargs.items() if k in Scenario.__dataclass_fields__})
    rest = {k: v for k, v in env_kwargs.items() if k not in Scenario.__dataclass_fields__}
    steps = scen.horizon_steps if max_steps is None else min(max_steps, scen.horizon_steps)
    env = gym.make(usv_gym.ENV_ID, scenario=scen, terminate_on_violation=terminate_on_violation,
                   max_episode_steps=steps, **rest)  # fmt: skip
    ctrl = controller_cls(env, **(controller_kwargs or {}))
    obs, info = env.reset(seed=seed)
    rec: dict[str, list[Any]] = {
        k: [] for k in ("t", "eta", "nu", "error", "tau", "cmd", "margin", "violation", "low", "up", "eta_d", "edge")
    }
    bar = None
    if progress:
        try:
            from tqdm import tqdm
        except ImportError:  # tqdm comes with the ``rl`` extra; the core runs without it
            tqdm = None
    if progress and tqdm is not None:
        bar = tqdm(total=steps, desc=f"{ctrl.name} on {scen.name}", unit="step", leave=False)
    fault = None
    start = time.perf_counter()
    for _ in range(steps):
        action, _ = ctrl.predict(obs)
        rec["t"].append(info["t"])
        rec["eta"].append(info["state"]["eta"])
        rec["nu"].append(info["state"]["nu"])
        rec["error"].append(info["error"])
        rec["low"].append(info["bounds"]["low"])
        rec["up"].append(info["bounds"]["up"])
        rec["eta_d"].append(info["reference"]["eta_d"])
        rec["cmd"].append(ctrl.diagnostics["tau"][0])
        rec["edge"].append(ctrl.diagnostics["edge_saturated"][0])
        obs, _, terminated, truncated, info = env.step(action)
        rec["tau"].append(info["tau"])
        rec["margin"].append(info["margin"])
        rec["violation"].append(info["violation"])
        if bar is not None:
            bar.update(1)
        if terminated or truncated:
            fault = info["fault"]
            break
    wall = time.perf_counter() - start
    if bar is not None:
        bar.close()
    env.close()
    a = {k: np.asarray(v) for k, v in rec.items()}
    return Trajectory(
        t=a["t"], eta=a["eta"], nu=a["nu"], error=a["error"], tau=a["tau"], tau_cmd=a["cmd"],
        margin=a["margin"], violation=a["violation"].astype(bool), low=a["low"], up=a["up"],
        eta_d=a["eta_d"], fault=fault, wall_time=wall, edge_saturated=a["edge"].astype(bool),
    )  # fmt: skip

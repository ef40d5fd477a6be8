"""The env as the honest NMPC sees it: the observation with the NMPC's load estimate and the input
applied over the last period appended.

The NMPC decides on more than one observation holds: a load estimate integrated over the
episode (:class:`baselines.mpc.observer.LoadObserver`) and its previous input (the rate penalty).
A student distilled from it that sees only the env's observation must average over what it
cannot infer; with :class:`ObserverVecEnv` it reads the same estimate, computed by the same
code from the same measurements, so the teacher's decision is a function of what the student
sees (up to the reference ahead of the horizon, a function of time).  In the agent format it
is the augmentation record ``{"kind": "observer", "time_constant": T}`` (:class:`LoadEstimate`).

Appended to the env's 21 elements (:data:`usv_gym.OBS_LAYOUT`), each over the actuator's scale
of its axis (``Actuator.scale``: the surge force for the two forces, the yaw moment for the
third):

====  =========================================================================
21    τ̂_w,u / scale_u: the load estimate, surge force
22    τ̂_w,v / scale_u: sway force
23    τ̂_w,r / scale_r: yaw moment
24    τ_u / scale_u: the surge force applied over the last period (0 at the start)
25    τ_r / scale_r: the yaw moment applied over the last period
====  =========================================================================
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from agents.envs.appended import AppendedVecEnv
from agents.envs.augmentations import Augmentation, register
from baselines.mpc.observer import LoadObserver
from usv_gym.core import OBS_CLIP

__all__ = ["ObserverVecEnv", "OBSERVER_FEATURES", "LoadEstimate"]

#: Names of the appended elements, in order.
OBSERVER_FEATURES = ("d_hat_u", "d_hat_v", "d_hat_r", "tau_u_prev", "tau_r_prev")


class ObserverVecEnv(AppendedVecEnv):
    """An SB3 ``VecEnv`` of bare ``UnderactuatedUSV-v0`` envs with :data:`OBSERVER_FEATURES`
    appended to every observation.

    Parameters
    ----------
    venv
        The envs (a ``DummyVecEnv`` of the bare env); read through
        :func:`baselines.policy.make_reader`, the path every reference controller reads by.
    time_constant
        ``T_obs`` (s) of the load observer; the NMPC's default is 0.5.

    Notes
    -----
    The estimate of a row starts anew where its episode does (time 0), as the NMPC's does.  The
    ``terminal_observation`` of an ended episode carries the features of that episode's last
    observation before it (the env has reset by the time they could be read).
    """

    def __init__(self, venv: VecEnv, time_constant: float = 0.5) -> None:
        super().__init__(venv, len(OBSERVER_FEATURES))
        self.observer = LoadObserver(venv.num_envs, time_constant)

    def _compute(self, ci, scenarios, out) -> None:
        start = ci.t == 0.0
        if start.any():
            self.observer.reset(start)
        for i, s in enumerate(scenarios):
            self.observer.update(i, ci, s)
            sc = np.asarray(s.actuator.scale, float)
            f = np.concatenate([self.observer.d_hat[i] / sc[[0, 0, 1]], ci.tau[i] / sc])
            out[i] = np.clip(f, -OBS_CLIP, OBS_CLIP)


@register
class LoadEstimate(Augmentation):
    """Record ``{"kind": "observer", "time_constant": T}``: the load observer's estimate and the
    last applied input appended (:class:`ObserverVecEnv`, ``T`` in s)."""

    KIND = "observer"
    FIELDS = ("time_constant",)

    def __init__(self, time_constant: float) -> None:
        t = time_constant
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t) or t <= 0:
            raise ValueError(f"field 'time_constant' must be a number > 0 (s), got {t!r}")
        self.time_constant = float(t)

    def record(self) -> dict[str, Any]:
        return {"time_constant": self.time_constant}

    def wrap_env(self, venv: VecEnv) -> VecEnv:
        return ObserverVecEnv(venv, self.time_constant)

"""The env as the honest NMPC sees it: the observation with the NMPC's load estimate and the input
applied over the last period appended.

The NMPC decides on more than one observation holds: a load estimate integrated over the
episode (:class:`baselines.observer.LoadObserver`) and its previous input (the rate penalty).
A student distilled from it that sees only the env's observation must average over what it
cannot infer; with :class:`ObserverVecEnv` it reads the same estimate, computed by the same
code from the same measurements, so the teacher's decision is a function of what the student
sees (up to the reference ahead of the horizon, a function of time).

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

import time

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from baselines.observer import LoadObserver
from baselines.policy import make_reader
from usv_gym.core import OBS_CLIP

__all__ = ["ObserverVecEnv", "OBSERVER_FEATURES", "find_observer"]

#: Names of the appended elements, in order.
OBSERVER_FEATURES = ("d_hat_u", "d_hat_v", "d_hat_r", "tau_u_prev", "tau_r_prev")


class ObserverVecEnv(VecEnvWrapper):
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
        if not isinstance(venv, VecEnv):
            raise ValueError(f"ObserverVecEnv wraps an SB3 VecEnv, got {type(venv).__name__}")
        self._read = make_reader(venv)
        self.observer = LoadObserver(venv.num_envs, time_constant)
        base = venv.observation_space
        k = len(OBSERVER_FEATURES)
        low = np.concatenate([base.low, np.full(k, -OBS_CLIP, np.float32)])
        high = np.concatenate([base.high, np.full(k, OBS_CLIP, np.float32)])
        super().__init__(venv, observation_space=spaces.Box(low, high, dtype=np.float32))
        self._features = np.zeros((venv.num_envs, k), np.float32)
        self.spent_s = 0.0  # wall time of the observer's updates: part of the policy's inference

    def _augment(self, obs: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        ci, scenarios = self._read()
        start = ci.t == 0.0
        if start.any():
            self.observer.reset(start)
        for i, s in enumerate(scenarios):
            self.observer.update(i, ci, s)
            sc = np.asarray(s.actuator.scale, float)
            f = np.concatenate([self.observer.d_hat[i] / sc[[0, 0, 1]], ci.tau[i] / sc])
            self._features[i] = np.clip(f, -OBS_CLIP, OBS_CLIP)
        out = np.concatenate([np.asarray(obs, np.float32), self._features], axis=1)
        self.spent_s += time.perf_counter() - t0
        return out

    def reset(self) -> np.ndarray:
        return self._augment(self.venv.reset())

    def step_wait(self):
        last = self._features.copy()
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in np.flatnonzero(dones):
            term = infos[i].get("terminal_observation")
            if term is not None:
                infos[i]["terminal_observation"] = np.concatenate([np.asarray(term, np.float32), last[i]])
        return self._augment(obs), rewards, dones, infos


def find_observer(env) -> ObserverVecEnv | None:
    """The :class:`ObserverVecEnv` among ``env``'s SB3 wrappers, or None."""
    while env is not None:
        if isinstance(env, ObserverVecEnv):
            return env
        env = getattr(env, "venv", None)
    return None

"""SB3 ``VecEnv`` wrappers that append elements computed from the measurement to the env's
observation: the common part of :class:`agents.envs.observer.ObserverVecEnv` (the NMPC's load
estimate) and :class:`agents.envs.preview.PreviewVecEnv` (the reference ahead)."""

from __future__ import annotations

import time

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from baselines.policy import make_reader
from usv_gym.core import OBS_CLIP, ControllerInput
from usv_gym.scenarios import Scenario

__all__ = ["AppendedVecEnv"]


class AppendedVecEnv(VecEnvWrapper):
    """``venv``'s observation with ``k`` elements appended, each within ±``OBS_CLIP``.

    A subclass fills them in :meth:`_compute` from the measurement and scenarios, read through
    :func:`baselines.policy.make_reader` (the path every reference controller reads by) after
    every reset and step.  ``spent_s`` sums the wall time of that work (part of a policy's
    inference).  The ``terminal_observation`` of an ended episode carries the elements of that
    episode's last observation before it: by the time they could be read the env has reset.
    """

    def __init__(self, venv: VecEnv, k: int) -> None:
        if not isinstance(venv, VecEnv):
            raise ValueError(f"{type(self).__name__} wraps an SB3 VecEnv, got {type(venv).__name__}")
        self._read = make_reader(venv)
        base = venv.observation_space
        low = np.concatenate([base.low, np.full(k, -OBS_CLIP, np.float32)])
        high = np.concatenate([base.high, np.full(k, OBS_CLIP, np.float32)])
        super().__init__(venv, observation_space=spaces.Box(low, high, dtype=np.float32))
        self._features = np.zeros((venv.num_envs, k), np.float32)
        self.spent_s = 0.0

    def _compute(self, ci: ControllerInput, scenarios: list[Scenario], out: np.ndarray) -> None:
        """Write the appended elements of every row into ``out`` (N, k)."""
        raise NotImplementedError  # pragma: no cover

    def _augment(self, obs: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        ci, scenarios = self._read()
        self._compute(ci, scenarios, self._features)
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

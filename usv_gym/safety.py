"""The safe-RL convention of Safety-Gymnasium: ``step`` returns the constraint cost as its own
element, ``(obs, reward, cost, terminated, truncated, info)``, for libraries built on it
(OmniSafe, FSRL, ...).

The cost is the env's own ``info["cost"]``: 1.0 on a step that ends with a tracking error
outside its prescribed band, else 0.0; the reward is untouched (it still holds the violation
penalty of ``RewardWeights.violation``; set that weight to 0 for a pure reward / cost split).

Examples
--------
>>> import usv_gym
>>> env = SafetyGymnasiumEnv(usv_gym.make("paper", terminate_on_violation=False))
>>> obs, info = env.reset(seed=0)
>>> obs, reward, cost, terminated, truncated, info = env.step(env.action_space.sample())
>>> cost == info["cost"]
True
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["SafetyGymnasiumEnv", "SafetyGymnasiumVectorEnv"]


class SafetyGymnasiumEnv(gym.Wrapper):
    """One env with Safety-Gymnasium's step: ``(obs, reward, cost, terminated, truncated, info)``.

    Put it outermost: Gymnasium's own wrappers expect five-element steps.
    """

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, float(info["cost"]), terminated, truncated, info


class SafetyGymnasiumVectorEnv(gym.vector.VectorWrapper):
    """A Gymnasium vector env of ``UnderactuatedUSV-v0`` (the native one, or Sync/Async) with
    Safety-Gymnasium's step; ``cost`` is an array of shape ``(num_envs,)``."""

    def step(self, actions: Any):
        obs, reward, terminated, truncated, info = self.env.step(actions)
        cost = np.asarray(info["cost"], dtype=np.float64).reshape(self.num_envs)
        return obs, reward, cost, terminated, truncated, info

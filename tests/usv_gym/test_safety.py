"""The Safety-Gymnasium adapter: the cost element is the env's own info["cost"], step for step,
and everything else is the env's step unchanged."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import usv_gym
from usv_gym.safety import SafetyGymnasiumEnv, SafetyGymnasiumVectorEnv


def test_single_env_cost_is_the_violation_indicator_and_the_rest_is_unchanged():
    """On paper-saturated (leaves its band within a second) cost = 1[violation] every step, and
    obs, reward, termination equal the unwrapped env's."""
    kw = dict(terminate_on_violation=False)
    safe = SafetyGymnasiumEnv(usv_gym.make("paper-saturated", **kw))
    plain = usv_gym.make("paper-saturated", **kw)
    safe.reset(seed=1)
    plain.reset(seed=1)
    costs = []
    for a in np.random.default_rng(0).uniform(-1, 1, (80, 2)).astype(np.float32):
        obs, r, c, te, tr, info = safe.step(a)
        pobs, pr, pte, ptr, pinfo = plain.step(a)
        assert c == float(info["violation"]) == pinfo["cost"] and isinstance(c, float)
        np.testing.assert_array_equal(obs, pobs)
        assert (r, te, tr) == (pr, pte, ptr)
        costs.append(c)
    assert max(costs) == 1.0  # the scenario does leave its band


def test_vector_env_cost_is_an_array_per_env():
    """On the native vector env the cost is (num_envs,) and equals info['cost']."""
    venv = SafetyGymnasiumVectorEnv(
        gym.make_vec(usv_gym.ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", scenario="paper-saturated")
    )
    venv.reset(seed=0)
    for _ in range(60):
        obs, r, c, te, tr, info = venv.step(np.ones((3, 2), np.float32))
        assert c.shape == (3,) and np.array_equal(c, info["cost"])
    venv.close()

"""The paper's scenario with its model-based controller in the loop: the margin to the bounds
and the cost (steps outside them) of the first 10 s.

    python examples/quickstart.py
"""

import gymnasium as gym
import numpy as np

import usv_gym  # noqa: F401  (registers UnderactuatedUSV-v0)
from baselines import MBC

env = gym.make("UnderactuatedUSV-v0", scenario="paper")
controller = MBC(env)
obs, info = env.reset(seed=0)
cost, least = 0.0, np.inf
for _ in range(500):  # 10 s at 50 Hz
    action, _ = controller.predict(obs)
    obs, reward, terminated, truncated, info = env.step(action)
    cost += info["cost"]
    least = min(least, float(np.min(info["margin"])))
    if terminated or truncated:
        break
print(f"t = {info['t']:.1f} s: steps outside the bounds {cost:.0f}, least margin {least:.3f}")

"""256 vessels, each a random scenario draw, with MBC fused into the engine's compiled step:
how many stayed inside their bounds over 5 s.

    python examples/many_vessels.py
"""

import gymnasium as gym
import numpy as np

import usv_gym  # noqa: F401  (registers UnderactuatedUSV-v0)
from baselines.closed_loop import ClosedLoop

venv = gym.make_vec("UnderactuatedUSV-v0", num_envs=256, vectorization_mode="vector_entry_point",
                    sampler=True, terminate_on_violation=False)  # fmt: skip
loop = ClosedLoop(venv, "mbc")
loop.reset(seed=0)
outside = np.zeros(256)
for _ in range(250):  # 5 s
    obs, reward, terminated, truncated, info = loop.step()
    outside += info["cost"]
print(f"{int((outside == 0).sum())} of 256 vessels stayed inside their bounds for 5 s")

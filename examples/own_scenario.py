"""A scenario of your own (a circle under a constant current, bands of your choosing), validated at
construction, and the paper's two controllers on it for 20 s with the paper's gains: they are not
tuned for it, and the steps outside the bounds say so (docs/new-scenario.md: choosing the bands,
the heading band and the gains).

    python examples/own_scenario.py
"""

import dataclasses

import gymnasium as gym
import numpy as np

import usv_gym
from baselines import ANNC, MBC

scenario = dataclasses.replace(
    usv_gym.get_scenario("paper"),
    name="circle-under-current",
    reference=usv_gym.Circle(radius=8.0, omega=0.1),
    disturbance=usv_gym.ConstantDisturbance(force=(1.0, 0.5, 0.1)),
    bounds=usv_gym.PerformanceBounds(
        up0=(2.0, 2.0, 3.5), up_inf=(0.5, 0.5, 3.3), low0=(2.0, 2.0, 3.5), low_inf=(0.3, 0.3, 0.3)
    ),  # fmt: skip
    eta0=(0.0, 0.5, 0.2),
    nu0=(0.8, 0.0, 0.1),
    horizon=20.0,
)
for cls in (MBC, ANNC):
    env = gym.make("UnderactuatedUSV-v0", scenario=scenario, terminate_on_violation=False)
    controller = cls(env)
    obs, info = env.reset(seed=0)
    cost, done = 0.0, False
    while not done:
        obs, _, terminated, truncated, info = env.step(controller.predict(obs)[0])
        cost += info["cost"]
        done = terminated or truncated
    print(f"{cls.__name__}: {cost:.0f} steps outside the bounds in {info['t']:.0f} s, "
          f"final |e| = {np.abs(info['error']).round(3)}")  # fmt: skip

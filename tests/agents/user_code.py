"""A user's own controller, policy and scenario, as a user would write them outside the project
(used by tests/agents/test_bring_your_own.py through import strings)."""

from __future__ import annotations

import numpy as np

import usv_gym
from baselines import read_env


class HeadingHold:
    """A user controller following the reference-controller protocol: a proportional surge and
    yaw law on the measured errors (not the paper's), reading the env only through read_env."""

    name = "heading-hold"

    def __init__(self, env, *, k_u: float = 40.0, k_r: float = 20.0) -> None:
        self.env = env
        self.k_u, self.k_r = k_u, k_r

    def step(self, ci, scenarios, episode_start=None):
        tau = np.empty((ci.t.shape[0], 2))
        for i, s in enumerate(scenarios):
            ref = s.reference.evaluate(ci.t[i : i + 1])
            e = ci.eta[i] - ref.eta[0]
            c, sn = np.cos(ci.eta[i, 2]), np.sin(ci.eta[i, 2])
            along = c * e[0] + sn * e[1]  # position error along the hull
            tau[i] = (-self.k_u * along - 5.0 * (ci.nu[i, 0] - 1.0), -self.k_r * e[2] - 5.0 * ci.nu[i, 2])
        return tau

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """SB3's interface: the normalised action for the env's current measurement."""
        ci, scenarios = read_env(self.env)
        tau = self.step(ci, scenarios)
        scale = np.array([s.actuator.scale for s in scenarios])
        action = np.clip(tau / scale, -1.0, 1.0).astype(np.float32)
        return (action[0] if np.ndim(observation) == 1 else action), state


def make_policy(venv):
    """The factory the CLI's --policy names: venv -> policy."""
    return HeadingHold(venv)


def circle_scenario() -> usv_gym.Scenario:
    """A user scenario: an 8 m circle, no disturbance, wide bounds."""
    return usv_gym.get_scenario("paper-calm").replace(
        name="user-circle",
        reference=usv_gym.Circle(radius=8.0, omega=0.1),
        bounds=usv_gym.PerformanceBounds(
            up0=(2.0, 2.0, 3.5), up_inf=(0.5, 0.5, 0.5), low0=(2.0, 2.0, 3.5), low_inf=(0.5, 0.5, 0.5)
        ),  # fmt: skip
        eta0=(0.0, 0.5, 0.2),
        nu0=(0.8, 0.0, 0.1),
        horizon=4.0,
    )

"""Training-time environment pieces: scenario draws, episode cost, reward shaping, vec env builder.

Training distribution (``mix="degraded"``).  At every reset :class:`ScenarioMix` draws, with the
env's own ``np_random``, one of the paper scenario's stresses with a random severity that brackets
the benchmark's fixed level, plus a small random perturbation of the initial state:

=========  ======  ============================================  ================================
kind       weight  random draw                                   benchmark's fixed scenario
=========  ======  ============================================  ================================
nominal    1       the paper scenario                            ``paper``
saturated  1       limit ``(U(100, 400) N, U(50, 400) N·m)``     ``paper-saturated`` (100, 50)
noisy      2       the ``paper-noisy`` std times ``U(0.5, 1.5)``  ``paper-noisy`` (x1)
mismatch   2       believed damping ``U(0.4, 0.8)`` of the truth  ``paper-mismatch`` (0.5)
load       2       paper disturbance scale ``U(1.5, 4.5)``        ``paper-2x`` (2), ``paper-4x`` (4)
=========  ======  ============================================  ================================

Initial state: ``η(0) + U(±0.3 m, ±0.5 m, ±0.5 rad)``, ``ν(0) + U(±0.2, ±0.3, ±0.2)`` (always
inside the initial band, Assumption 2).  The fixed benchmark scenarios are points of this
distribution (the perturbation is zero there), so the benchmark is in-distribution; evaluation
seeds are never training seeds (:mod:`agents.envs.seeds`).  ``cybership-lab`` and
``station-keeping`` are never trained on: they are out-of-distribution checks.

Shaping (:class:`VecShaping`, training only): ``r' = r + b - w_m Σ_i clip((m_0 - m_i)/m_0, 0, 1)
- w_a mean(a²)`` with ``m_i`` the env's per-axis margin and ``b`` an alive bonus; evaluation
always uses the env's own reward, cost and violation flag.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper

import usv_gym
from agents.envs.mixes import MIXES
from usv_gym.scenarios import Actuator, Scenario, SensorNoise, get_scenario

__all__ = [
    "MIX_KINDS", "draw_degraded", "ScenarioMix", "EpisodeCost", "VecShaping", "make_base_env", "make_vec",
    "make_eval_venv",
]  # fmt: skip

#: (kind, weight) of the degraded training mix.
MIX_KINDS: tuple[tuple[str, float], ...] = (
    ("nominal", 1.0),
    ("saturated", 1.0),
    ("noisy", 2.0),
    ("mismatch", 2.0),
    ("load", 2.0),
)


def draw_degraded(rng: np.random.Generator, base: str = "paper") -> Scenario:
    """One draw of the degraded training distribution (see the module docstring)."""
    s = get_scenario(base)
    kinds = [k for k, _ in MIX_KINDS]
    w = np.array([w for _, w in MIX_KINDS])
    kind = kinds[int(rng.choice(len(kinds), p=w / w.sum()))]
    if kind == "saturated":
        s = s.replace(actuator=Actuator(scale=s.actuator.scale, limit=(rng.uniform(100, 400), rng.uniform(50, 400))))
    elif kind == "noisy":
        ref = get_scenario(f"{base}-noisy").noise
        f = rng.uniform(0.5, 1.5)
        s = s.replace(
            noise=SensorNoise(eta_std=tuple(f * x for x in ref.eta_std), nu_std=tuple(f * x for x in ref.nu_std))
        )
    elif kind == "mismatch":
        s = s.replace(nominal=s.vessel.scaled_damping(float(rng.uniform(0.4, 0.8))))
    elif kind == "load":
        s = s.replace(disturbance=dataclasses.replace(s.disturbance, scale=s.disturbance.scale * rng.uniform(1.5, 4.5)))
    eta0 = np.asarray(s.eta0) + rng.uniform(-1, 1, 3) * (0.3, 0.5, 0.5)
    nu0 = np.asarray(s.nu0) + rng.uniform(-1, 1, 3) * (0.2, 0.3, 0.2)
    return s.replace(name=f"{base}-train-{kind}", eta0=tuple(eta0), nu0=tuple(nu0))


class ScenarioMix(gym.Wrapper):
    """At every reset, a scenario from ``draw`` with the env's ``np_random`` (seeded by the
    reset's ``seed``), passed to the env as ``options={"scenario": ...}``."""

    def __init__(self, env: gym.Env, draw: Callable[[np.random.Generator], Scenario] = draw_degraded) -> None:
        super().__init__(env)
        self.draw = draw

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:  # seed the env's generator first, then draw from it
            self.env.reset(seed=seed)
        scenario = self.draw(self.env.unwrapped.np_random)
        return self.env.reset(options={**(options or {}), "scenario": scenario})


class EpisodeCost(gym.Wrapper):
    """Adds ``info["episode_cost"]`` (Σ cost: steps outside the bounds) and ``info["env_return"]``
    (Σ of the env's own reward) at the end of each episode, for ``Monitor(info_keywords=...)``."""

    def reset(self, **kwargs):
        self._cost = 0.0
        self._ret = 0.0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._cost += float(info["cost"])
        self._ret += float(reward)
        if terminated or truncated:
            info = {**info, "episode_cost": self._cost, "env_return": self._ret}
        return obs, reward, terminated, truncated, info


class VecShaping(VecEnvWrapper):
    """Training reward ``r + b - w_m Σ_i clip((m_0 - m_i)/m_0, 0, 1) - w_a mean(a²)``; infos
    untouched except ``info["reward_shaping"]`` (the added term).  The alive bonus ``b`` makes
    survival worth more than an early termination when training with ``terminate_on_violation``
    (the env's reward is negative at every step)."""

    def __init__(
        self,
        venv: VecEnv,
        *,
        margin_threshold: float,
        margin_weight: float,
        action_weight: float,
        alive_bonus: float = 0.0,
    ) -> None:
        super().__init__(venv)
        self.bonus = float(alive_bonus)
        self.m0 = float(margin_threshold)
        self.w_m = float(margin_weight)
        self.w_a = float(action_weight)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        return self.venv.reset()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64)
        self.venv.step_async(actions)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        margins = np.stack([np.asarray(info["margin"], dtype=np.float64) for info in infos])
        term = self.bonus - self.w_m * np.clip((self.m0 - margins) / self.m0, 0.0, 1.0).sum(axis=1)
        term -= self.w_a * np.mean(np.clip(self._actions, -1, 1) ** 2, axis=1)
        for i, info in enumerate(infos):
            info["reward_shaping"] = float(term[i])
        return obs, (rewards + term).astype(np.float32), dones, infos


def make_base_env(
    scenario: str | Scenario = "paper",
    *,
    mix: str | None = None,
    max_episode_steps: int | None = None,
    terminate_on_violation: bool = False,
    monitor_file: str | None = None,
    monitor_append: bool = False,
) -> gym.Env:
    """A bare ``UnderactuatedUSV-v0`` (the scenario's horizon unless ``max_episode_steps``), with the
    scenario draws of ``mix`` (``None``, ``"degraded"`` or a name of :data:`agents.envs.mixes.MIXES`),
    episode cost, and a ``Monitor``."""
    kw: dict[str, Any] = {"terminate_on_violation": terminate_on_violation}
    if max_episode_steps is not None:
        kw["max_episode_steps"] = int(max_episode_steps)
    env = usv_gym.make(scenario, **kw)
    if mix == "degraded":
        base = scenario if isinstance(scenario, str) else "paper"
        env = ScenarioMix(env, lambda rng: draw_degraded(rng, base))
    elif mix is not None:
        if mix not in MIXES:
            raise ValueError(f"mix must be None, 'degraded' or one of {sorted(MIXES)}, got {mix!r}")
        env = ScenarioMix(env, MIXES[mix])
    env = EpisodeCost(env)
    return Monitor(
        env, filename=monitor_file, info_keywords=("episode_cost", "env_return"), override_existing=not monitor_append
    )


@dataclass(frozen=True)
class _Factory:
    """Picklable env factory (SubprocVecEnv needs one)."""

    kwargs: tuple

    def __call__(self) -> gym.Env:
        return make_base_env(**dict(self.kwargs))


def make_vec(
    n_envs: int, *, monitor_dir: str | None = None, monitor_append: bool = False, **kwargs: Any
) -> DummyVecEnv:
    """``DummyVecEnv`` of ``n_envs`` :func:`make_base_env` envs (monitor files ``<dir>/<rank>``)."""
    fns = []
    for rank in range(n_envs):
        mf = None if monitor_dir is None else f"{monitor_dir}/{rank}"
        fns.append(_Factory(tuple({**kwargs, "monitor_file": mf, "monitor_append": monitor_append}.items())))
    return DummyVecEnv(fns)


def make_eval_venv(
    scenarios: Sequence[str | Scenario],
    *,
    max_steps: int | None = None,
    render_mode: str | None = None,
    wrap: Callable[[int, gym.Env], gym.Env] | None = None,
) -> DummyVecEnv:
    """One bare env per scenario, never terminating on a violation, for the scenario's horizon
    (or ``max_steps``): the env every evaluation and :func:`agents.policies.load_agent` act in.

    Parameters
    ----------
    scenarios
        A scenario name or :class:`usv_gym.Scenario` per env.
    max_steps
        Cap on the steps per episode (the scenario's horizon if shorter).
    render_mode
        The bare env's ``render_mode`` (``"rgb_array"`` for a video).
    wrap
        ``wrap(i, env)`` returns env ``i`` wrapped (a recorder, a video): it sees the bare env's
        own observations and actions, under every wrapper an agent adds.
    """

    def factory(i: int, scen: Scenario) -> Callable[[], gym.Env]:
        steps = scen.horizon_steps if max_steps is None else min(int(max_steps), scen.horizon_steps)

        def make() -> gym.Env:
            env = usv_gym.make(scen, terminate_on_violation=False, max_episode_steps=steps, render_mode=render_mode)
            return env if wrap is None else wrap(i, env)

        return make

    return DummyVecEnv([factory(i, get_scenario(s)) for i, s in enumerate(scenarios)])

"""A native vector env: ``N`` vehicles stepped by one compiled call of the shared engine.

``gym.make_vec("UnderactuatedUSV-v0", num_envs=N, vectorization_mode="vector_entry_point")``
returns :class:`UnderactuatedUSVVectorEnv`.  It follows Gymnasium's next-step autoreset: the
step after an env ends resets it (its action is ignored; reward 0, not terminated).  Env ``i``
seeded with ``s`` produces the same trajectory as a single env reset with ``seed=s`` (with
``reset(seed=s)``, env ``i`` gets ``s + i``, as Gymnasium's own vector envs do).  ``info`` holds
arrays with a leading axis ``N`` (and Gymnasium's ``_key`` masks).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numba
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from usv_gym import validation as V
from usv_gym.core import (
    FAULTS,
    OBS_DIM,
    ControllerInput,
    Engine,
    RewardWeights,
)
from usv_gym.env import observation_bounds
from usv_gym.layout import (
    R_COST,
    R_E,
    R_E_END,
    R_EFFORT,
    R_ETA,
    R_ETA_END,
    R_ETAM,
    R_ETAM_END,
    R_FAULT,
    R_LOW,
    R_LOW_END,
    R_MARGIN,
    R_MARGIN_END,
    R_NU,
    R_NU_END,
    R_NUM,
    R_NUM_END,
    R_REF,
    R_REWARD,
    R_T,
    R_TAU,
    R_TAU_END,
    R_TRACK,
    R_UP,
    R_UP_END,
    R_VIOL,
    R_VIOLPEN,
    R_Z,
    R_Z_END,
)
from usv_gym.scenarios import Scenario, ScenarioSampler, get_scenario

__all__ = ["UnderactuatedUSVVectorEnv"]

_FAULT_NAMES = np.array([FAULTS[k] for k in sorted(FAULTS)], dtype=object)  # fault code -> info["fault"]


@numba.njit(cache=True)
def _step_outcome(rep, restarted, k, limit, terminate_on_violation, faults, terminated, truncated, reward):
    """Per env, from its fresh report row: the fault code, ``terminated`` (a fault, or a violation
    when the env terminates on one), ``truncated`` (at its step limit, not terminated) and the
    reward; an env that restarted this step instead of stepping gets 0, False, False, 0.  One
    pass over the rows (the report's columns are strided: a numpy expression per column reads
    all ``N`` rows again)."""
    for i in range(rep.shape[0]):
        if restarted[i]:
            faults[i] = 0
            terminated[i] = False
            truncated[i] = False
            reward[i] = 0.0
        else:
            f = np.int64(rep[i, R_FAULT])
            term = f != 0 or (rep[i, R_VIOL] > 0 and terminate_on_violation)
            faults[i] = f
            terminated[i] = term
            truncated[i] = k[i] >= limit[i] and not term
            reward[i] = rep[i, R_REWARD]


class UnderactuatedUSVVectorEnv(VectorEnv):
    """``num_envs`` copies of ``UnderactuatedUSV-v0`` in one engine (same arguments as the env,
    plus ``max_episode_steps``).  Each vehicle's episode is truncated at its scenario's horizon
    (``round(horizon / dt)`` steps), or at ``max_episode_steps`` if that comes first."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        scenario: str | Scenario = "paper",
        *,
        sampler: ScenarioSampler | bool | None = None,
        terminate_on_violation: bool = True,
        reward_weights: RewardWeights | None = None,
        max_speed: float = 100.0,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError("the vector env does not render; use the single env with render_mode='rgb_array'")
        if max_episode_steps is not None and (not isinstance(max_episode_steps, int) or max_episode_steps < 1):
            raise ValueError(f"max_episode_steps must be an int >= 1 or None, got {max_episode_steps!r}")
        self.base_scenario = get_scenario(scenario, **overrides)
        self.sampler = V.check_sampler(sampler)
        terminate_on_violation = V.check_bool("terminate_on_violation", terminate_on_violation)
        reward_weights = V.check_reward_weights(reward_weights)
        self.num_envs = num_envs
        self.terminate_on_violation = terminate_on_violation
        self.max_episode_steps = max_episode_steps
        self.render_mode = None
        self.engine = Engine([self.base_scenario] * num_envs, reward=reward_weights, max_speed=max_speed)
        self.single_action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        low, high = observation_bounds()
        self.single_observation_space = spaces.Box(low, high, (OBS_DIM,), np.float32)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self._rngs: list[np.random.Generator] | None = None
        self._done = np.zeros(num_envs, dtype=bool)
        #: Each vehicle's episode length in steps: its scenario's horizon, capped by max_episode_steps.
        self._horizon_steps = np.full(num_envs, self.base_scenario.horizon_steps, dtype=np.int64)

    # -- the documented path for controllers -------------------------------------------------------
    @property
    def scenarios(self) -> list[Scenario]:
        return self.engine.scenarios

    @property
    def rngs(self) -> list[np.random.Generator] | None:
        """Each env's generator (its ``np_random``); ``None`` before the first reset."""
        return self._rngs

    def controller_input(self) -> ControllerInput:
        """Measured ``t, η, ν`` and the last applied ``τ`` of every env (``ResetNeeded`` before
        the first reset: there is no measurement yet)."""
        if self._rngs is None:
            raise ResetNeeded("call reset() before reading the env's measurement (controller_input)")
        return self.engine.controller_input()

    # -- Gymnasium API ---------------------------------------------------------------------------
    def _reset_one(self, i: int, chosen: Scenario | None) -> None:
        assert self._rngs is not None  # seeded by the first reset, before any vehicle restarts
        scen = self.base_scenario
        if chosen is not None:
            scen = chosen
        elif self.sampler is not None:
            scen = self.sampler.sample(self._rngs[i])
        self.engine.reset_vehicle(i, scen, self._rngs[i], fresh=False)
        self._horizon_steps[i] = scen.horizon_steps

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        n = self.num_envs
        # Everything is checked before the generators are touched: a refused reset changes nothing.
        options = V.check_reset_options(options)
        chosen = get_scenario(options["scenario"]) if "scenario" in options else None
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(
            seed, (int, np.integer, np.bool_, float, np.floating, str, bytes)
        ):  # one seed: env i gets seed + i
            first = V.check_seed(seed)
            seeds = [None if first is None else first + i for i in range(n)]
        else:
            try:
                seeds = list(seed)
            except TypeError:
                raise ValueError(f"reset(seed=...) needs an int, None or {n} seeds, got {seed!r}") from None
            if len(seeds) != n:
                raise ValueError(f"reset(seed=...) needs {n} seeds, got {len(seeds)}")
            seeds = [V.check_seed(s, "reset(seed=...) seeds") for s in seeds]
        if self._rngs is None:
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        else:
            for i, s in enumerate(seeds):
                if s is not None:
                    self._rngs[i] = seeding.np_random(s)[0]
        self.engine.obs = self.engine.obs.copy()
        self.engine.rep = self.engine.rep.copy()
        for i in range(n):
            self._reset_one(i, chosen)
        self._done[:] = False
        obs, rep = self.engine.report()
        return obs.copy(), self._infos(rep, np.zeros(n, dtype=np.int64))

    def step(self, actions):
        if self._rngs is None:
            raise ResetNeeded("call reset() before step()")
        a = V.check_action(actions, self.num_envs, clip=False)  # the kernel clips
        rngs = self._rngs
        return self.step_with(lambda active: self.engine.step(a, rngs, active=active))

    def step_with(self, advance: Callable[[np.ndarray | None], tuple[np.ndarray, np.ndarray]]):
        """:meth:`step` with the engine advanced by ``advance(active) -> (obs, rep)`` instead of
        ``engine.step(actions, ...)``: the autoresets, termination, truncation, rewards and infos
        are those of :meth:`step`.  A closed loop fusing the controller into the engine's compiled
        step (``baselines.closed_loop``) steps the env through this; ``active`` is the mask of
        vehicles that step (the others restart), or ``None`` when all of them step, and
        ``advance`` draws from :attr:`rngs`."""
        if self._rngs is None:
            raise ResetNeeded("call reset() before step()")
        # Next-step autoreset: the envs that ended last step restart now instead of stepping.
        restarted = self._done.copy()
        for i in np.flatnonzero(restarted):
            self._reset_one(int(i), None)
        # ``None`` when every vehicle steps: the engine then writes every row of fresh buffers
        # instead of copying the last ones first (the same numbers, without the copy).
        obs, rep = advance(~restarted if restarted.any() else None)
        limit = self._horizon_steps
        if self.max_episode_steps is not None:
            limit = np.minimum(limit, self.max_episode_steps)
        n = self.num_envs
        faults = np.empty(n, dtype=np.int64)
        terminated = np.empty(n, dtype=np.bool_)
        truncated = np.empty(n, dtype=np.bool_)
        reward = np.empty(n)
        _step_outcome(rep, restarted, self.engine.k, limit, self.terminate_on_violation, faults, terminated,
                      truncated, reward)  # fmt: skip
        self._done = terminated | truncated
        return obs, reward, terminated, truncated, self._infos(rep, faults)

    def reset_done(self) -> tuple[np.ndarray, np.ndarray]:
        """Reset, now, the envs that ended on the last step (same-step autoreset, which SB3's
        ``VecEnv`` contract wants); returns ``(indices, their new observations)``."""
        idx = np.flatnonzero(self._done)
        if idx.size:
            self.engine.obs = self.engine.obs.copy()
            self.engine.rep = self.engine.rep.copy()
            for i in idx:
                self._reset_one(int(i), None)
            self._done[idx] = False
        return idx, self.engine.obs[idx].copy()

    def _infos(self, rep: np.ndarray, faults: np.ndarray) -> dict[str, Any]:
        # Columns of the report rows: the engine hands out a fresh ``rep`` every step and reset,
        # so these views are never overwritten (no copies needed).
        info: dict[str, Any] = {
            "t": rep[:, R_T],
            "state": {"eta": rep[:, R_ETA:R_ETA_END], "nu": rep[:, R_NU:R_NU_END]},
            "measurement": {"eta": rep[:, R_ETAM:R_ETAM_END], "nu": rep[:, R_NUM:R_NUM_END]},
            "reference": {
                "eta_d": rep[:, R_REF : R_REF + 3],
                "deta_d": rep[:, R_REF + 3 : R_REF + 6],
                "ddeta_d": rep[:, R_REF + 6 : R_REF + 9],
            },
            "bounds": {"low": rep[:, R_LOW:R_LOW_END], "up": rep[:, R_UP:R_UP_END]},
            "error": rep[:, R_E:R_E_END],
            "margin": rep[:, R_MARGIN:R_MARGIN_END],
            "z": rep[:, R_Z:R_Z_END],
            "violation": rep[:, R_VIOL] > 0,
            "cost": rep[:, R_COST],
            "fault": _FAULT_NAMES[faults],
            "tau": rep[:, R_TAU:R_TAU_END],
            "reward_tracking": rep[:, R_TRACK],
            "reward_effort": rep[:, R_EFFORT],
            "reward_violation": rep[:, R_VIOLPEN],
        }
        mask = np.ones(self.num_envs, dtype=bool)
        for k in list(info):
            info[f"_{k}"] = mask
        return info

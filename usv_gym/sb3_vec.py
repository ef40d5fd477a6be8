"""Stable-Baselines3's ``VecEnv`` over the native vector env, so SB3 trains on it directly.

SB3 resets an env in the same step it ends (the last observation goes to
``infos[i]["terminal_observation"]``, a time-limit end sets ``infos[i]["TimeLimit.truncated"]``);
the native env resets on the next step, so this adapter asks it to reset the ended envs at once
(:meth:`UnderactuatedUSVVectorEnv.reset_done`).  ``env_method("controller_input")`` and
``get_attr("scenario")`` answer per env, so the reference controllers and the residual wrapper
read it like any SB3 ``VecEnv``.

>>> import usv_gym
>>> venv = usv_gym.make_sb3_vec(4, seed=0)
>>> venv.reset().shape
(4, 21)
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from usv_gym.core import ControllerInput
from usv_gym.info import LazyInfo
from usv_gym.validation import check_action, check_seed
from usv_gym.vector_env import UnderactuatedUSVVectorEnv

__all__ = ["SB3VectorAdapter", "make_sb3_vec"]

_PER_ENV_INFO = ("t", "error", "margin", "z", "violation", "cost", "fault", "tau",
                 "reward_tracking", "reward_effort", "reward_violation")  # fmt: skip


_ENV_INFO_KEYS = frozenset(_PER_ENV_INFO) | {"measurement", "state"}


def _env_info(info: dict[str, Any], i: int, extra: dict[str, np.ndarray] | None) -> dict[str, Any]:
    """Env ``i``'s info from the vector env's ``info`` columns (rows are views of the step's
    fresh arrays)."""
    d: dict[str, Any] = {k: info[k][i] for k in _PER_ENV_INFO}
    d["measurement"] = {"eta": info["measurement"]["eta"][i], "nu": info["measurement"]["nu"][i]}
    d["state"] = {"eta": info["state"]["eta"][i], "nu": info["state"]["nu"][i]}
    for k, v in (extra or {}).items():
        d[k] = v[i]
    return d


class SB3VectorAdapter(VecEnv):
    """SB3 ``VecEnv`` view of an :class:`UnderactuatedUSVVectorEnv` (same vehicles, same seeds)."""

    def __init__(self, venv: UnderactuatedUSVVectorEnv, seed: int | None = None) -> None:
        if not isinstance(venv, UnderactuatedUSVVectorEnv):
            raise ValueError(f"SB3VectorAdapter needs an UnderactuatedUSVVectorEnv, got {type(venv).__name__}")
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._seed = check_seed(seed, "seed")
        self._actions: np.ndarray | None = None

    # The native protocol, so a controller reads the batch in one call (not env by env).
    def controller_input(self) -> ControllerInput:
        return self.venv.controller_input()

    @property
    def scenarios(self) -> list:
        return self.venv.scenarios

    def reset(self) -> np.ndarray:
        obs, _ = self.venv.reset(seed=self._seed)
        self._seed = None  # later resets continue each env's generator
        return obs

    def seed(self, seed: int | None = None) -> Sequence[None | int]:
        seed = self._seed = check_seed(seed, "seed")
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def step_async(self, actions: np.ndarray) -> None:
        # Checked here, not reshaped: a (2, N) batch is refused rather than silently transposed.
        self._actions = check_action(actions, self.num_envs, clip=False)

    def step_wait(self):
        return self.finish_step(self.venv.step(self._actions))

    def finish_step(self, result: tuple, extra: dict[str, np.ndarray] | None = None) -> tuple:
        """SB3's ``(obs, rewards, dones, infos)`` from the native env's step ``result``: the
        per-env infos (with a row of each ``extra`` array under its key), and the ended envs
        reset at once (their last observation in the info)."""
        obs, reward, term, trunc, info = result
        dones = term | trunc
        # Per-env dicts are SB3's contract; each is built only when something reads it (SB3 asks
        # every info for "episode" and "is_success" every step, which needs no building).
        keys = _ENV_INFO_KEYS | frozenset(extra or ())
        infos: list[dict[str, Any]] = [LazyInfo(partial(_env_info, info, i, extra), keys) for i in range(len(obs))]
        if dones.any():
            idx, new_obs = self.venv.reset_done()
            for j, i in enumerate(idx):
                infos[i]["terminal_observation"] = obs[i].copy()
                infos[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
                obs[i] = new_obs[j]
        return obs, reward.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if attr_name == "scenario":
            return [self.venv.scenarios[i] for i in self._indices(indices)]
        return [getattr(self.venv, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError(f"the native vector env shares its attributes; cannot set {attr_name!r} per env")

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        idx = self._indices(indices)
        if method_name == "controller_input":
            ci = self.venv.controller_input()
            return [ControllerInput(*(f[i : i + 1] for f in ci)) for i in idx]
        raise AttributeError(f"env_method({method_name!r}) is not available on the native vector env")

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]


def make_sb3_vec(num_envs: int, *, seed: int | None = None, **kwargs: Any) -> SB3VectorAdapter:
    """``gym.make_vec(..., vectorization_mode="vector_entry_point")`` wrapped for SB3."""
    import usv_gym

    venv = gym.make_vec(usv_gym.ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)
    assert isinstance(venv, UnderactuatedUSVVectorEnv)  # the registered vector entry point, unwrapped
    return SB3VectorAdapter(venv, seed=seed)

"""Saving and loading trained agents: ``model.zip``, ``vecnormalize.pkl`` and ``meta.json`` in one
directory.

``meta.json`` says how to rebuild the env the agent acts in (algo, env id, reference controller
and residual settings), so :func:`load_agent` can wrap a bare vec env the same way training did
and check that the spaces agree before anything is loaded into it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from gymnasium import spaces
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

__all__ = [
    "ALGO_CLASSES",
    "MODEL_FILE",
    "VECNORM_FILE",
    "META_FILE",
    "save_agent",
    "load_agent",
    "check_spaces",
    "read_meta",
]

ALGO_CLASSES: dict[str, type[BaseAlgorithm]] = {"sac": SAC, "ppo": PPO, "td3": TD3}
MODEL_FILE = "model.zip"
VECNORM_FILE = "vecnormalize.pkl"
META_FILE = "meta.json"


#: Algorithm classes built on SB3's, recorded in ``meta.json`` as ``algo_class`` by ``agents.train``.
EXTENDED_CLASSES = {"agents.lagrangian.LagrangianPPO": ("agents.lagrangian", "LagrangianPPO")}


def model_class(meta: dict[str, Any]) -> type[BaseAlgorithm]:
    """The class that loads the model of ``meta``: an extended class (``algo_class``) or the algo's."""
    ext = EXTENDED_CLASSES.get(meta.get("algo_class", ""))
    if ext is not None:
        import importlib

        return getattr(importlib.import_module(ext[0]), ext[1])
    return ALGO_CLASSES[meta["algo"]]


def read_meta(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    meta_path = path / META_FILE
    if not meta_path.exists():
        raise ValueError(f"{path}: no {META_FILE}; is this an agent directory written by agents.train?")
    return json.loads(meta_path.read_text())


def check_spaces(where: str, model_obs: spaces.Space, model_act: spaces.Space, env: VecEnv) -> None:
    """``ValueError`` naming both spaces when the model's observation or action space differs from
    the env's."""
    if model_obs != env.observation_space:
        raise ValueError(
            f"{where}: the model's observation space {model_obs} does not match the env's observation space "
            f"{env.observation_space}"
        )
    if model_act != env.action_space:
        raise ValueError(
            f"{where}: the model's action space {model_act} does not match the env's action space {env.action_space}"
        )


def save_agent(model: BaseAlgorithm, out: str | Path, *, meta: dict[str, Any]) -> Path:
    """Write ``model.zip``, ``vecnormalize.pkl`` (when the model's env is normalised) and
    ``meta.json`` into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / MODEL_FILE)
    venv = model.get_env()
    if isinstance(venv, VecNormalize):
        venv.save(str(out / VECNORM_FILE))
    (out / META_FILE).write_text(json.dumps(meta, indent=2, sort_keys=True, default=str) + "\n")
    return out


def load_agent(
    path: str | Path, venv: VecEnv, *, training: bool = False, attach: bool = False
) -> tuple[BaseAlgorithm, VecEnv]:
    """The model in ``path`` and the env it acts in: ``venv`` (bare ``UnderactuatedUSV-v0`` envs)
    wrapped as in training (residual composition, then the saved ``VecNormalize`` statistics,
    frozen unless ``training``).  Raises ``ValueError`` naming both spaces if they do not match.
    ``attach`` also sets that env as the model's env (to continue training; any number of envs)."""
    from agents.residual import ResidualVecEnv

    path = Path(path)
    meta = read_meta(path)
    algo = meta.get("algo")
    if algo not in ALGO_CLASSES:
        raise ValueError(f"{path}: meta.json algo = {algo!r} is invalid: expected one of {sorted(ALGO_CLASSES)}")
    model_file = Path(meta.get("model_file", MODEL_FILE))
    model_file = model_file if model_file.is_absolute() else path / model_file
    cls = model_class(meta)
    model = cls.load(model_file, device="cpu")
    env: VecEnv = venv
    if meta.get("controller"):
        env = ResidualVecEnv(env, meta["controller"], **meta.get("residual_kwargs", {}))
    check_spaces(str(path), model.observation_space, model.action_space, env)
    vn_file = path / meta.get("vecnormalize_file", VECNORM_FILE)
    if vn_file.exists():
        env = VecNormalize.load(str(vn_file), env)
        env.training = training
        if not training:
            env.norm_reward = False
    if attach:
        model = cls.load(model_file, env=env, device="cpu")
    return model, env

"""An agent directory as a policy and the env it acts in: the files checked by
:mod:`agents.format`, the augmentations rebuilt (:mod:`agents.envs.augmentations`), the residual
composition around its base controller, the saved normalisation.

Nothing in the directory is executed: it is JSON and numpy arrays, all checked before anything
is built; any problem raises :class:`agents.format.AgentFileError` naming the file and field.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from agents.envs import augmentations as aug
from agents.envs.build import make_eval_venv
from agents.envs.residual import ResidualVecEnv
from agents.format import (
    BASE_DIR,
    MANIFEST_FILE,
    AgentFileError,
    build_policy,
    read_manifest,
    read_meta,
    read_normalization,
    resolve_agent_dir,
)
from agents.policies.agent_controller import AgentController
from usv_gym.scenarios import Scenario

__all__ = ["load_agent", "verify_agent", "check_spaces", "wrap_env", "augmentations_of", "trained_scenario"]


def augmentations_of(path: Path, m: dict[str, Any]) -> list[aug.Augmentation]:
    """The augmentations of the manifest ``m`` of ``path``, each checked by its kind's schema."""
    try:
        return aug.parse(m["augmentations"], m["augmentation_fields"])
    except ValueError as exc:
        raise AgentFileError(f"{path / MANIFEST_FILE}: field {exc}") from None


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


def wrap_env(path: Path, m: dict[str, Any], venv: VecEnv, augmentations: list[aug.Augmentation]) -> VecEnv:
    """``venv`` as the agent of ``path`` saw it in training: the residual composition around its
    base controller (a trained base from ``path/base``), then each augmentation in order."""
    if not isinstance(venv, VecEnv):
        raise ValueError(f"{path}: agents act in an SB3 VecEnv of UnderactuatedUSV-v0 envs, got {type(venv).__name__}")
    env: VecEnv = venv
    if m["controller"]:
        kwargs = dict(m["residual_kwargs"])
        controller: Any = m["controller"]
        if controller == "agent":  # its base travels with it, in its own subdirectory
            controller, kwargs["controller_kwargs"] = AgentController, {"path": str(path / BASE_DIR)}
        try:
            env = ResidualVecEnv(env, controller, **kwargs)
        except ValueError as exc:
            if "needs an UnderactuatedUSV-v0 env" in str(exc):
                raise ValueError(f"{path}: {exc}") from None
            raise AgentFileError(f"{path / MANIFEST_FILE}: field 'residual_kwargs' is invalid ({exc})") from None
    return aug.wrap_env(env, augmentations)


def _normalize(path: Path, m: dict[str, Any], env: VecEnv, training: bool) -> VecEnv:
    arrays = read_normalization(path, m)
    if arrays is None:
        return env
    norm = m["normalization"]
    vn = VecNormalize(
        env,
        training=training,
        norm_obs=norm["norm_obs"],
        norm_reward=norm["norm_reward"] and training,
        clip_obs=float(norm["clip_obs"]),
        clip_reward=float(norm["clip_reward"]),
        gamma=float(norm["gamma"]),
        epsilon=float(norm["epsilon"]),
    )
    vn.obs_rms.mean, vn.obs_rms.var = arrays["obs_mean"], arrays["obs_var"]
    vn.obs_rms.count = float(arrays["obs_count"])
    vn.ret_rms.mean, vn.ret_rms.var = arrays["ret_mean"], arrays["ret_var"]
    vn.ret_rms.count = float(arrays["ret_count"])
    return vn


def verify_agent(path: str | Path) -> dict[str, Any]:
    """Every check of :func:`load_agent` that needs no env (manifest, hashes, augmentations,
    weights, reference actions, normalisation arrays); returns the checked manifest."""
    path = Path(path)
    m = read_manifest(path)
    augmentations_of(path, m)
    build_policy(path, m)
    read_normalization(path, m)
    return m


def trained_scenario(path: str | Path) -> str | None:
    """The scenario the agent of ``path`` was trained on, as its training record says
    (``meta.json``: ``config.env_kwargs.scenario``, the base of its training mix), or ``None``
    when the record names none (an agent converted from your own SB3 files, say)."""
    try:
        path = resolve_agent_dir(path)
    except ValueError:
        path = Path(path)
    meta = read_meta(path)
    config = meta.get("config")
    env_kwargs = config.get("env_kwargs") if isinstance(config, dict) else None
    scenario = env_kwargs.get("scenario") if isinstance(env_kwargs, dict) else None
    return scenario if isinstance(scenario, str) and scenario else None


def load_agent(
    path: str | Path,
    venv: VecEnv | None = None,
    *,
    scenario: str | Scenario | None = None,
    n_envs: int = 1,
    max_steps: int | None = None,
    training: bool = False,
    trust: bool = False,
) -> tuple[Any, VecEnv]:
    """The policy in ``path`` and the env it acts in, wrapped as in training (residual
    composition, augmentations, then the saved ``VecNormalize`` statistics, frozen unless
    ``training``).

    Parameters
    ----------
    path
        An agent directory, or the name of a shipped agent (``"lagppo-residual-mbc-paper"``).
    venv
        An SB3 ``VecEnv`` of bare ``UnderactuatedUSV-v0`` envs to act in.  ``None`` (the default)
        builds one: ``n_envs`` envs of ``scenario`` as the evaluation builds them
        (:func:`agents.envs.build.make_eval_venv`: no termination on a violation, the scenario's
        horizon or ``max_steps``).
    scenario
        A scenario name or :class:`usv_gym.Scenario`, when ``venv`` is ``None``; by default the
        scenario the agent was trained on (:func:`trained_scenario`).
    n_envs, max_steps
        The number of envs and the cap on their episode steps, when ``venv`` is ``None``.
    training
        Keep updating the normalisation statistics (and normalise rewards) as in training.
    trust
        Refused here: see below.

    Returns
    -------
    tuple
        ``(policy, env)``; ``policy.predict(obs, deterministic=True)`` is SB3's.  Seed the env with
        ``env.seed(s)`` before ``env.reset()`` (env ``i`` gets ``s + i``).

    Raises
    ------
    agents.format.AgentFileError
        Any problem with the directory, naming the file and field.
    ValueError
        A space mismatch (naming both spaces), an unknown scenario (naming it), no ``scenario``
        when the agent's record names none, or both ``venv`` and ``scenario``.

    Notes
    -----
    Nothing in the directory is executed (see :mod:`agents.format.manifest`).
    Stable-Baselines3's own ``model.zip`` and ``vecnormalize.pkl`` are pickles, which run any code
    they contain: they load only through :func:`agents.training.sb3_files.load_sb3_agent`, for
    files you made yourself (``trust=True`` here says where).

    Examples
    --------
    >>> policy, env = load_agent("lagppo-residual-mbc-paper", scenario="paper", max_steps=10)  # doctest: +SKIP
    >>> env.seed(10**9); obs = env.reset()  # doctest: +SKIP
    >>> actions, _ = policy.predict(obs, deterministic=True)  # doctest: +SKIP
    """
    if trust:
        raise ValueError(
            "trusted Stable-Baselines3 files (pickles) load with agents.training.sb3_files."
            "load_sb3_agent(path, venv), only for files you made yourself"
        )
    if venv is not None and scenario is not None:
        raise ValueError("load_agent: give either venv or scenario=, not both (scenario= builds the venv)")
    try:  # a shipped agent by name too
        path = resolve_agent_dir(path)
    except ValueError:
        path = Path(path)  # read_manifest names what is missing
    m = read_manifest(path)
    augmentations = augmentations_of(path, m)
    policy = build_policy(path, m)
    if venv is None:
        if isinstance(n_envs, bool) or not isinstance(n_envs, int) or n_envs < 1:
            raise ValueError(f"load_agent: n_envs must be an integer >= 1, got {n_envs!r}")
        if scenario is None:
            scenario = trained_scenario(path)
            if scenario is None:
                raise ValueError(f"{path}: its training record names no scenario; pass scenario= (a scenario "
                                 "name such as 'paper', or a usv_gym.Scenario)")  # fmt: skip
        venv = make_eval_venv([scenario] * n_envs, max_steps=max_steps)
    env = wrap_env(path, m, venv, augmentations)
    try:
        check_spaces(f"{path / MANIFEST_FILE}: fields 'observation_space'/'action_space'", m["observation_space"],
                     m["action_space"], env)  # fmt: skip
    except ValueError as exc:
        raise AgentFileError(str(exc)) from None
    return aug.wrap_policy(policy, augmentations), _normalize(path, m, env, training)

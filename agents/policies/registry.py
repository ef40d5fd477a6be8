"""Reference controllers by name, for the residual envs and every command line.

========================  =================================================================
name                      controller
========================  =================================================================
``"mbc"``, ``"annc"``     the paper's controllers (:data:`baselines.CONTROLLERS`)
``"nmpc"``                the honest nonlinear MPC (needs the ``mpc`` extra); ``"nmpc-oracle"``
                          its privileged variant
``"agent"``               a trained agent of the bare env, ``controller_kwargs={"path": DIR}``
                          (:class:`agents.policies.agent_controller.AgentController`)
``"pkg.mod:Factory"``     your own, called as ``Factory(env, **controller_kwargs)``
========================  =================================================================

The residual wrappers below (:mod:`agents.envs.residual`) take a controller object or factory;
this module is where the names above are resolved, so the mechanism stays unaware of what is
registered above it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from stable_baselines3.common.vec_env import VecEnv

import usv_gym
from agents.envs.residual import DEFAULT_SCALE_FRACTION, ResidualVecEnv, ResidualWrapper
from agents.policies.agent_controller import AgentController
from baselines import CONTROLLERS
from usv_gym.scenarios import Scenario

__all__ = ["NAMES", "resolve_controller", "make_residual_env", "make_residual_vec_env"]

#: The names :func:`resolve_controller` knows besides ``"pkg.mod:Factory"``.
NAMES = (*CONTROLLERS, "agent")


def resolve_controller(controller: Any) -> Any:
    """``controller`` as the residual wrappers take it: ``"agent"`` becomes
    :class:`AgentController`; every other name, factory or object is passed through (the
    wrappers resolve ``baselines.CONTROLLERS`` names and import strings themselves)."""
    if isinstance(controller, str) and controller.lower() == "agent":
        return AgentController
    return controller


def _agent_kwargs(controller: Any, kwargs: dict | None) -> dict | None:
    if controller is AgentController and (not kwargs or "path" not in kwargs):
        raise ValueError("controller 'agent' needs controller_kwargs={'path': <trained agent directory>}")
    return kwargs


def make_residual_vec_env(venv: VecEnv, controller: Any = "mbc", *, controller_kwargs: dict | None = None,
                          **kwargs: Any) -> ResidualVecEnv:  # fmt: skip
    """:class:`ResidualVecEnv` around ``venv`` with ``controller`` resolved by name."""
    ctrl = resolve_controller(controller)
    return ResidualVecEnv(venv, ctrl, controller_kwargs=_agent_kwargs(ctrl, controller_kwargs), **kwargs)


def make_residual_env(
    controller: Any = "mbc",
    scenario: str | Scenario = "paper",
    *,
    scale: Sequence[float] | None = None,
    saturation: Sequence[float] | None = None,
    scale_fraction: float = DEFAULT_SCALE_FRACTION,
    controller_kwargs: dict | None = None,
    presaturate: bool = False,
    **env_kwargs: Any,
) -> ResidualWrapper:
    """Entry point of the registered residual ids: ``usv_gym.make(scenario, **env_kwargs)`` (the
    scenario's horizon as time limit) wrapped in :class:`ResidualWrapper` around ``controller``
    (resolved by name)."""
    ctrl = resolve_controller(controller)
    env = usv_gym.make(scenario, **env_kwargs)
    return ResidualWrapper(
        env, ctrl, scale=scale, saturation=saturation, scale_fraction=scale_fraction,
        controller_kwargs=_agent_kwargs(ctrl, controller_kwargs), presaturate=presaturate,
    )  # fmt: skip

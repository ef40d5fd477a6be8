"""Your own policy: any object with Stable-Baselines3's
``predict(observation, state=None, episode_start=None, deterministic=True) -> (actions, state)``
acting on the bare env's observation (a batch of shape ``(N, 21)``).

On the command line it is named by ``package.module:factory``, where ``factory(venv)`` (or
``factory()``) returns the policy; ``venv`` is the SB3 ``VecEnv`` the policy will act on, so a
controller can read it through ``baselines.read_env`` as MBC and ANNC do.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

from agents.envs.custom import load_object

__all__ = ["policy_factory"]


def _takes_an_argument(fn: Callable) -> bool:
    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):
        return True
    required = [p for p in params if p.default is p.empty and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    return bool(required) or any(p.kind is p.VAR_POSITIONAL for p in params)


def policy_factory(spec: str | Callable | Any) -> Callable[[Any], Any]:
    """``venv -> policy`` for an import string, a factory, or a policy object itself."""
    obj = load_object(spec, what="policy") if isinstance(spec, str) else spec
    if hasattr(obj, "predict") and not isinstance(obj, type):
        return lambda venv: obj
    if not callable(obj):
        raise ValueError(f"policy = {spec!r} is invalid: expected an object with predict() or a factory returning one")
    call_with_env = _takes_an_argument(obj)

    def build(venv):
        policy = obj(venv) if call_with_env else obj()
        if not callable(getattr(policy, "predict", None)):
            raise ValueError(f"policy = {spec!r} is invalid: the factory returned {policy!r}, which has no predict()")
        return policy

    return build

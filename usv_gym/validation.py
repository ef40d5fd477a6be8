"""The one validation of what enters the env family: actions, observations, reset options and the
env arguments, shared by the single env, the native vector env, its SB3 adapter, the residual
wrappers and the reference controllers, so the same bad input gets the same ``ValueError``
(same wording) whichever entry point it reaches.

Every check runs *before* anything changes: a refused call leaves the state, the random
generators included, exactly as it was.

>>> check_action([0.5, 2.0])
array([0.5, 1. ])
>>> check_action([[0.0, 0.0]], n=2)
Traceback (most recent call last):
...
ValueError: action must have shape (2, 2), got shape (1, 2): [[0.0, 0.0]]
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

import numpy as np

from usv_gym.kernels import all_finite

if TYPE_CHECKING:  # for the annotations; at run time each check imports its class when called, as before
    from usv_gym.core import RewardWeights
    from usv_gym.scenarios import ScenarioSampler

__all__ = [
    "RESET_OPTIONS",
    "check_action",
    "check_observation",
    "check_episode_start",
    "check_reset_options",
    "check_sampler",
    "check_reward_weights",
    "check_bool",
    "check_seed",
]

#: The keys ``reset(options=...)`` understands: ``scenario`` (a name or a ``Scenario``) for
#: that episode.  Any other key is refused rather than ignored.
RESET_OPTIONS = ("scenario",)


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 200 else text[:197] + "..."


def _real_array(what: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` as an array of real numbers of ``shape`` (no reshaping, no dtype guessing)."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged nested sequences
        raise ValueError(f"{what} must be real numbers with shape {shape}, got {_short(value)}") from exc
    if raw.dtype.kind not in "fiu":  # bools, complex numbers, strings and objects are refused
        raise ValueError(f"{what} must be real numbers with shape {shape}, got dtype {raw.dtype}: {_short(value)}")
    if raw.shape != shape:
        raise ValueError(f"{what} must have shape {shape}, got shape {raw.shape}: {_short(value)}")
    return raw


def check_action(action: Any, n: int | None = None, *, clip: bool = True) -> np.ndarray:
    """``action`` as float64 of shape ``(2,)`` (``n`` is None) or ``(n, 2)``, clipped to [-1, 1]
    unless ``clip`` is False; ``ValueError`` for NaN/inf, a wrong shape (never reshaped), booleans,
    complex numbers, strings or objects."""
    shape = (2,) if n is None else (n, 2)
    raw = _real_array("action", action, shape)
    if n is None:  # the single env's case, on two Python floats (no array temporaries)
        a0, a1 = float(raw[0]), float(raw[1])
        if not (math.isfinite(a0) and math.isfinite(a1)):
            raise ValueError(f"action must be finite, got {_short(action)}")
        if not clip:
            return np.array([a0, a1])
        return np.array([min(max(a0, -1.0), 1.0), min(max(a1, -1.0), 1.0)])
    a = np.ascontiguousarray(raw, dtype=np.float64)
    finite = np.isfinite(a)
    if not finite.all():
        bad = np.flatnonzero(~finite.all(axis=1)).tolist()
        raise ValueError(f"action must be finite; envs {bad} got {a[bad].tolist()}")
    return np.clip(a, -1.0, 1.0) if clip else a


_F32 = np.dtype(np.float32)


def check_observation(observation: Any, n: int, dim: int) -> np.ndarray:
    """An observation for ``n`` vehicles of ``dim`` elements: shape ``(dim,)`` (only when ``n`` is
    1) or ``(n, dim)``, real and finite; returned as float32 ``(n, dim)``."""
    if type(observation) is np.ndarray and observation.dtype is _F32:
        # An env's own observation (the common case): the same checks as below, on the array as is.
        shape = observation.shape
        if shape == (dim,) and n == 1:
            if not all_finite(observation):  # one compiled loop: no temporary array, no reduction call
                raise ValueError(f"observation must be finite, got {_short(observation)}")
            return observation[None]
        if shape == (n, dim):
            if not np.isfinite(observation).all():
                raise ValueError(f"observation must be finite, got {_short(observation)}")
            return observation
    shape = (dim,) if n == 1 and np.ndim(observation) == 1 else (n, dim)
    try:
        raw = _real_array("observation", observation, shape)
    except ValueError as exc:
        if n == 1 and "must have shape" in str(exc):  # name both shapes a single env accepts
            got = np.shape(observation)
            raise ValueError(
                f"observation must have shape ({dim},) or (1, {dim}) on a single env, got shape {got}"
            ) from None
        raise
    obs = np.asarray(raw, dtype=np.float32).reshape(n, dim)
    if not np.isfinite(obs).all():
        raise ValueError(f"observation must be finite, got {_short(observation)}")
    return obs


def check_episode_start(episode_start: Any, n: int) -> np.ndarray | None:
    """``episode_start`` as a bool array ``(n,)`` (a scalar counts for one vehicle), or None."""
    if episode_start is None:
        return None
    raw = np.asarray(episode_start)
    if raw.dtype.kind not in "biu" or raw.size != n or raw.ndim > 1:
        raise ValueError(f"episode_start must be {n} booleans, got {_short(episode_start)}")
    if raw.dtype.kind != "b" and not np.isin(raw, (0, 1)).all():
        raise ValueError(f"episode_start must be {n} booleans, got {_short(episode_start)}")
    return raw.astype(np.bool_).reshape(n)


def check_reset_options(options: Any, allowed: Iterable[str] = RESET_OPTIONS) -> dict:
    """``options`` as a dict (None gives ``{}``); an unknown key raises instead of being ignored."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise ValueError(f"reset options must be a dict or None, got {_short(options)}")
    allowed = tuple(allowed)
    unknown = sorted(str(k) for k in options if k not in allowed)
    if unknown:
        raise ValueError(f"reset options {unknown} are not understood; the known keys are {list(allowed)}")
    return options


def check_seed(seed: Any, what: str = "reset(seed=...)") -> int | None:
    """``seed`` as a Python int (numpy integers accepted) or None; a bool, a negative number, a
    float or anything else raises ``ValueError`` naming the value, the same at every entry point
    (Gymnasium's own check raises its ``Error`` for some of these and accepts none of numpy's)."""
    if seed is None:
        return None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"{what} must be a non-negative int or None, got {_short(seed)} ({type(seed).__name__})")
    return int(seed)


def check_bool(name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be a bool, got {_short(value)}")
    return bool(value)


def check_sampler(sampler: Any) -> ScenarioSampler | None:
    """A ``ScenarioSampler``, ``True`` (the default sampler) or ``None``/``False`` (no sampler)."""
    from usv_gym.scenarios import ScenarioSampler

    if sampler is True:
        return ScenarioSampler()
    if sampler is None or sampler is False:
        return None
    if not isinstance(sampler, ScenarioSampler):
        raise ValueError(f"sampler must be a ScenarioSampler, True or None, got {_short(sampler)}")
    return sampler


def check_reward_weights(weights: Any) -> RewardWeights:
    """A ``RewardWeights`` (None gives the defaults)."""
    from usv_gym.core import RewardWeights

    if weights is None:
        return RewardWeights()
    if not isinstance(weights, RewardWeights):
        raise ValueError(f"reward_weights must be a RewardWeights, got {_short(weights)}")
    return weights

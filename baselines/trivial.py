"""The cheap baselines a learned policy must beat before it is worth anything.

* :class:`ZeroAction` applies no force: the hull drifts under the load, and its cost says how
  much of a task the disturbance alone decides.
* :class:`ScaledController` applies a reference controller's action multiplied by a constant
  ``factor`` (``MBC x 0.8`` in the benchmark): a one-number detuning of the paper's law.  Where it
  beats the law itself (the strongly loaded or mismatched scenarios, whose aggressive transients
  overshoot), a learned residual that merely matches it has learned a gain, not a policy.

Both speak SB3's ``predict`` over the same env types as the paper's controllers, and the scaled
controller's state is the base controller's own, which reads the force actually applied (the
scaled one) through :func:`baselines.policy.read_env`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from baselines.policy import checked_read, make_reader

__all__ = ["ZeroAction", "ScaledController", "MBCScaled"]


class ZeroAction:
    """``τ = 0`` on every vehicle: the uncontrolled hull under the scenario's load.

    Parameters
    ----------
    env
        An ``UnderactuatedUSV-v0`` env (possibly wrapped), an SB3 ``VecEnv`` or a Gymnasium
        vector env of them, or the native vector env; checked at construction like the paper's
        controllers (``ValueError`` for anything else).
    """

    name = "zero-action"

    def __init__(self, env: Any) -> None:
        self.env = env
        self._read = make_reader(env)

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        """SB3's interface: zeros of the action's shape (the observation checked as for MBC)."""
        checked_read(self._read, observation, episode_start)
        n = 1 if np.ndim(observation) == 1 else len(observation)
        action = np.zeros((n, 2), dtype=np.float32)
        return (action[0] if np.ndim(observation) == 1 else action), state


class ScaledController:
    """A reference controller's normalised action times ``factor``.

    Parameters
    ----------
    env
        As for :class:`ZeroAction`.
    base : str
        A key of :data:`baselines.CONTROLLERS` (``"mbc"``, ``"annc"``, ...).
    factor : float
        The multiplier, finite and in (0, 1]: above 1 the product would leave the action box
        (``[-1, 1]``), which the env refuses.
    **base_kwargs
        Passed to the base controller.
    """

    def __init__(self, env: Any, base: str = "mbc", factor: float = 0.8, **base_kwargs: Any) -> None:
        from baselines import CONTROLLERS  # the registry imports this module

        if isinstance(factor, bool) or not isinstance(factor, (int, float)) or not math.isfinite(factor):
            raise ValueError(f"ScaledController.factor must be a finite number, got {factor!r}")
        if not 0.0 < factor <= 1.0:
            raise ValueError(f"ScaledController.factor must be in (0, 1], got {factor!r}")
        key = str(base).lower()
        if key not in CONTROLLERS or key.startswith("mbc-scaled"):
            raise ValueError(
                f"ScaledController.base = {base!r} is invalid; choose one of "
                f"{sorted(k for k in CONTROLLERS if not k.startswith('mbc-scaled'))}"
            )
        self.env = env
        self.factor = float(factor)
        self.base = CONTROLLERS[key](env, **base_kwargs)
        self.name = f"{self.base.name} x{self.factor:g}"

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        """SB3's interface: ``factor`` times the base controller's action (float32, in the box)."""
        action, state = self.base.predict(observation, state=state, episode_start=episode_start)
        return (np.asarray(action, dtype=np.float32) * np.float32(self.factor)), state


class MBCScaled(ScaledController):
    """:class:`ScaledController` around MBC, ``factor`` 0.8 unless given (``"mbc-scaled"``)."""

    name = "MBC x0.8"

    def __init__(self, env: Any, factor: float = 0.8, **mbc_kwargs: Any) -> None:
        super().__init__(env, "mbc", factor, **mbc_kwargs)

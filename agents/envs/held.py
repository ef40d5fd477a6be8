"""A policy that decides every ``hold`` env periods and holds its action in between.

The NMPC decides once per MPC period (0.1 s, five env periods of the lab ship) and holds its
input; a policy distilled from it decides on the same schedule, so that each of its decisions
answers one NMPC solve at the same state (``agents.training.imitation`` with ``DAggerConfig.hold``).
In the agent format it is the augmentation record ``{"kind": "hold", "periods": hold}``
(:class:`HoldDecisions`).

The schedule is counted per row from the episode's first step (``episode_start``), the way the
NMPC counts ``t / dt``: the policy acts at steps ``0, hold, 2 hold, ...`` of every episode. The
count and the held action travel in SB3's recurrent ``state``, so the evaluation's row-by-row
loop, which carries one state per env, runs a held policy unchanged.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.envs.augmentations import Augmentation, register

__all__ = ["HeldPolicy", "HoldDecisions"]


def _periods(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1 (env periods per decision), got {value!r}")
    return int(value)


class HeldPolicy:
    """Wrap an SB3 policy (anything with ``predict``) to act every ``hold`` steps.

    Parameters
    ----------
    policy
        The policy that decides; asked only at the rows that start a hold.
    hold
        Env periods per decision, an integer >= 1 (1: the wrapped policy, unchanged).

    Notes
    -----
    ``predict(obs, state, episode_start)`` returns ``(action, state)`` with
    ``state = (steps_since_start, held_action)`` per row; pass ``state=None`` at an episode's
    first step (or set its ``episode_start``).  A call without a state starts the schedule anew.
    """

    def __init__(self, policy: Any, hold: int) -> None:
        self.policy = policy
        self.hold = _periods(hold, "hold")

    def __getattr__(self, name: str) -> Any:  # observation_space, action_space, ... of the wrapped policy
        return getattr(self.__dict__["policy"], name)

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
        obs = np.asarray(observation)
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        n = len(batch)
        if state is None:
            count, held = np.zeros(n, np.int64), np.zeros((n, 2), np.float32)
        else:
            count, held = np.array(state[0], np.int64).reshape(n), np.array(state[1], np.float32).reshape(n, 2)
        if episode_start is not None:
            count[np.asarray(episode_start, bool).reshape(n)] = 0
        decide = count % self.hold == 0
        if decide.any():
            act = np.asarray(self.policy.predict(batch[decide], deterministic=deterministic)[0], np.float32)
            held[decide] = act.reshape(-1, 2)
        action = held.copy()
        new_state = (count + 1, held)
        return (action[0] if single else action), new_state


@register
class HoldDecisions(Augmentation):
    """Record ``{"kind": "hold", "periods": P}``: the policy decides every ``P`` env periods
    (:class:`HeldPolicy`)."""

    KIND = "hold"
    FIELDS = ("periods",)

    def __init__(self, periods: int) -> None:
        self.periods = _periods(periods, "field 'periods'")

    def record(self) -> dict[str, Any]:
        return {"periods": self.periods}

    def wrap_policy(self, policy: Any) -> Any:
        return HeldPolicy(policy, self.periods) if self.periods > 1 else policy

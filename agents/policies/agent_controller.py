"""A trained agent as a reference controller: the base of a residual policy around a learned one.

:class:`AgentController` follows the reference-controller protocol of :mod:`agents.envs.residual`
(``step(ci, scenarios, episode_start) -> τ``, N and N·m): from the measurement it rebuilds the
observation the env shows (:func:`usv_gym.core.observe`, the engine's own kernel, so equal to
the env's float for float), normalises it with the agent's saved statistics, asks the agent's
policy (deterministic) at its decision steps (its ``hold`` augmentation; held in between) and returns
``τ = a ∘ actuator.scale``.  The residual wrapper's observed base action
``clip(τ / actuator.scale, -1, 1)`` is then ``a`` itself, and a zero residual reproduces the
agent's own rollout (tested).

The base is any agent directory of the bare env (``agents.format``), typically a distilled NMPC
student (:mod:`agents.training.imitation`): a residual trained around it by Lagrangian PPO corrects the
student's imitation errors where they cost steps outside the bounds.  A student reading the
reference ahead (its ``preview`` augmentation) gets it from the same function its training env appended it
with (:func:`agents.envs.preview.preview_rows`).  Residual agents and agents reading the NMPC's
load observer are refused as bases (their inputs are not the measurement).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from agents.envs import augmentations as aug
from agents.envs.held import HoldDecisions
from agents.envs.preview import ReferencePreview, preview_rows
from agents.format import build_policy, read_manifest, read_normalization, resolve_agent_dir
from baselines.policy import make_reader
from usv_gym.core import ControllerInput, observe
from usv_gym.scenarios import Scenario

__all__ = ["AgentController"]


class AgentController:
    """The agent in ``path`` acting on ``env``'s vehicles through their measurement.

    Parameters
    ----------
    env
        The env whose vehicles it controls (anything ``baselines.read_env`` reads); used for the
        number of vehicles and the observation space, never stepped.
    path
        An agent directory of the bare env ``UnderactuatedUSV-v0`` (``agents.format`` format).

    Raises
    ------
    ValueError
        The directory is not a valid agent, is a residual agent, or reads the NMPC's observer.
    """

    name = "agent"

    def __init__(self, env: Any, path: str | Path) -> None:
        self.path = resolve_agent_dir(path)
        m = read_manifest(self.path)
        try:
            augs = aug.parse(m["augmentations"], m["augmentation_fields"])
        except ValueError as exc:
            raise ValueError(f"base agent {self.path}: {exc}") from None
        other = [a.KIND for a in augs if not isinstance(a, (HoldDecisions, ReferencePreview))]
        if m["controller"] is not None or other:
            what = "a residual agent" if m["controller"] is not None else f"an agent reading {other}"
            raise ValueError(f"base agent {self.path}: is {what}; a base must act on the bare env's observation")
        self.n = make_reader(env).n
        self.hold = next((a.periods for a in augs if isinstance(a, HoldDecisions)), 1)
        self.preview = next((a.horizons for a in augs if isinstance(a, ReferencePreview)), None)
        self.policy = build_policy(self.path, m)  # the deciding policy; the hold is counted here
        self._norm: tuple[np.ndarray, np.ndarray, float] | None = None
        stats = read_normalization(self.path, m)
        if stats is not None and m["normalization"]["norm_obs"]:
            norm = m["normalization"]
            self._norm = (stats["obs_mean"], np.sqrt(stats["obs_var"] + float(norm["epsilon"])),
                          float(norm["clip_obs"]))  # fmt: skip
        self._count = np.zeros(self.n, np.int64)
        self._held = np.zeros((self.n, 2), np.float32)

    def _normalize(self, obs: np.ndarray) -> np.ndarray:
        """SB3's ``VecNormalize.normalize_obs`` with the saved statistics, the same arithmetic."""
        if self._norm is None:
            return obs
        mean, std, clip = self._norm
        return np.clip((obs - mean) / std, -clip, clip).astype(np.float32)

    def step(
        self, ci: ControllerInput, scenarios: list[Scenario], episode_start: np.ndarray | None = None
    ) -> np.ndarray:
        """``τ`` (N, 2) in N, N·m for the coming period; ``episode_start`` marks the rows whose
        episode begins at this measurement (their hold schedule restarts, as the agent's own)."""
        n = len(scenarios)
        if n != self.n:
            raise ValueError(f"AgentController was built for {self.n} vehicle(s), got {n}")
        if episode_start is None:
            episode_start = np.zeros(n, bool)
        self._count[np.asarray(episode_start, bool).reshape(n)] = 0
        decide = self._count % self.hold == 0
        if decide.any():  # only the deciding rows' observation is built
            idx = np.flatnonzero(decide)
            sub = ControllerInput(*(np.asarray(x)[idx] for x in ci))
            rows = [scenarios[i] for i in idx]
            obs = observe(sub, rows)
            if self.preview is not None:
                obs = np.concatenate([obs, preview_rows(sub, rows, self.preview)], axis=1)
            obs = self._normalize(obs)
            act = np.asarray(self.policy.predict(obs, deterministic=True)[0], np.float32).reshape(-1, 2)
            self._held[decide] = act
        self._count += 1
        scale = np.array([s.actuator.scale for s in scenarios], float)
        return self._held.astype(float) * scale

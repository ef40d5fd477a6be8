"""The agent's numbers: its policy rebuilt from ``policy.npz`` and proven by the reference actions,
and its normalisation statistics from ``vecnormalize.npz``; nothing but numpy arrays is read."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.policies import BasePolicy

from agents.format.files import AgentFileError, load_npz
from agents.format.manifest import (
    MANIFEST_FILE,
    N_REFERENCE,
    POLICY_FILE,
    REFERENCE_ATOL,
    REFERENCE_FILE,
    VECNORM_FILE,
    policy_class,
)

__all__ = ["build_policy", "read_normalization"]


def build_policy(path: Path, m: dict[str, Any]) -> BasePolicy:
    """The policy of the agent in ``path`` (manifest ``m`` from :func:`read_manifest`), its
    weights checked name by name and shape by shape, and its replay of the reference actions."""
    cls = policy_class(m["algo"])
    with torch.random.fork_rng(devices=[]):  # building draws initial weights: keep the caller's RNG
        try:
            policy = cls(m["observation_space"], m["action_space"], lambda _: 0.0, **m["policy_kwargs"])
        except (TypeError, ValueError, KeyError, AssertionError) as exc:
            raise AgentFileError(
                f"{path / MANIFEST_FILE}: field 'policy_kwargs' does not build a {cls.__name__} ({exc})"
            ) from None
    state = policy.state_dict()
    # Weights are floats; some layers keep integer counters (CrossQ's batch renormalisation).
    expected = {k: (tuple(v.shape), "f" if v.is_floating_point() else "b" if v.dtype == torch.bool else "i")
                for k, v in state.items()}  # fmt: skip
    weights = load_npz(path / POLICY_FILE, expected)
    policy.load_state_dict({k: torch.as_tensor(weights[k], dtype=state[k].dtype) for k in state}, strict=True)
    policy.set_training_mode(False)
    obs_shape = m["observation_space"].shape
    ref = load_npz(
        path / REFERENCE_FILE, {"observations": ((N_REFERENCE, *obs_shape), "f"), "actions": ((N_REFERENCE, 2), "f")}
    )
    got = policy.predict(ref["observations"], deterministic=True)[0]
    if not np.allclose(got, ref["actions"], rtol=0.0, atol=REFERENCE_ATOL):
        worst = float(np.max(np.abs(got - ref["actions"])))
        raise AgentFileError(
            f"{path / POLICY_FILE}: the rebuilt policy does not reproduce {REFERENCE_FILE} "
            f"(max difference {worst:.3g}); the weights and the manifest disagree"
        )
    return policy


def read_normalization(path: Path, m: dict[str, Any]) -> dict[str, np.ndarray] | None:
    """The ``VecNormalize`` statistics of the agent in ``path`` (None when it has none): shapes,
    finiteness, non-negative variances and positive counts checked."""
    if m["normalization"] is None:
        return None
    shape = m["observation_space"].shape
    arrays = load_npz(
        path / VECNORM_FILE,
        {
            "obs_mean": (shape, "f"),
            "obs_var": (shape, "f"),
            "obs_count": ((), "f"),
            "ret_mean": ((), "f"),
            "ret_var": ((), "f"),
            "ret_count": ((), "f"),
        },
    )
    for k in ("obs_var", "ret_var"):
        if (arrays[k] < 0).any():
            raise AgentFileError(f"{path / VECNORM_FILE}: array {k!r} has negative variances")
    for k in ("obs_count", "ret_count"):
        if arrays[k] <= 0:
            raise AgentFileError(f"{path / VECNORM_FILE}: array {k!r} must be positive, got {arrays[k]}")
    return arrays

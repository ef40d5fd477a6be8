"""The agent's numbers: its policy rebuilt from ``policy.npz`` and proven by the reference actions,
and its normalisation statistics from ``vecnormalize.npz``; nothing but numpy arrays is read."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.policies import BasePolicy

from agents.format.files import AgentFileError, load_npz, npz_headers
from agents.format.manifest import (
    MANIFEST_FILE,
    N_REFERENCE,
    POLICY_FILE,
    REFERENCE_ATOL,
    REFERENCE_FILE,
    VECNORM_FILE,
    policy_class,
)

__all__ = ["build_policy", "expected_state", "read_normalization"]


def _layer_count(net_arch: Any) -> int:
    """How many hidden layers ``net_arch`` (a list of widths, or a dict of such lists) asks for."""
    if isinstance(net_arch, dict):
        return sum(_layer_count(v) for v in net_arch.values())
    if isinstance(net_arch, list):
        return len(net_arch)
    return 0


def expected_state(
    cls: type[BasePolicy], m: dict[str, Any], where: Path
) -> dict[str, tuple[tuple[int, ...], torch.dtype]]:
    """Name -> (shape, dtype) of the state dict a ``cls`` built from manifest ``m`` has, computed
    on torch's ``meta`` device: no weight is allocated or initialised, whatever ``net_arch`` says."""
    meta = torch.device("meta")
    # SB3 moves each sub-network to the policy's ``device`` (cpu when it has no parameters yet),
    # which would materialise it: this subclass says meta instead.
    shadow = type(cls.__name__, (cls,), {"device": property(lambda self: meta)})
    try:
        with meta:
            policy = shadow(m["observation_space"], m["action_space"], lambda _: 0.0, **m["policy_kwargs"])
            return {k: (tuple(v.shape), v.dtype) for k, v in policy.state_dict().items()}
    except (TypeError, ValueError, KeyError, AssertionError, RuntimeError, OverflowError, MemoryError) as exc:
        raise AgentFileError(
            f"{where / MANIFEST_FILE}: field 'policy_kwargs' does not build a {cls.__name__} ({exc})"
        ) from None


def _kind(dtype: torch.dtype) -> str:
    # Weights are floats; some layers keep integer counters (CrossQ's batch renormalisation).
    return "f" if dtype.is_floating_point else "b" if dtype == torch.bool else "i"


def _listed_bytes(m: dict[str, Any], name: str) -> int:
    size = m["files"][name]["bytes"]
    return int(size)


def build_policy(path: Path, m: dict[str, Any]) -> BasePolicy:
    """The policy of the agent in ``path`` (manifest ``m`` from :func:`read_manifest`), its
    weights checked name by name and shape by shape, and its replay of the reference actions.

    The shapes the manifest's ``policy_kwargs`` imply are compared with the ``.npy`` headers of
    ``policy.npz`` before the policy is constructed, so a hostile ``net_arch`` allocates nothing.
    """
    cls = policy_class(m["algo"])
    pfile = path / POLICY_FILE
    cap = _listed_bytes(m, POLICY_FILE)
    headers = npz_headers(pfile, cap)
    layers = _layer_count(m["policy_kwargs"].get("net_arch"))
    if layers > len(headers):  # each layer has a weight and a bias: building more than that is futile
        raise AgentFileError(
            f"{path / MANIFEST_FILE}: field 'policy_kwargs.net_arch' asks for {layers} layers, but {POLICY_FILE} "
            f"holds only {len(headers)} arrays"
        )
    shapes = expected_state(cls, m, path)
    expected = {k: (shape, _kind(dtype)) for k, (shape, dtype) in shapes.items()}
    got = {k: (shape, dtype.kind) for k, (shape, dtype) in headers.items()}
    if got != expected:
        missing, extra = sorted(set(expected) - set(got)), sorted(set(got) - set(expected))
        wrong = sorted(k for k in set(got) & set(expected) if got[k] != expected[k])
        detail = f"missing {missing!s:.200}, unexpected {extra!s:.200}"
        if wrong:
            k = wrong[0]
            detail += f", {len(wrong)} of other shapes, e.g. {k!r}: {got[k]!s:.100}, expected {expected[k]}"
        raise AgentFileError(
            f"{pfile}: holds arrays other than those of the network {MANIFEST_FILE} field 'policy_kwargs' "
            f"describes: {detail}"
        )
    with torch.random.fork_rng(devices=[]):  # building draws initial weights: keep the caller's RNG
        try:
            policy = cls(m["observation_space"], m["action_space"], lambda _: 0.0, **m["policy_kwargs"])
        except (TypeError, ValueError, KeyError, AssertionError) as exc:
            raise AgentFileError(
                f"{path / MANIFEST_FILE}: field 'policy_kwargs' does not build a {cls.__name__} ({exc})"
            ) from None
        except (RuntimeError, MemoryError) as exc:  # the allocator's refusal, for a network as large as its file
            raise AgentFileError(f"{pfile}: the network it holds cannot be allocated ({exc!s:.200})") from None
    state = policy.state_dict()
    weights = load_npz(pfile, expected, cap)
    policy.load_state_dict({k: torch.as_tensor(weights[k], dtype=state[k].dtype) for k in state}, strict=True)
    policy.set_training_mode(False)
    obs_shape = m["observation_space"].shape
    ref = load_npz(
        path / REFERENCE_FILE,
        {"observations": ((N_REFERENCE, *obs_shape), "f"), "actions": ((N_REFERENCE, 2), "f")},
        _listed_bytes(m, REFERENCE_FILE),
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
        _listed_bytes(m, VECNORM_FILE),
    )
    for k in ("obs_var", "ret_var"):
        if (arrays[k] < 0).any():
            raise AgentFileError(f"{path / VECNORM_FILE}: array {k!r} has negative variances")
    for k in ("obs_count", "ret_count"):
        if arrays[k] <= 0:
            raise AgentFileError(f"{path / VECNORM_FILE}: array {k!r} must be positive, got {arrays[k]}")
    return arrays

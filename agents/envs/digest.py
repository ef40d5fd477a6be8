"""Content digests, so a resumed run keys its finished work on what it ran, not on names.

A scenario's digest is the SHA-256 of a canonical JSON of its full definition (every dataclass
field, recursively, floats by ``repr`` so every bit counts, class names included); an agent's is
the SHA-256 of its ``manifest.json``, which pins every other file (and a residual's base) by hash.
A value with no canonical form (a user reference's function) is taken by ``repr``, which for a
function includes its address: such a cell is never kept across processes, rather than kept stale.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from agents.format import MANIFEST_FILE, sha256
from agents.format.files import MAX_JSON_BYTES
from usv_gym.scenarios import Scenario, get_scenario

__all__ = ["canonical", "scenario_digest", "agent_digest"]


def canonical(x: Any) -> Any:
    """``x`` as plain JSON values that determine it: dataclasses field by field with their class."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        cls = type(x)
        return {"__class__": f"{cls.__module__}.{cls.__qualname__}",
                **{f.name: canonical(getattr(x, f.name)) for f in dataclasses.fields(x)}}  # fmt: skip
    if isinstance(x, np.ndarray):
        return {"__array__": x.dtype.str, "shape": list(x.shape), "data": [canonical(v) for v in x.ravel().tolist()]}
    if isinstance(x, (list, tuple)):
        return [canonical(v) for v in x]
    if isinstance(x, dict):
        return {str(k): canonical(v) for k, v in sorted(x.items(), key=lambda kv: str(kv[0]))}
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return repr(float(x)) if not math.isfinite(x) else float(x).hex()
    if x is None or isinstance(x, str):
        return x
    return {"__repr__": repr(x)}


def scenario_digest(scenario: str | Scenario | Any) -> str:
    """The SHA-256 (hex) of the full definition of ``scenario`` (a name is looked up; any other
    object, a suite case say, is taken field by field as it is)."""
    s = get_scenario(scenario) if isinstance(scenario, str) else scenario
    text = json.dumps(canonical(s), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def agent_digest(path: str | Path) -> str:
    """The SHA-256 (hex) of the agent's ``manifest.json`` (which pins all its other files)."""
    return sha256(Path(path) / MANIFEST_FILE, MAX_JSON_BYTES)

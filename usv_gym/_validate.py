"""Small validation helpers shared by the parameter dataclasses (one place for the messages)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def finite(owner: str, name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{owner}.{name} must be a number, got {value!r}")
    if not math.isfinite(float(value)):
        raise ValueError(f"{owner}.{name} must be finite, got {value!r}")
    return float(value)


def positive(owner: str, name: str, value: float, *, allow_zero: bool = False) -> float:
    v = finite(owner, name, value)
    if v < 0 or (v == 0 and not allow_zero):
        rel = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{owner}.{name} must be {rel}, got {value!r}")
    return v


def vector(
    owner: str,
    name: str,
    value: Sequence[float] | np.ndarray,
    size: int,
    *,
    positive_only: bool = False,
    allow_zero: bool = False,
) -> tuple[float, ...]:
    arr = np.asarray(value, dtype=float) if not isinstance(value, str) else None
    if arr is None or arr.shape != (size,):
        raise ValueError(f"{owner}.{name} must have {size} elements, got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{owner}.{name} must be finite, got {value!r}")
    if positive_only:
        bad = arr < 0 if allow_zero else arr <= 0
        if np.any(bad):
            rel = ">= 0" if allow_zero else "> 0"
            raise ValueError(f"{owner}.{name} must be {rel} element-wise, got {value!r}")
    return tuple(float(x) for x in arr)

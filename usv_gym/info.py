"""The single env's ``info``: the documented dict, built from the report row on first use.

Building the nested dict of views costs a few microseconds, about a third of a bare step; a loop
that never reads ``info`` need not pay it.  :class:`LazyInfo` is a real ``dict`` (``isinstance``
holds, every wrapper can read and write it) whose entries are filled from the step's report row
the first time anything looks at it: indexing, ``in``, iteration, ``len``, ``keys/values/items``,
``get``, copying, ``{**info}``, ``dict(info)``, pickling, printing, comparison, assignment.  The
row is the engine's fresh array of that step, never overwritten, so a late first read gives the
values of its own step.  Once filled it is an ordinary dict.  The SB3 adapter's per-env infos
are built the same way.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any, SupportsIndex

import numpy as np

from usv_gym.layout import (
    N_REPORT,
    R_COST,
    R_E,
    R_E_END,
    R_EFFORT,
    R_ETA,
    R_ETA_END,
    R_ETAM,
    R_ETAM_END,
    R_LOW,
    R_LOW_END,
    R_MARGIN,
    R_MARGIN_END,
    R_NU,
    R_NU_END,
    R_NUM,
    R_NUM_END,
    R_REF,
    R_T,
    R_TAU,
    R_TAU_END,
    R_TRACK,
    R_UP,
    R_UP_END,
    R_VIOL,
    R_VIOLPEN,
    R_Z,
    R_Z_END,
)

__all__ = ["row_info", "LazyInfo", "INFO_KEYS", "step_info"]


def row_info(rep: np.ndarray, i: int, fault: str | None) -> dict[str, Any]:
    """The documented ``info`` of vehicle ``i`` from its report row.

    Every array is a view of ``rep[i]``; the engine allocates a fresh ``rep`` every step, so
    nothing here is overwritten later.
    """
    r = rep[i]
    return {
        "t": float(r[R_T]),
        "state": {"eta": r[R_ETA:R_ETA_END], "nu": r[R_NU:R_NU_END]},
        "measurement": {"eta": r[R_ETAM:R_ETAM_END], "nu": r[R_NUM:R_NUM_END]},
        "reference": {
            "eta_d": r[R_REF : R_REF + 3],
            "deta_d": r[R_REF + 3 : R_REF + 6],
            "ddeta_d": r[R_REF + 6 : R_REF + 9],
        },  # fmt: skip
        "bounds": {"low": r[R_LOW:R_LOW_END], "up": r[R_UP:R_UP_END]},
        "error": r[R_E:R_E_END],
        "margin": r[R_MARGIN:R_MARGIN_END],
        "z": r[R_Z:R_Z_END],
        "violation": bool(r[R_VIOL]),
        "cost": float(r[R_COST]),
        "fault": fault,
        "tau": r[R_TAU:R_TAU_END],
        "reward_tracking": float(r[R_TRACK]),
        "reward_effort": float(r[R_EFFORT]),
        "reward_violation": float(r[R_VIOLPEN]),
    }


def _filled(name: str):
    base = getattr(dict, name)

    def method(self, *args, **kwargs):
        if self._build is not None:
            self._fill()
        return base(self, *args, **kwargs)

    method.__name__ = name
    method.__doc__ = base.__doc__
    return method


class LazyInfo(dict):
    """The dict ``build()`` returns, built on first use (see the module docstring).

    ``keys`` are the keys ``build()`` will produce: asking ``key in info`` or ``info.get(key)``
    for any other key answers without building (SB3 asks every env's info for ``"episode"`` and
    ``"is_success"`` every step).
    """

    __slots__ = ("_build", "_keys")

    def __init__(self, build: Callable[[], dict[str, Any]], keys: frozenset[str]) -> None:
        super().__init__()
        self._build: Callable[[], dict[str, Any]] | None = build
        self._keys = keys

    def _fill(self) -> None:
        build, self._build = self._build, None
        assert build is not None  # _fill runs only while the info is unbuilt
        dict.update(self, build())

    def get(self, key, default=None):
        if self._build is not None:
            if key not in self._keys:
                return default
            self._fill()
        return dict.get(self, key, default)

    def __contains__(self, key) -> bool:
        if self._build is not None:
            if key not in self._keys:
                return False
            self._fill()
        return dict.__contains__(self, key)

    # Every other way of reading or changing a dict builds it first.  Overriding __iter__ also
    # sends CPython's own merges ({**info}, dict(info), update(info)) through keys()/__getitem__.
    for _name in ("__getitem__", "__iter__", "__len__", "__reversed__", "__eq__", "__ne__", "__setitem__",
                  "__delitem__", "__or__", "__ror__", "__ior__", "keys", "values", "items", "setdefault", "pop",
                  "popitem", "update", "clear", "__repr__"):  # fmt: skip
        locals()[_name] = _filled(_name)
    del _name
    __hash__ = None

    def copy(self) -> dict[str, Any]:
        return dict(self.items())

    def __reduce_ex__(self, protocol: SupportsIndex):
        # Pickle and copy as the plain dict it stands for.
        return dict, (dict(self.items()),)

    def __str__(self) -> str:
        return self.__repr__()


#: The keys of :func:`row_info`.
INFO_KEYS = frozenset(row_info(np.zeros((1, N_REPORT)), 0, None))


def step_info(rep: np.ndarray, fault: str | None) -> LazyInfo:
    """The single env's ``info`` from its report row ``rep`` (1, N_REPORT), built on first use."""
    return LazyInfo(partial(row_info, rep, 0, fault), INFO_KEYS)

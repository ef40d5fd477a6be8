"""The single env's and the SB3 adapter's infos are built on first use, and whatever reads them
first sees exactly the documented dict (keys, order, values and types)."""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest

import usv_gym
from usv_gym.core import N_REPORT
from usv_gym.info import INFO_KEYS, row_info, step_info


def _same(a, b) -> bool:
    if isinstance(b, dict):
        return isinstance(a, dict) and list(a) == list(b) and all(_same(a[k], b[k]) for k in b)
    if isinstance(b, np.ndarray):
        return type(a) is np.ndarray and a.dtype == b.dtype and np.array_equal(a, b)
    return type(a) is type(b) and a == b


REP = np.random.default_rng(0).normal(size=(1, N_REPORT))
WANT = row_info(REP, 0, "diverged")

READS = {
    "index": lambda d: {k: d[k] for k in WANT},
    "dict()": dict,
    "splat": lambda d: {**d},
    "items": lambda d: dict(d.items()),
    "keys+values": lambda d: dict(zip(d.keys(), d.values(), strict=True)),
    "iteration": lambda d: {k: d[k] for k in d},
    "get": lambda d: {k: d.get(k) for k in WANT},
    "copy()": lambda d: d.copy(),
    "copy.copy": copy.copy,
    "deepcopy": copy.deepcopy,
    "pickle": lambda d: pickle.loads(pickle.dumps(d)),
    "update into": lambda d: (out := {}, out.update(d))[0],
    "union": lambda d: d | {},
}


@pytest.mark.parametrize("read", sorted(READS))
def test_lazy_info_reads_as_the_documented_dict(read):
    """Every way of reading a not-yet-built info gives row_info's dict exactly."""
    info = step_info(REP, "diverged")
    assert isinstance(info, dict)
    assert _same(READS[read](info), WANT)


def test_lazy_info_membership_and_writes():
    """Asking for a key the info never has answers without building it; writing builds it and
    keeps every documented entry; len, repr and membership are the dict's."""
    info = step_info(REP, None)
    assert info.get("episode") is None and "is_success" not in info and info._build is not None
    info["episode"] = {"r": 1.0}
    assert info._build is None and len(info) == len(INFO_KEYS) + 1 and info["episode"] == {"r": 1.0}
    assert _same({k: info[k] for k in WANT if k != "fault"}, {k: v for k, v in WANT.items() if k != "fault"})
    assert repr(step_info(REP, "x")) == repr(row_info(REP, 0, "x"))
    assert "z" in step_info(REP, None) and len(step_info(REP, None)) == len(INFO_KEYS)


def test_env_step_info_equals_eager_row_info():
    """The info an env step returns is row_info of that step's report row, even when first read
    after later steps (the row is never overwritten)."""
    env = gym.make(usv_gym.ENV_ID, scenario="paper-noisy")
    env.reset(seed=1)
    infos, rows = [], []
    for _ in range(5):
        infos.append(env.step(np.array([0.3, -0.2], dtype=np.float32))[4])
        rows.append(env.unwrapped.engine.rep.copy())
    for info, rep in zip(infos, rows, strict=True):
        assert _same(dict(info), row_info(rep, 0, None))

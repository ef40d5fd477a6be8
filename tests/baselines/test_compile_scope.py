"""What the compiled steps contain: one vehicle never compiles the paired integrators, and neither
controller's sample compiles the other's code.

The engine's and the controllers' kernels choose their paths by the *type* of an argument
(``pairing``, the controllers' ``mbc`` and ``annc``: None or True), which numba settles before it
types the body; a branch on a value would compile every path.  Each check compiles a fresh,
uncached copy of a kernel on the arguments a single env with a controller passes it, and reads
which compiled functions its typed body calls (a cached kernel loads without typing its callees,
so only a fresh compile shows them).
"""

from __future__ import annotations

import gymnasium as gym
import numba
import numpy as np
import pytest
from numba.core import types

import usv_gym
from baselines import ANNC, MBC
from baselines import kernels as BK
from usv_gym import core


def _callees(kernel, *args) -> set[str]:
    """The names of the compiled functions the body of ``kernel`` calls, typed on ``args``."""
    fresh = numba.njit(kernel.py_func)  # no cache: typed here, in this process
    fresh(*args)
    (cres,) = fresh.overloads.values()
    return {t.dispatcher.py_func.__name__ for t in cres.type_annotation.typemap.values()
            if isinstance(t, types.Dispatcher)}  # fmt: skip


def _single_env():
    env = gym.make(usv_gym.ENV_ID, scenario="paper").unwrapped
    env.reset(seed=0)
    return env


def test_a_single_env_step_compiles_no_paired_integrator():
    """``Engine.pairing`` is None for one vehicle and True for more; with None the step calls
    the one-vehicle plant only (the paper's load, which pairs, is this scenario's)."""
    engine = _single_env().engine
    assert engine.pairing is None
    assert core.Engine(engine.scenarios * 2, reward=engine.reward_weights).pairing is True
    act, obs, rep = engine.prepare_step([np.random.default_rng(0)])
    called = _callees(core.engine_step, np.zeros((1, 2)), *engine.kernel_args(), act, obs, rep, engine.pairing)
    assert "_plant_one" in called  # the check sees the callees at all
    assert "rk4_sine1_pair" not in called
    paired = _callees(core.engine_step, np.zeros((1, 2)), *engine.kernel_args(), act, obs, rep, True)
    assert "rk4_sine1_pair" in paired  # with True the paired integrator is there


@pytest.mark.parametrize(("cls", "own", "other"), [
    (MBC, "mbc_advance", {"mbc_advance_pair", "annc_advance", "annc_advance_pair", "annc_laws"}),
    (ANNC, "annc_advance", {"annc_advance_pair", "mbc_advance", "mbc_advance_pair", "mbc_laws"}),
], ids=["MBC", "ANNC"])  # fmt: skip
def test_a_controller_on_one_vehicle_compiles_neither_the_other_nor_the_paired_advance(cls, own, other):
    """A controller's packed markers ``(mbc, annc)`` are ``(True, None)`` for MBC and ``(None, True)``
    for ANNC, and one vehicle passes ``pairing=None``: the sample calls its own advance alone."""
    env = _single_env()
    ctrl = cls(env)
    ctrl.predict(env.engine.obs[0], deterministic=True)
    args = ctrl.kernel_args()
    assert args[:2] == ((True, None) if cls is MBC else (None, True))
    ci = env.engine.controller_input()
    out = np.empty((1, BK.O_COLS))
    act = np.empty((1, 2), dtype=np.float32)
    called = _callees(BK.controller_step, *args, ci.t, ci.eta, ci.nu, ci.tau, np.zeros(1, np.bool_), out, act,
                      core.pairing_for(1))  # fmt: skip
    assert own in called  # the check sees the callees at all
    assert not called & other

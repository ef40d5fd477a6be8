"""What the compiled steps contain: one vehicle never compiles the paired integrators, and MBC's
sample never compiles ANNC's code.

The engine's and the controllers' kernels choose their paths by the *type* of an argument
(``pairing``, ``annc``: None or True), which numba settles before it types the body; a branch
on a value would compile every path.  Each check compiles a fresh, uncached copy of a kernel on
the arguments a single env with MBC passes it, and reads which compiled functions its typed body
calls (a cached kernel loads without typing its callees, so only a fresh compile shows them).
"""

from __future__ import annotations

import gymnasium as gym
import numba
import numpy as np
from numba.core import types

import usv_gym
from baselines import MBC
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


def test_mbc_on_one_vehicle_compiles_neither_annc_nor_the_paired_advance():
    """MBC's packed kind is None (ANNC's True) and one vehicle passes ``pairing=None``: the
    sample calls MBC's advance alone."""
    env = _single_env()
    ctrl = MBC(env)
    ctrl.predict(env.engine.obs[0], deterministic=True)
    args = ctrl.kernel_args()
    assert args[0] is None
    ci = env.engine.controller_input()
    out = np.empty((1, BK.O_COLS))
    act = np.empty((1, 2), dtype=np.float32)
    pairing = True if ci.t.shape[0] > 1 else None  # as ReferenceController.sample passes it
    called = _callees(BK.controller_step, *args, ci.t, ci.eta, ci.nu, ci.tau, np.zeros(1, np.bool_), out, act,
                      pairing)  # fmt: skip
    assert "mbc_advance" in called  # the check sees the callees at all
    assert not called & {"mbc_advance_pair", "annc_advance", "annc_advance_pair", "annc_laws"}

"""Fuzzing the residual wrappers: the same bad action as the bare env gets the same ValueError, and a
refused action changes neither the env (random generators included) nor the controller."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from stable_baselines3.common.vec_env import DummyVecEnv

import usv_gym
from agents.envs.residual import ResidualVecEnv, ResidualWrapper

from ..usv_gym.test_fuzz_entry_points import N, _kind, bad_action

FUZZ = settings(max_examples=100, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])


def _single():
    env = ResidualWrapper(usv_gym.make("paper-noisy", terminate_on_violation=False), "annc")
    env.reset(seed=0)
    env.step(np.zeros(2, np.float32))
    return env


def _vec(kind: str):
    if kind == "native":
        base = usv_gym.make_sb3_vec(N, seed=0, scenario="paper-noisy", terminate_on_violation=False)
    else:
        base = DummyVecEnv([lambda: usv_gym.make("paper-noisy", terminate_on_violation=False) for _ in range(N)])
        base.seed(0)
    venv = ResidualVecEnv(base, "mbc")
    venv.reset()
    venv.step(np.zeros((N, 2), np.float32))
    return venv


SINGLE, VECS = _single(), {k: _vec(k) for k in ("native", "dummy")}


def _controller_state(ctrl):
    return [ctrl.state.copy(), ctrl.terms.copy(), ctrl.t_prev.copy()]


def _rng_states(venv):
    base = venv.venv
    if hasattr(base, "venv"):  # the native adapter
        return [copy.deepcopy(r.bit_generator.state) for r in base.venv._rngs]
    return [copy.deepcopy(e.unwrapped.np_random.bit_generator.state) for e in base.envs]


@FUZZ
@given(case=bad_action())
def test_residual_wrappers_refuse_bad_actions_like_the_env_and_change_nothing(case):
    """ResidualWrapper and ResidualVecEnv (over the native adapter and DummyVecEnv) refuse the bad
    action with the env's kind of ValueError; controller state, env time and RNG states are unchanged."""
    kind, row, batch = case
    ctrl = _controller_state(SINGLE.controller)
    t = SINGLE.unwrapped.engine.t.copy()
    rng = copy.deepcopy(SINGLE.unwrapped.np_random.bit_generator.state)
    with pytest.raises(ValueError) as exc:
        SINGLE.step(row)
    assert _kind(str(exc.value)) == kind
    for a, b in zip(ctrl, _controller_state(SINGLE.controller)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(t, SINGLE.unwrapped.engine.t)
    assert rng == SINGLE.unwrapped.np_random.bit_generator.state
    for venv in VECS.values():
        ctrl, rngs = _controller_state(venv.controller), _rng_states(venv)
        with pytest.raises(ValueError) as exc:
            venv.step(batch)
        assert _kind(str(exc.value)) == kind
        for a, b in zip(ctrl, _controller_state(venv.controller)):
            np.testing.assert_array_equal(a, b)
        assert rngs == _rng_states(venv)

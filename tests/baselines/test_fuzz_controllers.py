"""Fuzzing the controllers' entry points: the env at construction and the observation at predict.

A wrong env is refused when the controller is built; an observation that is not the env's (shape,
dtype, NaN/inf) is refused at ``predict`` before the controller or the env changes.
"""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from stable_baselines3.common.vec_env import DummyVecEnv

import usv_gym
from baselines import ANNC, MBC
from baselines.policy import NO_ENV
from usv_gym.core import OBS_DIM
from usv_gym.sb3_vec import make_sb3_vec
from usv_gym.vector_env import UnderactuatedUSVVectorEnv

FUZZ = settings(max_examples=100, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])


@pytest.mark.parametrize("cls", [MBC, ANNC])
@pytest.mark.parametrize(
    "make_env",
    [
        lambda: None,
        lambda: "paper",
        lambda: 3,
        lambda: gym.make("CartPole-v1"),
        lambda: DummyVecEnv([lambda: gym.make("CartPole-v1")]),
    ],
    ids=["None", "str", "int", "CartPole", "VecEnv-of-CartPole"],
)
def test_a_wrong_env_is_refused_at_construction(cls, make_env):
    """None, a string, a number, CartPole and a VecEnv of CartPole raise ValueError naming what is needed."""
    with pytest.raises(ValueError, match="needs an UnderactuatedUSV-v0 env"):
        cls(make_env())


@pytest.mark.parametrize("cls", [MBC, ANNC])
def test_predict_before_the_first_reset_is_refused(cls):
    """No measurement exists before reset: predict raises ResetNeeded instead of acting on a zero state."""
    for env in (usv_gym.make("paper"), UnderactuatedUSVVectorEnv(2)):
        ctrl = cls(env)
        obs = np.zeros(OBS_DIM if not hasattr(env, "num_envs") else (2, OBS_DIM), np.float32)
        with pytest.raises(ResetNeeded):
            ctrl.predict(obs)
    with pytest.raises(ValueError, match="NO_ENV"):
        cls(NO_ENV).predict(np.zeros(OBS_DIM, np.float32))


def _setups():
    single = usv_gym.make("paper-noisy")
    single.reset(seed=0)
    vec = UnderactuatedUSVVectorEnv(3, "paper-noisy")
    vec.reset(seed=0)
    sb3 = make_sb3_vec(3, seed=0, scenario="paper-noisy")
    sb3.reset()
    out = {}
    for name, env, n in (("single", single, 1), ("vector", vec, 3), ("sb3", sb3, 3)):
        for cls in (MBC, ANNC):
            ctrl = cls(env)
            good = np.zeros(OBS_DIM if n == 1 else (n, OBS_DIM), np.float32)
            ctrl.predict(good)  # one real step, so there is state to protect
            out[(name, cls.__name__)] = (ctrl, n)
    return out


SETUPS = _setups()


@st.composite
def bad_observation(draw, n: int):
    case = draw(st.sampled_from(["shape", "non-finite", "dtype"]))
    good = (OBS_DIM,) if n == 1 else (n, OBS_DIM)
    if case == "shape":
        shape = draw(
            hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=25).filter(
                lambda s: s != good and not (n == 1 and s == (1, OBS_DIM))
            )
        )
        return draw(hnp.arrays(np.float32, shape, elements=st.floats(-1, 1, width=32)))
    if case == "non-finite":
        obs = np.zeros(good, np.float32)
        obs.flat[draw(st.integers(0, obs.size - 1))] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
        return obs
    dt = draw(st.sampled_from([np.bool_, np.complex64, object]))
    return np.zeros(good).astype(dt)


@FUZZ
@given(data=st.data(), key=st.sampled_from(sorted(SETUPS)))
def test_predict_refuses_an_observation_that_is_not_the_envs_and_changes_nothing(data, key):
    """Wrong shape (a batch of 3 on a single env included), dtype or NaN/inf: ValueError naming the
    observation; the controller's state, its frozen terms and the env's time are unchanged."""
    ctrl, n = SETUPS[key]
    obs = data.draw(bad_observation(n))
    before = (ctrl.state.copy(), ctrl.terms.copy(), ctrl.t_prev.copy(), copy.deepcopy(ctrl._diag))
    with pytest.raises(ValueError, match="^observation must"):
        ctrl.predict(obs)
    for x, y in zip(before, (ctrl.state, ctrl.terms, ctrl.t_prev, ctrl._diag)):
        np.testing.assert_array_equal(x, y)


def test_a_batch_of_three_on_a_single_env_is_refused():
    """The case that used to return one action for three observations."""
    ctrl, _ = SETUPS[("single", "MBC")]
    with pytest.raises(ValueError, match=r"shape \(21,\)"):
        ctrl.predict(np.zeros((3, OBS_DIM), np.float32))
    action, _ = ctrl.predict(np.zeros((1, OBS_DIM), np.float32))  # a batch of one is the env's
    assert action.shape == (1, 2)

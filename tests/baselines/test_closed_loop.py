"""The fused closed loop (env step + controller step in one compiled call) gives, float for float,
what the separate calls give: ``venv.step(controller.predict(obs)[0])``."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import usv_gym
from baselines.annc import ANNC
from baselines.closed_loop import ClosedLoop, FusedLoop
from baselines.mbc import MBC
from usv_gym.references import UserReference


def _circle(t):
    """A user reference (evaluated in Python by both paths): a slow circle of radius 5 m."""
    w = 0.2
    eta = np.stack([5 * np.sin(w * t), 5 * (1 - np.cos(w * t)), w * t], axis=1)
    deta = np.stack([5 * w * np.cos(w * t), 5 * w * np.sin(w * t), np.full_like(t, w)], axis=1)
    ddeta = np.stack([-5 * w * w * np.sin(w * t), 5 * w * w * np.cos(w * t), np.zeros_like(t)], axis=1)
    return eta, deta, ddeta


CASES = {
    "mbc-sampler-autoreset": (MBC, {"sampler": True, "max_episode_steps": 60}),
    "annc-sampler-autoreset": (ANNC, {"sampler": True, "max_episode_steps": 45}),
    "mbc-noisy": (MBC, {"scenario": "paper-noisy"}),
    "annc-lab-gauss-markov": (ANNC, {"scenario": "cybership-lab", "max_episode_steps": 80}),
    "mbc-user-reference": (MBC, {"reference": UserReference(fn=_circle), "eta0": (0.5, -0.5, 0.1)}),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_fused_equals_predict_then_step(case):
    """200 steps of 4 envs: actions, observations, rewards, terminations, truncations and every
    info entry are identical, through autoresets, sensor noise, Gauss-Markov draws and a user
    reference; the controller's diagnostics agree too."""
    cls, kw = CASES[case]
    make = lambda: gym.make_vec(usv_gym.ENV_ID, num_envs=4, vectorization_mode="vector_entry_point", **kw)  # noqa: E731
    ref_env, fused_env = make(), make()
    ctrl = cls(ref_env)
    loop = ClosedLoop(fused_env, cls)
    obs, _ = ref_env.reset(seed=7)
    obs_f, _ = loop.reset(seed=7)
    np.testing.assert_array_equal(obs_f, obs)
    ends = 0
    for k in range(200):
        action = ctrl.predict(obs)[0]
        obs, rew, term, trunc, info = ref_env.step(action)
        obs_f, rew_f, term_f, trunc_f, info_f = loop.step()
        np.testing.assert_array_equal(loop.action, action, err_msg=f"step {k}")
        for a, b in ((obs_f, obs), (rew_f, rew), (term_f, term), (trunc_f, trunc)):
            np.testing.assert_array_equal(a, b, err_msg=f"step {k}")
        assert info_f.keys() == info.keys()
        for key, v in info.items():
            for sub in v if isinstance(v, dict) else [None]:
                got, want = (info_f[key], v) if sub is None else (info_f[key][sub], v[sub])
                np.testing.assert_array_equal(got, want, err_msg=f"step {k}, info[{key!r}]")
        ends += int((term | trunc).sum())
    ctrl.predict(obs)  # the fused loop has already sampled the last measurement
    for key, v in ctrl.diagnostics.items():
        np.testing.assert_array_equal(loop.controller.diagnostics[key], v, err_msg=key)
    if "max_episode_steps" in kw:
        assert ends > 0  # the autoreset path was exercised


def test_fused_loop_refuses_unsampled_start_and_non_native_env():
    """A FusedLoop must sample the reset measurement before its first step; ClosedLoop only runs
    on the native vector env."""
    venv = gym.make_vec(usv_gym.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    loop = FusedLoop(MBC(venv), venv.unwrapped.engine)
    with pytest.raises(RuntimeError, match="sample"):
        loop.step(venv.unwrapped.rngs)
    with pytest.raises(ValueError, match="native vector env"):
        ClosedLoop(gym.make(usv_gym.ENV_ID), "mbc")
    with pytest.raises(ValueError, match="controller"):
        ClosedLoop(venv, "pid")

"""The controllers as SB3 policies: evaluate_policy, vectorised envs, episode resets, pickling."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

import usv_gym
from baselines import ANNC, MBC, ANNCParams, MBCParams, read_env
from tests.baselines.helpers import ENV_ID

CONTROLLERS = pytest.mark.parametrize("cls", [MBC, ANNC], ids=["MBC", "ANNC"])


@CONTROLLERS
def test_evaluate_policy_runs_and_returns_a_finite_reward(cls):
    """stable_baselines3's evaluate_policy(controller, env, n_eval_episodes=1) runs a 200-step episode
    (it wraps the env in a DummyVecEnv; the controller reads the same env) with a finite mean reward."""
    env = Monitor(gym.make(ENV_ID, max_episode_steps=200))
    ctrl = cls(env)
    mean, std = evaluate_policy(ctrl, env, n_eval_episodes=1, deterministic=True)
    assert np.isfinite(mean) and std == 0.0
    assert mean < 0.0  # every reward term is ≤ 0
    assert env.get_episode_lengths() == [200]


@CONTROLLERS
def test_evaluate_policy_on_a_vec_env(cls):
    """evaluate_policy on a 2-env DummyVecEnv with the controller reading that VecEnv: 2 episodes, finite."""
    venv = DummyVecEnv([lambda: Monitor(gym.make(ENV_ID, max_episode_steps=100))] * 2)
    rewards, lengths = evaluate_policy(cls(venv), venv, n_eval_episodes=2, return_episode_rewards=True)
    assert len(rewards) == 2 and np.all(np.isfinite(rewards)) and lengths == [100, 100]


def _sampled_env(steps):
    return gym.make(ENV_ID, sampler=True, max_episode_steps=steps)


@CONTROLLERS
def test_vec_env_batch_equals_separate_single_env_controllers(cls):
    """On a DummyVecEnv of 2 randomly drawn scenarios (ScenarioSampler, different references, models and
    disturbances) one controller acts on the batch (actions (2, 2)) and its actions equal those of two
    single-env controllers on envs with the same seeds, step by step, through an auto-reset."""
    seed, steps, horizon = 11, 90, 60
    venv = DummyVecEnv([lambda: _sampled_env(horizon)] * 2)
    venv.seed(seed)
    obs = venv.reset()
    batch = cls(venv)
    singles = [_sampled_env(horizon) for _ in range(2)]
    s_obs = [e.reset(seed=seed + i)[0] for i, e in enumerate(singles)]
    s_ctrl = [cls(e) for e in singles]
    _, scenarios = read_env(venv)
    assert scenarios[0] is not scenarios[1] and scenarios[0].reference != scenarios[1].reference
    starts = np.ones(2, dtype=bool)
    for _ in range(steps):
        actions, _ = batch.predict(obs, episode_start=starts)
        assert actions.shape == (2, 2) and actions.dtype == np.float32
        for i in range(2):
            a_i, _ = s_ctrl[i].predict(s_obs[i])
            np.testing.assert_array_equal(actions[i], a_i)
        obs, _, dones, _ = venv.step(actions)
        for i in range(2):
            s_obs[i], _, term, trunc, _ = singles[i].step(actions[i])
            if term or trunc:
                assert dones[i]
                s_obs[i], _ = singles[i].reset()
        starts = dones
        np.testing.assert_array_equal(obs, np.stack(s_obs))


@CONTROLLERS
def test_state_is_reset_at_episode_start(cls):
    """After env.reset the first predict (t = 0) re-initialises the state to initial_state (β(0), ξ(0),
    Ŵ(0) = 0 of §5), however far the previous episode went; episode_start=True at t > 0 does the same."""
    env = gym.make(ENV_ID, max_episode_steps=500)
    obs, _ = env.reset(seed=0)
    ctrl = cls(env)
    for _ in range(50):
        obs, *_ = env.step(ctrl.predict(obs)[0])
    ctrl.predict(obs)
    assert not np.array_equal(ctrl.state, ctrl.initial_state(1))
    obs, _ = env.reset(seed=1)
    ctrl.predict(obs)
    np.testing.assert_array_equal(ctrl.state, ctrl.initial_state(1))
    for _ in range(20):
        obs, _, _, _, info = env.step(ctrl.predict(obs)[0])
    assert info["t"] > 0
    ctrl.predict(obs, episode_start=np.array([True]))
    np.testing.assert_array_equal(ctrl.state, ctrl.initial_state(1))


@CONTROLLERS
def test_reset_episode_repeats_the_first_episode(cls):
    """Resetting env and controller reproduces the first episode's actions exactly (no state leaks)."""
    env = gym.make(ENV_ID, max_episode_steps=500)
    ctrl = cls(env)
    runs = []
    for _ in range(2):
        obs, _ = env.reset(seed=0)
        acts = []
        for _ in range(60):
            a, _ = ctrl.predict(obs)
            acts.append(a)
            obs, *_ = env.step(a)
        runs.append(np.array(acts))
    np.testing.assert_array_equal(runs[0], runs[1])


@CONTROLLERS
def test_pickle_round_trip_continues_identically(cls):
    """pickle.dumps((env, controller)) mid-episode and loads: the copy keeps its shared env reference and
    continues with actions identical to the original's for 100 more steps."""
    env = gym.make(ENV_ID, max_episode_steps=500)
    obs, _ = env.reset(seed=0)
    ctrl = cls(env)
    for _ in range(40):
        obs, *_ = env.step(ctrl.predict(obs)[0])
    env2, ctrl2 = pickle.loads(pickle.dumps((env, ctrl)))
    assert ctrl2.env is env2 and ctrl2.env is not env
    np.testing.assert_array_equal(ctrl2.state, ctrl.state)
    obs2 = obs.copy()
    for _ in range(100):
        a, _ = ctrl.predict(obs)
        a2, _ = ctrl2.predict(obs2)
        np.testing.assert_array_equal(a, a2)
        obs, *_ = env.step(a)
        obs2, *_ = env2.step(a2)
    np.testing.assert_array_equal(ctrl.state, ctrl2.state)


LINE = usv_gym.StraightLine(speed=0.5, heading=0.3)


def _line_fn(t):
    """StraightLine(speed=0.5, heading=0.3) written out as a user reference (module-level: picklable)."""
    c, s = np.cos(0.3), np.sin(0.3)
    z = np.zeros_like(t)
    eta = np.stack([0.5 * c * t, 0.5 * s * t, z + 0.3], axis=1)
    deta = np.stack([z + 0.5 * c, z + 0.5 * s, z], axis=1)
    return eta, deta, np.zeros((t.shape[0], 3))


@pytest.mark.parametrize(
    "cls,params",
    [(MBC, MBCParams(xi2_0=(0.0, 0.0))), (ANNC, ANNCParams(xi3_0=0.0, xi4_0=(0.0, 0.0)))],
    ids=["MBC", "ANNC"],
)
def test_user_reference_is_read_like_a_builtin_one(cls, params):
    """A UserReference equal to a built-in StraightLine (evaluated in Python rather than in the compiled
    kernels) gives the same actions for 150 steps (float32 actions, so to 1e-6).  Zero initial observer
    states: §5's ξ(0) are tuned to the paper scenario and spin the vessel out of the bounds here."""
    runs = []
    for ref in (LINE, usv_gym.UserReference(fn=_line_fn)):
        env = gym.make(ENV_ID, reference=ref, eta0=(0.3, 0.0, 0.3), nu0=(0.5, 0.0, 0.0),
                       disturbance=usv_gym.NoDisturbance(), max_episode_steps=200)  # fmt: skip
        obs, _ = env.reset(seed=0)
        ctrl = cls(env, params)
        acts = []
        for _ in range(150):
            a, _ = ctrl.predict(obs)
            acts.append(a)
            obs, _, term, _, _ = env.step(a)
            assert not term
        runs.append(np.array(acts))
    assert np.abs(runs[0]).max() > 1e-3
    np.testing.assert_allclose(runs[0], runs[1], rtol=0, atol=1e-6)

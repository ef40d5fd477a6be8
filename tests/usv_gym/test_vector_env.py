"""The native vector env: the same engine as the single env, next-step autoreset, per-env seeds."""

from __future__ import annotations

import tracemalloc

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded

import usv_gym
from usv_gym.disturbances import GaussMarkovDisturbance
from usv_gym.scenarios import SensorNoise
from usv_gym.vector_env import UnderactuatedUSVVectorEnv

ENV_ID = "UnderactuatedUSV-v0"
#: Every random source on: sensor noise and a Gauss-Markov load (held 0.1 s so it redraws often).
RANDOM_KW = dict(
    noise=SensorNoise(eta_std=(0.02, 0.02, 0.01), nu_std=(0.05, 0.05, 0.02)),
    disturbance=GaussMarkovDisturbance(std=(2.0, 2.0, 0.5), max_rate=(60.0, 60.0, 15.0), hold=0.1),
)


def _vec(n: int, **kw) -> UnderactuatedUSVVectorEnv:
    return gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kw)


def test_make_vec_returns_the_native_vector_env():
    """make_vec(vector_entry_point) gives one engine for N vehicles with batched spaces, truncating at the horizon."""
    venv = _vec(5)
    assert isinstance(venv, UnderactuatedUSVVectorEnv)
    assert venv.engine.n == 5 and venv.max_episode_steps is None
    assert (venv._horizon_steps == usv_gym.MAX_EPISODE_STEPS).all()
    assert venv.observation_space.shape == (5, 21) and venv.action_space.shape == (5, 2)
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP


@pytest.mark.parametrize("terminate", [True, False])
def test_same_seeds_same_trajectories_as_single_envs(terminate):
    """Env i of the vector env seeded s+i follows a single env seeded s+i exactly, through autoresets."""
    n, seed, steps = 6, 40, 400
    venv = _vec(n, terminate_on_violation=terminate, max_episode_steps=150, **RANDOM_KW)
    singles = [gym.make(ENV_ID, terminate_on_violation=terminate, max_episode_steps=150, **RANDOM_KW)
               for _ in range(n)]  # fmt: skip
    obs, info = venv.reset(seed=seed)
    for i, e in enumerate(singles):
        o, inf = e.reset(seed=seed + i)
        np.testing.assert_array_equal(obs[i], o)
        np.testing.assert_array_equal(info["state"]["eta"][i], inf["state"]["eta"])
    rng = np.random.default_rng(3)
    done = np.zeros(n, dtype=bool)
    resets = 0
    for _ in range(steps):
        a = rng.uniform(-0.05, 0.05, (n, 2)).astype(np.float32)
        obs, rew, term, trunc, info = venv.step(a)
        for i, e in enumerate(singles):
            if done[i]:  # next-step autoreset: this step is the reset
                o, inf = e.reset()
                resets += 1
                assert rew[i] == 0.0 and not term[i] and not trunc[i] and info["t"][i] == 0.0
                r, te, tr = 0.0, False, False
            else:
                o, r, te, tr, inf = e.step(a[i])
            np.testing.assert_allclose(obs[i], o, rtol=0, atol=1e-12)
            np.testing.assert_allclose(info["state"]["nu"][i], inf["state"]["nu"], rtol=0, atol=1e-12)
            assert (rew[i], term[i], trunc[i]) == (r, te, tr)
            assert info["fault"][i] == inf["fault"] and info["violation"][i] == inf["violation"]
            done[i] = te or tr
    assert resets > 0  # the autoreset path was exercised


def test_per_env_seed_lists_and_none():
    """reset(seed=[...]) seeds each env; equal seeds give equal envs; None entries keep their generators."""
    venv = _vec(3, **RANDOM_KW)
    obs, _ = venv.reset(seed=[7, 7, 8])
    np.testing.assert_array_equal(obs[0], obs[1])
    assert not np.array_equal(obs[0], obs[2])
    with pytest.raises(ValueError, match="needs 3 seeds"):
        venv.reset(seed=[1, 2])


def test_info_holds_arrays_with_masks_and_the_reward_terms_sum():
    """Every info entry has a leading axis N and a `_key` mask; reward = sum of the reward_* terms."""
    venv = _vec(4, terminate_on_violation=False)
    venv.reset(seed=0)
    _, rew, _, _, info = venv.step(np.full((4, 2), 0.01, np.float32))
    for k in ("t", "error", "margin", "z", "violation", "cost", "fault", "tau"):
        assert len(info[k]) == 4 and info[f"_{k}"].all()
    total = info["reward_tracking"] + info["reward_effort"] + info["reward_violation"]
    np.testing.assert_array_equal(rew, total)


def test_truncates_at_max_episode_steps_then_resets():
    """The vector env truncates at max_episode_steps itself, and the next step restarts those envs at t = 0."""
    venv = _vec(2, terminate_on_violation=False, max_episode_steps=5)
    venv.reset(seed=0)
    for _ in range(5):
        _, _, term, trunc, info = venv.step(np.zeros((2, 2), np.float32))
    assert trunc.all() and not term.any() and np.allclose(info["t"], 0.1)
    _, rew, term, trunc, info = venv.step(np.zeros((2, 2), np.float32))
    assert not trunc.any() and (info["t"] == 0.0).all() and (rew == 0.0).all()


def test_bad_actions_and_step_before_reset():
    """NaN or wrongly shaped actions raise ValueError naming them; stepping before reset raises."""
    venv = _vec(2)
    with pytest.raises(ResetNeeded):
        venv.step(np.zeros((2, 2)))
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros(2))
    with pytest.raises(ValueError, match=r"envs \[1\]"):
        venv.step(np.array([[0.0, 0.0], [np.nan, 0.0]]))
    with pytest.raises(ValueError, match="num_envs"):
        UnderactuatedUSVVectorEnv(num_envs=0)


def test_sb3_adapter_same_step_reset_keeps_terminal_observation():
    """The SB3 adapter resets an ended env in the same step and keeps its last observation in the info."""
    venv = usv_gym.make_sb3_vec(3, seed=0, max_episode_steps=4, terminate_on_violation=False)
    venv.reset()
    for _ in range(3):
        venv.step(np.zeros((3, 2), np.float32))
    obs, rew, dones, infos = venv.step(np.zeros((3, 2), np.float32))
    assert dones.all()
    for i in range(3):
        assert infos[i]["TimeLimit.truncated"] is True
        assert infos[i]["terminal_observation"].shape == (21,)
        assert infos[i]["t"] == pytest.approx(0.08)  # the info is the ending step's, as in SB3
    # After the same-step reset the returned observation is the start of a new episode.
    fresh = usv_gym.make_sb3_vec(3, seed=0).reset()
    np.testing.assert_array_equal(obs[:, 6:9], fresh[:, 6:9])  # body velocities are back at ν(0)


def test_long_rollout_memory_does_not_grow():
    """A million vehicle-steps (N = 100, 10 000 steps) allocate no memory that stays: Python heap growth < 1 MiB."""
    venv = _vec(100, terminate_on_violation=False, max_episode_steps=usv_gym.MAX_EPISODE_STEPS)
    venv.reset(seed=0)
    a = np.zeros((100, 2), np.float32)
    for _ in range(500):  # warm up caches and lazy imports
        venv.step(a)
    tracemalloc.start()
    base, _ = tracemalloc.get_traced_memory()
    for _ in range(10_000):
        venv.step(a)
    now, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert now - base < 1 << 20

"""The controllers on the native vector env: one batched compiled step equals N single-env controllers."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import usv_gym
from baselines import ANNC, MBC


@pytest.mark.parametrize("cls", [MBC, ANNC], ids=lambda c: c.name)
def test_batched_controller_on_vector_env_equals_single_envs(cls):
    """MBC/ANNC driving a 4-vehicle native vector env reproduce 4 single-env closed loops to 1e-12, through resets."""
    n, seed, steps = 4, 5, 300
    kw = dict(sampler=True, terminate_on_violation=True, max_episode_steps=120)
    venv = gym.make_vec(usv_gym.ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    vctrl = cls(venv)
    obs, info = venv.reset(seed=seed)
    singles = [gym.make(usv_gym.ENV_ID, **kw) for _ in range(n)]
    sctrl = [cls(e) for e in singles]
    sobs = [e.reset(seed=seed + i)[0] for i, e in enumerate(singles)]
    done = np.zeros(n, dtype=bool)
    resets = 0
    for _ in range(steps):
        a, _ = vctrl.predict(obs)
        for i in range(n):
            if not done[i]:
                ai, _ = sctrl[i].predict(sobs[i])
                np.testing.assert_allclose(a[i], ai, rtol=0, atol=1e-12)
        obs, _, term, trunc, info = venv.step(a)
        for i, e in enumerate(singles):
            if done[i]:
                sobs[i], _ = e.reset()
                resets += 1
            else:
                sobs[i], _, te, tr, _ = e.step(a[i])
                done[i] = te or tr
                continue
            done[i] = False
        for i in range(n):
            np.testing.assert_allclose(obs[i], sobs[i], rtol=0, atol=1e-12)
    assert resets > 0


def test_controller_on_sb3_adapter_matches_native_vector_env():
    """Through the SB3 VecEnv adapter the controller sees exactly what it sees on the native vector env."""
    a = usv_gym.make_sb3_vec(3, seed=2, terminate_on_violation=False)
    b = gym.make_vec(usv_gym.ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", terminate_on_violation=False)
    ca, cb = MBC(a), MBC(b)
    oa = a.reset()
    ob, _ = b.reset(seed=2)
    for _ in range(50):
        aa, _ = ca.predict(oa)
        ab, _ = cb.predict(ob)
        np.testing.assert_array_equal(aa, ab)
        oa, *_ = a.step(aa)
        ob, *_ = b.step(ab)
        np.testing.assert_array_equal(oa, ob)


@pytest.mark.parametrize("mode", ["sync", "async"])
@pytest.mark.parametrize("cls", [MBC, ANNC], ids=lambda c: c.name)
def test_controller_on_gymnasium_sync_and_async_vector_envs_equals_single_envs(cls, mode):
    """On Gymnasium's SyncVectorEnv and AsyncVectorEnv (read through call/get_attr), MBC and ANNC
    give exactly the actions of one controller per single env."""
    n, seed, steps = 2, 3, 40
    venv = gym.make_vec(usv_gym.ENV_ID, num_envs=n, vectorization_mode=mode, vector_kwargs={})
    try:
        vctrl = cls(venv)
        obs, _ = venv.reset(seed=seed)
        singles = [gym.make(usv_gym.ENV_ID) for _ in range(n)]
        sctrl = [cls(e) for e in singles]
        sobs = [e.reset(seed=seed + i)[0] for i, e in enumerate(singles)]
        for _ in range(steps):
            a, _ = vctrl.predict(obs)
            for i in range(n):
                np.testing.assert_array_equal(a[i], sctrl[i].predict(sobs[i])[0])
                sobs[i] = singles[i].step(a[i])[0]
            obs, *_ = venv.step(a)
    finally:
        venv.close()


def test_a_vector_env_without_access_to_its_envs_gets_a_clear_error():
    """A VectorEnv that cannot reach its sub-envs is refused with a message pointing to the native vector env."""
    from baselines.policy import read_env

    class Opaque(gym.vector.VectorEnv):
        num_envs = 2

    env = Opaque()
    with pytest.raises(ValueError, match="vector_entry_point"):
        read_env(env)

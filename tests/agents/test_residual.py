"""The residual composition: exact reproduction of the controllers, info pass-through, vector form."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.vec_env import DummyVecEnv

import agents
import usv_gym
from agents.envs.residual import DEFAULT_SCALE_FRACTION, ResidualVecEnv, ResidualWrapper
from agents.policies.registry import make_residual_env
from baselines import ANNC, MBC

STEPS = 300  # 6 s of the paper scenario: the whole transient, where |τ_ref| is largest


def _controller_alone(cls, scenario: str, seed: int, steps: int):
    """The controller's own rollout: states, actions and infos."""
    env = usv_gym.make(scenario, terminate_on_violation=False)
    ctrl = cls(env)
    obs, info = env.reset(seed=seed)
    states, actions, infos = [info["state"]], [], [info]
    for _ in range(steps):
        a, _ = ctrl.predict(obs)
        obs, _, term, trunc, info = env.step(a)
        actions.append(a)
        states.append(info["state"])
        infos.append(info)
        assert not (term or trunc)
    return states, actions, infos


def _wrapped_zero(name: str, scenario: str, seed: int, steps: int):
    env = ResidualWrapper(usv_gym.make(scenario, terminate_on_violation=False), name, scale=(100.0, 100.0))
    obs, info = env.reset(seed=seed)
    states, inner, infos = [info["state"]], [], [info]
    for _ in range(steps):
        inner.append(np.clip(env.tau_ref / env.unwrapped.scenario.actuator.scale, -1, 1).astype(np.float32))
        obs, _, _, _, info = env.step(np.zeros(2, np.float32))
        states.append(info["state"])
        infos.append(info)
    return states, inner, infos


@pytest.mark.parametrize("cls,name", [(MBC, "mbc"), (ANNC, "annc")])
@pytest.mark.parametrize("scenario", ["paper", "paper-noisy", "paper-saturated"])
def test_zero_residual_reproduces_the_controller_exactly(cls, name, scenario):
    """With a = 0 the wrapped env follows the controller's own rollout float for float (states, actions)."""
    s_ref, a_ref, _ = _controller_alone(cls, scenario, 7, STEPS)
    s_res, a_res, _ = _wrapped_zero(name, scenario, 7, STEPS)
    for k, (x, y) in enumerate(zip(s_ref, s_res)):
        assert np.array_equal(x["eta"], y["eta"]) and np.array_equal(x["nu"], y["nu"]), f"step {k}"
    for k, (x, y) in enumerate(zip(a_ref, a_res)):
        assert np.array_equal(x, y), f"action of step {k}"


def test_info_passes_through_untouched_and_gains_tau_ref_and_residual():
    """Every env info key keeps its value; tau_ref is the controller's force; residual is scale * a."""
    _, _, infos_ref = _controller_alone(MBC, "paper", 3, 20)
    _, _, infos_res = _wrapped_zero("mbc", "paper", 3, 20)
    for step, (a, b) in enumerate(zip(infos_ref, infos_res)):
        assert set(b) == set(a) | {"tau_ref", "residual"}
        for k in a:
            if isinstance(a[k], dict):
                for kk in a[k]:
                    assert np.array_equal(a[k][kk], b[k][kk]), (k, kk)
            else:
                assert np.array_equal(a[k], b[k]), k
        assert np.array_equal(b["residual"], np.zeros(2))
        if step > 0:  # at reset tau_ref is the force for the first period, tau is still 0
            assert np.allclose(b["tau_ref"], b["tau"])  # zero residual, no saturation: τ = τ_ref


def test_observation_is_env_observation_plus_normalised_base_action():
    """obs = [env obs (21), clip(τ_ref / scale, -1, 1)] in the extended float32 Box."""
    env = ResidualWrapper(usv_gym.make("paper"), "mbc", scale=(100.0, 100.0))
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == (23,) and env.observation_space.contains(obs)
    scale = np.asarray(env.unwrapped.scenario.actuator.scale)
    assert np.array_equal(obs[-2:], np.clip(info["tau_ref"] / scale, -1, 1).astype(np.float32))
    assert np.array_equal(env.observation_space.low[:21], env.env.observation_space.low)
    assert np.all(env.observation_space.low[21:] == -1) and np.all(env.observation_space.high[21:] == 1)


def test_applied_force_is_saturated_sum_of_reference_and_residual():
    """τ = sat(τ_ref + scale a): on paper-saturated the applied force never exceeds (100 N, 50 N·m)."""
    env = ResidualWrapper(usv_gym.make("paper-saturated", terminate_on_violation=False), "mbc", scale=(80.0, 40.0))
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(50):
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        _, _, _, _, info = env.step(a)
        want = np.clip(info["tau_ref"] + np.array([80.0, 40.0]) * a.astype(float), [-100, -50], [100, 50])
        assert np.allclose(info["tau"], want, rtol=1e-6, atol=1e-9)  # the inner action is float32
        assert np.allclose(info["residual"], np.array([80.0, 40.0]) * a.astype(float))


def test_default_scale_is_a_fraction_of_the_actuator_scale():
    """scale=None: DEFAULT_SCALE_FRACTION of the actuator scale (100 N, 100 N·m on paper; 0.1, 0.075 in the lab)."""
    for scen, want in (("paper", (100.0, 100.0)), ("cybership-lab", (0.1, 0.075))):
        env = ResidualWrapper(usv_gym.make(scen), "mbc")
        env.reset(seed=0)
        _, _, _, _, info = env.step(np.ones(2, np.float32))
        assert np.allclose(info["residual"], want)
        assert DEFAULT_SCALE_FRACTION == 0.05


@pytest.mark.parametrize("bad", [(0.0, 1.0), (1.0,), "100", (np.nan, 1.0), (-5.0, 5.0)])
def test_bad_scale_or_saturation_raises(bad):
    """scale and saturation must be two finite positive numbers; the error names the argument and value."""
    with pytest.raises(ValueError, match="scale"):
        ResidualWrapper(usv_gym.make("paper"), "mbc", scale=bad)
    with pytest.raises(ValueError, match="saturation"):
        ResidualWrapper(usv_gym.make("paper"), "mbc", saturation=bad)
    with pytest.raises(ValueError, match="controller"):
        ResidualWrapper(usv_gym.make("paper"), "pid")


def test_registered_ids_pass_the_sb3_env_checker():
    """The convenience ids build a ResidualWrapper around MBC / ANNC with the scenario's horizon."""
    for env_id, cls in ((agents.RESIDUAL_MBC_ID, MBC), (agents.RESIDUAL_ANNC_ID, ANNC)):
        env = gym.make(env_id, scenario="paper-noisy", scale=(50.0, 50.0))
        check_env(env, warn=False)
        assert isinstance(env.get_wrapper_attr("controller"), cls)
    env = make_residual_env("annc", "cybership-lab")
    assert env.observation_space.shape == (23,)


def _single_runs(seeds, actions, scenario):
    out = []
    for i, seed in enumerate(seeds):
        env = ResidualWrapper(usv_gym.make(scenario, terminate_on_violation=True), "mbc", scale=(100.0, 50.0))
        obs, _ = env.reset(seed=seed)
        rec = []
        for a in actions[:, i]:
            nxt, r, term, trunc, info = env.step(a)
            done = term or trunc
            terminal = nxt if done else None
            if done:
                nxt, _ = env.reset()
            rec.append((nxt, r, done, info, terminal))
        out.append(rec)
    return out


@pytest.mark.parametrize("scenario", ["paper-saturated", "paper-noisy"])
def test_vec_env_equals_single_wrapped_envs(scenario):
    """ResidualVecEnv on a DummyVecEnv of 2 envs gives the trajectories of 2 single wrapped envs, through resets."""
    steps, seeds = 120, (11, 12)
    actions = np.random.default_rng(1).uniform(-1, 1, (steps, 2, 2)).astype(np.float32)
    single = _single_runs(seeds, actions, scenario)
    base = DummyVecEnv([lambda: usv_gym.make(scenario, terminate_on_violation=True)] * 2)
    base.seed(seeds[0])
    venv = ResidualVecEnv(base, "mbc", scale=(100.0, 50.0))
    venv.reset()
    n_done = 0
    for k in range(steps):
        obs, rew, dones, infos = venv.step(actions[k])
        for i in range(2):
            nxt, r, done, info, terminal = single[i][k]
            assert np.array_equal(obs[i], nxt), (k, i)
            assert rew[i] == np.float32(r) and bool(dones[i]) == done
            assert np.array_equal(infos[i]["state"]["eta"], info["state"]["eta"])
            assert np.array_equal(infos[i]["tau_ref"], info["tau_ref"])
            if done:
                n_done += 1
                assert np.array_equal(infos[i]["terminal_observation"], terminal)
    if scenario == "paper-saturated":
        assert n_done >= 4  # the test went through several resets


def test_vec_env_over_the_native_sb3_adapter_runs():
    """ResidualVecEnv also runs on usv_gym's SB3 adapter of the native vector env, through resets."""
    if not hasattr(usv_gym, "make_sb3_vec"):
        pytest.skip("usv_gym has no native SB3 adapter")
    venv = ResidualVecEnv(usv_gym.make_sb3_vec(3, seed=0, scenario="paper-saturated"), "annc")
    obs = venv.reset()
    assert obs.shape == (3, 23)
    n_done = 0
    for _ in range(80):
        obs, _, dones, infos = venv.step(np.zeros((3, 2), np.float32))
        n_done += int(dones.sum())
        for i in np.flatnonzero(dones):
            assert infos[i]["terminal_observation"].shape == (23,)
    assert n_done > 0 and "tau_ref" in infos[0] and np.all(np.isfinite(obs))


def test_vec_env_over_subprocesses_equals_dummy_vec_env():
    """ResidualVecEnv on a SubprocVecEnv (state read across processes) gives the DummyVecEnv steps exactly."""
    from stable_baselines3.common.vec_env import SubprocVecEnv

    def make():
        return usv_gym.make("paper-noisy", terminate_on_violation=False)

    actions = np.random.default_rng(2).uniform(-1, 1, (30, 2, 2)).astype(np.float32)
    runs = []
    for cls in (DummyVecEnv, SubprocVecEnv):
        base = cls([make, make])
        base.seed(21)
        venv = ResidualVecEnv(base, "annc", scale=(60.0, 60.0))
        obs = [venv.reset()]
        for a in actions:
            obs.append(venv.step(a)[0])
        venv.close()
        runs.append(np.stack(obs))
    assert np.array_equal(runs[0], runs[1])


@pytest.mark.parametrize(
    ("controller", "env_kwargs", "presaturate"),
    [
        ("mbc", {"sampler": True, "max_episode_steps": 40}, False),
        ("annc", {"scenario": "paper-noisy", "max_episode_steps": 50}, True),
        ("mbc", {"scenario": "cybership-lab", "max_episode_steps": 30}, True),
    ],
)
def test_fused_residual_vec_env_equals_separate_calls(controller, env_kwargs, presaturate):
    """On the native vector env the composition, env step and controller sample run as one
    compiled call; observations, rewards, dones and every info entry (the terminal observation
    with its terminal base action included) equal the separate calls', through episode ends."""
    from usv_gym import make_sb3_vec

    envs = [ResidualVecEnv(make_sb3_vec(3, seed=4, **env_kwargs), controller, fused=f, presaturate=presaturate)
            for f in (True, False)]  # fmt: skip
    assert envs[0]._fused is not None and envs[1]._fused is None
    np.testing.assert_array_equal(envs[0].reset(), envs[1].reset())
    rng = np.random.default_rng(0)
    ends = 0
    for k in range(120):
        a = rng.uniform(-1.2, 1.2, (3, 2)).astype(np.float32)
        (o1, r1, d1, i1), (o2, r2, d2, i2) = envs[0].step(a), envs[1].step(a)
        for x, y in ((o1, o2), (r1, r2), (d1, d2)):
            np.testing.assert_array_equal(x, y, err_msg=f"step {k}")
        for a1, a2 in zip(i1, i2, strict=True):
            assert set(a1) == set(a2)
            for key in a2:
                v1, v2 = a1[key], a2[key]
                for sub in v2 if isinstance(v2, dict) else [None]:
                    g, w = (v1, v2) if sub is None else (v1[sub], v2[sub])
                    np.testing.assert_array_equal(g, w, err_msg=f"step {k}, {key}")
        ends += int(d1.sum())
    assert ends > 0

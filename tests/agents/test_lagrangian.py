"""Lagrangian PPO (agents.training.lagrangian): the dual-ascent update and advantage combination on
hand-computed cases, the cost GAE against SB3's own estimator, and the multiplier moving the right
way in training on a cost signal the test controls."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.vec_env import DummyVecEnv

from agents.training.lagrangian import LagrangianPPO, combine_advantages, dual_ascent, gae


def test_dual_ascent_hand_computed():
    # λ + η (J_c - d), projected on [0, λ_max]
    assert dual_ascent(0.5, 30.0, 10.0, 0.1) == pytest.approx(2.5)
    assert dual_ascent(0.5, 0.0, 10.0, 0.1) == 0.0  # clipped at 0, never negative
    assert dual_ascent(0.5, 4.0, 10.0, 0.05) == pytest.approx(0.2)
    assert dual_ascent(9.0, 1000.0, 0.0, 1.0, lam_max=10.0) == 10.0
    with pytest.raises(ValueError, match="mean_cost"):
        dual_ascent(0.0, float("nan"), 1.0, 0.1)


def test_combine_advantages_hand_computed():
    # standardised reward and cost advantages mixed as (Â_r - λ Â_c) / (1 + λ)
    ar = np.array([1.0, -1.0, 1.0, -1.0])  # already zero-mean, unit std
    ac = np.array([3.0, 1.0, 1.0, 3.0])  # standardises to [1, -1, -1, 1]
    np.testing.assert_allclose(combine_advantages(ar, ac, 0.0), ar, atol=1e-6)
    np.testing.assert_allclose(combine_advantages(ar, ac, 1.0), [0.0, 0.0, 1.0, -1.0], atol=1e-6)
    np.testing.assert_allclose(combine_advantages(ar, ac, 3.0), [-0.5, 0.5, 1.0, -1.0], atol=1e-6)
    # no cost anywhere: the cost term vanishes whatever λ
    np.testing.assert_allclose(combine_advantages(ar, np.zeros(4), 5.0), ar / 6.0, atol=1e-6)


def test_cost_gae_equals_sb3_reward_gae():
    # the cost estimator is SB3's GAE applied to the cost signal: same advantages and returns
    rng = np.random.default_rng(0)
    n, m = 7, 3
    buf = RolloutBuffer(n, gym.spaces.Box(-1, 1, (2,)), gym.spaces.Box(-1, 1, (1,)), n_envs=m, gamma=0.9,
                        gae_lambda=0.8)  # fmt: skip
    c = rng.random((n, m))
    v = rng.random((n, m))
    starts = rng.random((n, m)) < 0.3
    for t in range(n):
        buf.add(np.zeros((m, 2)), np.zeros((m, 1)), c[t], starts[t], torch.tensor(v[t]), torch.zeros(m))
    last_v = rng.random(m)
    last_d = np.array([True, False, False])
    buf.compute_returns_and_advantage(torch.tensor(last_v), last_d)
    adv, ret = gae(c, v, starts.astype(np.float32), last_v, last_d, 0.9, 0.8)
    np.testing.assert_allclose(adv, buf.advantages, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(ret, buf.returns, rtol=1e-5, atol=1e-6)


class _CostEnv(gym.Env):
    """Episodes of 16 steps; ``info["cost"]`` is the test's constant ``cost``."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, cost: float) -> None:
        self.cost = cost
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self.np_random.uniform(-1, 1, 2).astype(np.float32), {}

    def step(self, action):
        self.t += 1
        obs = self.np_random.uniform(-1, 1, 2).astype(np.float32)
        return obs, -float(action[0] ** 2), False, self.t >= 16, {"cost": self.cost}


def _train(cost: float, lam0: float) -> LagrangianPPO:
    torch.set_num_threads(1)
    venv = DummyVecEnv([lambda: _CostEnv(cost)] * 2)
    model = LagrangianPPO(
        "MlpPolicy", venv, n_steps=32, batch_size=32, n_epochs=2, seed=0, device="cpu", cost_budget=4.0,
        lambda_init=lam0, lambda_lr=0.01, policy_kwargs={"net_arch": [8]},
    )  # fmt: skip
    model.learn(256)  # 4 rollouts of 32 steps x 2 envs; each ends 4 episodes of 16 steps
    return model


def test_multiplier_rises_when_cost_exceeds_budget_and_falls_when_under():
    # every step costs 1: episode cost 16 > budget 4 -> λ grows by 0.01 * 12 per rollout (4 rollouts)
    hot = _train(1.0, 0.0)
    assert hot.lambda_history == pytest.approx([0.12, 0.24, 0.36, 0.48])
    # no cost: λ falls by 0.01 * 4 per rollout from 0.1 and stops at 0
    cold = _train(0.0, 0.1)
    assert cold.lambda_history == pytest.approx([0.06, 0.02, 0.0, 0.0])
    # the cost critic moves towards the discounted cost-to-go (positive where costs are paid, 0
    # where none are); 8 gradient steps from the same initial weights separate the two clearly
    obs = np.random.default_rng(1).uniform(-1, 1, (64, 2))
    assert hot.cost_value(obs).mean() > cold.cost_value(obs).mean() + 0.2


def test_save_load_restores_multiplier_and_cost_critic(tmp_path):
    # a saved model loads with λ, the budget and the cost critic's weights
    model = _train(1.0, 0.0)
    model.save(tmp_path / "m.zip")
    back = LagrangianPPO.load(tmp_path / "m.zip", device="cpu")
    assert back.lagrange_multiplier == pytest.approx(model.lagrange_multiplier) and back.cost_budget == 4.0
    sd0, sd1 = model.cost_critic.state_dict(), back.cost_critic.state_dict()
    assert all(torch.equal(sd0[k], sd1[k]) for k in sd0)


def test_bad_options_are_refused():
    venv = DummyVecEnv([lambda: _CostEnv(0.0)])
    with pytest.raises(ValueError, match="cost_budget"):
        LagrangianPPO("MlpPolicy", venv, cost_budget=-1.0)
    with pytest.raises(ValueError, match="lambda_init"):
        LagrangianPPO("MlpPolicy", venv, lambda_init=5.0, lambda_max=1.0)


def test_residual_lagppo_through_the_sweep_trains_saves_and_evaluates(tmp_path):
    # a lagppo family of the sweep: trained on the residual env (the env's own cost), saved with its
    # class in meta.json, loaded back by the evaluation (agents.format) and aggregated
    from agents.lab import sweep as sw

    from .conftest import MBC_ID, TINY_PPO, write_config

    cfg = write_config(tmp_path, TINY_PPO, "ppo.yml")
    spec = sw.parse_sweep({
        "name": "lag", "seeds": [41],
        "families": [{"name": "lag-tiny", "kind": "lagppo", "algo": "ppo", "env": MBC_ID, "config": str(cfg),
                      "timesteps": 128, "options": {"cost_budget": 1.0, "lambda_lr": 0.05}}],
        "evaluation": {"scenarios": ["paper-saturated"], "episodes": 1, "baselines": [], "max_steps": 20},
    })  # fmt: skip
    sw.run_sweep(spec, tmp_path / "o", use_ray=False, report=lambda _: None)
    import json

    run = tmp_path / "o" / "runs" / "lag-tiny" / "seed-41"
    assert json.loads((run / "meta.json").read_text())["algo_class"] == "agents.training.lagrangian.LagrangianPPO"
    from agents.training.train import latest_checkpoint

    back = LagrangianPPO.load(latest_checkpoint(run)[1], device="cpu")  # the SB3 checkpoint keeps the class's settings
    assert back.cost_budget == 1.0 and back.lambda_lr == 0.05
    agg = json.loads((tmp_path / "o" / "aggregate.json").read_text())
    assert agg["families"]["lag-tiny"]["paper-saturated"]["n_episodes"] == 1

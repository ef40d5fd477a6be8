"""Training: reproducible seeded runs, save/load round trips, space checks, the CLI with --resume."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch

from agents.envs import make_vec
from agents.envs.seeds import EVAL_SEEDS, TRAIN_SEEDS, assert_disjoint, check_train_seed, eval_seeds
from agents.format import save_agent
from agents.policies import load_agent
from agents.training.config import parse_entry
from agents.training.train import build_env, build_model, latest_checkpoint, main

from .conftest import MBC_ID, TINY_PPO, TINY_SAC, rewrite_agent, write_config


def _tiny_cfg(tmp_path):
    import yaml

    return parse_entry("ppo", MBC_ID, yaml.safe_load(TINY_PPO)[MBC_ID])


def _params(model):
    return {k: v.clone() for k, v in model.policy.state_dict().items()}


def _train(cfg, seed):
    torch.set_num_threads(1)
    venv = build_env(cfg, seed=seed)
    model = build_model(cfg, venv, seed=seed)
    model.learn(256)
    return model, venv


def test_seeded_tiny_training_is_reproducible_bit_for_bit(tmp_path):
    """Two 256-step PPO runs with the same seed (1 thread) end with identical weights and VecNormalize stats."""
    cfg = _tiny_cfg(tmp_path)
    m1, v1 = _train(cfg, 3)
    m2, v2 = _train(cfg, 3)
    p1, p2 = _params(m1), _params(m2)
    assert all(torch.equal(p1[k], p2[k]) for k in p1)
    assert np.array_equal(v1.obs_rms.mean, v2.obs_rms.mean) and np.array_equal(v1.obs_rms.var, v2.obs_rms.var)
    m3, _ = _train(cfg, 4)
    assert not all(torch.equal(p1[k], v) for k, v in _params(m3).items())


def test_save_load_round_trip_restores_weights_predictions_and_stats(tmp_path):
    """Saved pickle-free and loaded: equal parameters, equal deterministic actions, equal VecNormalize stats."""
    cfg = _tiny_cfg(tmp_path)
    model, venv = _train(cfg, 8)
    save_agent(model, tmp_path / "a", meta={"algo": "ppo", "env_id": MBC_ID, "controller": "mbc",
                                            "residual_kwargs": {}})  # fmt: skip
    bare = make_vec(2, scenario="paper")
    loaded, env = load_agent(tmp_path / "a", bare, training=True)
    p0, p1 = _params(model), {k: v.clone() for k, v in loaded.state_dict().items()}
    assert p0.keys() == p1.keys() and all(torch.equal(p0[k], p1[k]) for k in p0)
    assert np.array_equal(env.obs_rms.mean, venv.obs_rms.mean) and np.array_equal(env.obs_rms.var, venv.obs_rms.var)
    assert env.ret_rms.var == pytest.approx(venv.ret_rms.var, rel=0, abs=0)
    assert env.obs_rms.count == venv.obs_rms.count
    obs = np.random.default_rng(0).normal(size=(16, 23)).astype(np.float32)
    a0, _ = model.predict(obs, deterministic=True)
    a1, _ = loaded.predict(obs, deterministic=True)
    assert np.array_equal(a0, a1)
    assert not list((tmp_path / "a").glob("*.pkl")) and not list((tmp_path / "a").glob("*.zip"))  # nothing pickled


def test_loading_into_an_env_with_other_spaces_names_both(tmp_path, tiny_agent):
    """A residual agent (23 observations) whose manifest is rewritten consistently as a bare-env agent fails
    against the bare env (21) with both spaces in the message."""
    bad = tmp_path / "bad"
    shutil.copytree(tiny_agent, bad)
    rewrite_agent(bad, manifest={"env_id": "UnderactuatedUSV-v0", "controller": None, "residual_kwargs": {}},
                  meta={"env_id": "UnderactuatedUSV-v0", "controller": None})  # fmt: skip
    with pytest.raises(ValueError) as exc:
        load_agent(bad, make_vec(1, scenario="paper"))
    msg = str(exc.value)
    assert "observation space" in msg and "(23,)" in msg and "(21,)" in msg


def test_training_and_evaluation_seeds_are_disjoint():
    """Seed ranges do not overlap; training refuses evaluation seeds; evaluation seeds are never training seeds."""
    assert_disjoint()
    check_train_seed(0, 4)
    with pytest.raises(ValueError, match="training seeds"):
        check_train_seed(EVAL_SEEDS.start, 1)
    with pytest.raises(ValueError, match="training seeds"):
        check_train_seed(TRAIN_SEEDS.stop - 1, 2)
    assert not set(eval_seeds(10)) & set(range(0, 10_000))


def test_training_cli_runs_end_to_end_and_resumes_from_the_last_checkpoint(tmp_path, capsys):
    """The CLI writes model, VecNormalize stats, meta, monitor, TensorBoard, checkpoints; --resume keeps the count.
    It reports progress as it goes and ends by saying where it saved and how to evaluate."""
    cfg = write_config(tmp_path, TINY_SAC, "sac.yml")
    out = tmp_path / "sac-run"
    assert main(["--algo", "sac", "--env", MBC_ID, "--timesteps", "200", "--seed", "9", "--out", str(out),
                 "--config", str(cfg)]) == 0  # fmt: skip
    for f in ("manifest.json", "policy.npz", "vecnormalize.npz", "reference_actions.npz", "meta.json", "progress.csv"):
        assert (out / f).exists(), f
    assert not (out / "model.zip").exists() and not (out / "vecnormalize.pkl").exists()
    said = capsys.readouterr().out.splitlines()
    assert any(ln.startswith("train: ") and "/200 steps" in ln for ln in said)
    assert said[-1].startswith(f"train: saved the agent to {out}; evaluate it with: usv-benchmark")
    assert list((out / "monitor").glob("*.monitor.csv")) and list((out / "tb").iterdir())
    steps, _ = latest_checkpoint(out)
    assert steps == 200
    assert (out / "checkpoints" / "model_replay_buffer_200_steps.pkl").exists()
    meta = json.loads((out / "meta.json").read_text())
    assert meta["seed"] == 9 and meta["algo"] == "sac" and meta["env_id"] == MBC_ID and meta["num_timesteps"] == 200
    assert meta["wall_time_s"] > 0 and "stable_baselines3" in meta["versions"] and "--seed 9" in meta["command"][0]
    with pytest.raises(SystemExit, match="already holds a run"):
        main(["--algo", "sac", "--env", MBC_ID, "--out", str(out), "--config", str(cfg)])
    assert main(["--resume", str(out), "--timesteps", "300", "--no-progress"]) == 0
    meta = json.loads((out / "meta.json").read_text())
    assert meta["num_timesteps"] == 300 and len(meta["sessions"]) == 2
    assert meta["sessions"][1]["from_timesteps"] == 200 and "--resume" in meta["command"][1]
    assert latest_checkpoint(out)[0] == 300
    assert len(list((out / "checkpoints").glob("model_replay_buffer_*.pkl"))) == 1  # only the newest is kept
    lines = [ln for f in sorted((out / "monitor").glob("*.monitor.csv")) for ln in f.read_text().splitlines()]
    episodes = [ln for ln in lines if ln[:1] not in ("#", "r")]
    assert len(episodes) == 6  # 40-step episodes: 2 per env in the first session, 1 per env after the resume


def test_training_refuses_evaluation_seeds(tmp_path):
    """The CLI rejects a seed from the evaluation range before building anything."""
    cfg = write_config(tmp_path, TINY_SAC, "sac.yml")
    with pytest.raises(ValueError, match="training seeds"):
        main(["--algo", "sac", "--env", MBC_ID, "--seed", str(EVAL_SEEDS.start), "--out", str(tmp_path / "x"),
              "--config", str(cfg), "--no-progress"])  # fmt: skip

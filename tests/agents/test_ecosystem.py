"""The RL ecosystem's conventions: sb3-contrib algorithms train through the CLI; the shipped
hyperparameter files mean the same to rl_zoo3 as to agents.training.train, and rl_zoo3 trains from them."""

from __future__ import annotations

import inspect
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch.nn as nn
import yaml

from agents.format import ALGO_CLASSES
from agents.training.config import ALGOS, HYPERPARAMS_DIR, TRAIN_SECTION, load_file, parse_python_value

from .conftest import MBC_ID

ROOT = Path(__file__).resolve().parents[2]
#: Keys rl_zoo3 consumes itself and never passes to the algorithm's constructor.
ZOO_KEYS = {"n_timesteps", "n_envs", "normalize", "env_kwargs", "policy", "policy_kwargs", "noise_type", "noise_std",
            "frame_stack", "env_wrapper", "callback", "monitor_kwargs"}  # fmt: skip


@pytest.mark.parametrize("algo", ALGOS)
def test_rl_zoo_reads_each_shipped_entry_as_agents_train_does(algo):
    """For every entry: rl_zoo3's eval of policy_kwargs (with nn in scope) equals our parsed
    policy kwargs, every key rl_zoo3 hands to the algorithm is a keyword of its constructor, and
    only the agents.training.train section holds keys rl_zoo3 does not know."""
    raw = yaml.safe_load((HYPERPARAMS_DIR / f"{algo}.yml").read_text())
    parsed = load_file(HYPERPARAMS_DIR / f"{algo}.yml", algo)
    params = set(inspect.signature(ALGO_CLASSES[algo]).parameters)
    for env_id, entry in raw.items():
        if env_id == TRAIN_SECTION:
            continue
        zoo_kwargs = eval(entry["policy_kwargs"], {"nn": nn, "dict": dict})  # what rl_zoo3 does
        ours = parsed[env_id].policy_kwargs.to_sb3()
        assert zoo_kwargs == ours, env_id
        assert set(entry) - ZOO_KEYS <= params, (env_id, set(entry) - ZOO_KEYS - params)
        assert entry["policy"] == parsed[env_id].policy
        for k in ("checkpoint_freq", "shaping"):
            assert k not in entry
        assert "mix" not in entry.get("env_kwargs", {})


def test_python_values_are_parsed_never_evaluated():
    """rl_zoo3's expression syntax is read as data; calls, imports and names other than nn.<activation> are refused."""
    text = "dict(net_arch=dict(pi=[64], vf=[32, 32]), activation_fn=nn.Tanh, log_std_init=-2.0)"
    expected = {"net_arch": {"pi": [64], "vf": [32, 32]}, "activation_fn": "tanh", "log_std_init": -2.0}
    assert parse_python_value(text) == expected
    assert parse_python_value("{'norm_obs': True, 'norm_reward': False}") == {"norm_obs": True, "norm_reward": False}
    for bad in ("__import__('os').getcwd()", "dict(a=open('x'))", "nn.Module", "lambda: 1", "dict(**x)", "[1, 2"):
        with pytest.raises(ValueError):
            parse_python_value(bad)


@pytest.mark.parametrize("algo", ["tqc", "crossq", "ppo_lstm", "trpo"])
def test_sb3_contrib_algorithms_train_and_save_through_the_cli(algo, tmp_path):
    """A few dozen steps of each sb3-contrib algorithm on the residual env, from a YAML entry,
    through `python -m agents.training.train`, leave an agent that loads (pickle-free, its reference
    actions replayed) as that algorithm's policy and acts in [-1, 1]."""
    from agents.envs import make_vec
    from agents.format import policy_class, read_meta
    from agents.policies import load_agent
    from agents.training.train import main

    on_policy = algo in ("ppo_lstm", "trpo")
    sep = "\n      "
    extra = sep.join(["n_steps: 16", "batch_size: 16"] if on_policy else ["learning_starts: 8", "batch_size: 8",
                                                                          "buffer_size: 200"])  # fmt: skip
    if algo == "ppo_lstm":
        extra += "\n      n_epochs: 1"
    policy = "MlpLstmPolicy" if algo == "ppo_lstm" else "MlpPolicy"
    cfg = tmp_path / f"{algo}.yml"
    cfg.write_text(
        f"""
    {MBC_ID}:
      n_timesteps: 32
      policy: {policy}
      n_envs: 2
      env_kwargs: {{scenario: paper-noisy, max_episode_steps: 20}}
      normalize: true
      policy_kwargs: "dict(net_arch=[8], activation_fn=nn.Tanh)"
      {extra}
    agents.train:
      {MBC_ID}: {{checkpoint_freq: 16}}
    """.replace("\n    ", "\n")
    )
    out = tmp_path / "run"
    assert main(["--algo", algo, "--env", MBC_ID, "--seed", "7", "--out", str(out), "--config", str(cfg),
                 "--no-progress"]) == 0  # fmt: skip
    policy, env = load_agent(out, make_vec(1, scenario="paper"))  # the pickle-free format, verified on load
    assert isinstance(policy, policy_class(algo)) and read_meta(out)["num_timesteps"] >= 32
    actions, _ = policy.predict(env.reset(), deterministic=True)
    assert actions.shape == (1, 2) and np.all(np.abs(actions) <= 1)


def test_rl_zoo3_trains_the_bare_env_from_the_shipped_file(tmp_path):
    """`python -m rl_zoo3.train --algo ppo --env UnderactuatedUSV-v0 --gym-packages usv_gym
    --conf-file agents/training/hyperparams/ppo.yml` runs (a few hundred steps) and saves a model."""
    pytest.importorskip("rl_zoo3")
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "UnderactuatedUSV-v0",
           "--gym-packages", "usv_gym", "--conf-file", str(HYPERPARAMS_DIR / "ppo.yml"), "-n", "256",
           "--eval-freq", "-1", "--log-folder", str(tmp_path), "--seed", "3", "--hyperparams", "n_envs:1",
           "n_steps:128", "batch_size:64", "n_epochs:1"]  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-3000:]
    saved = list(tmp_path.glob("ppo/UnderactuatedUSV-v0_*/UnderactuatedUSV-v0.zip"))
    assert saved, out.stdout[-2000:]

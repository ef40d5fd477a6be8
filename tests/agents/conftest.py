"""Shared tiny configs and a tiny trained agent (seconds, not minutes: learning is a benchmark)."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import pytest

MBC_ID = "UnderactuatedUSV-ResidualMBC-v0"

TINY_PPO = textwrap.dedent(f"""
    {MBC_ID}:
      n_timesteps: 256
      n_envs: 2
      checkpoint_freq: 128
      env_kwargs: {{scenario: paper, mix: degraded, max_episode_steps: 100, terminate_on_violation: true}}
      normalize: {{norm_obs: true, norm_reward: true}}
      shaping: {{margin_threshold: 0.2, margin_weight: 0.5, action_weight: 0.05, alive_bonus: 1.0}}
      policy_kwargs: {{net_arch: [16, 16], activation_fn: tanh, log_std_init: -2.0}}
      n_steps: 64
      batch_size: 64
      n_epochs: 2
""")

TINY_SAC = textwrap.dedent(f"""
    {MBC_ID}:
      n_timesteps: 200
      n_envs: 2
      checkpoint_freq: 100
      env_kwargs: {{scenario: paper-noisy, max_episode_steps: 40}}
      normalize: true
      policy_kwargs: {{net_arch: [16, 16], log_std_init: -3.0}}
      buffer_size: 1000
      learning_starts: 40
      batch_size: 32
      use_sde: true
""")


def rewrite_agent(path: Path, *, manifest: dict | None = None, meta: dict | None = None) -> None:
    """Change fields of an agent's manifest and meta.json and re-hash, as a consistent forger would."""
    from agents.format import MANIFEST_FILE, META_FILE, sha256

    man = json.loads((path / MANIFEST_FILE).read_text())
    man.update(manifest or {})
    if meta:
        m = json.loads((path / META_FILE).read_text())
        m.update(meta)
        (path / META_FILE).write_text(json.dumps(m))
    for name in man["files"]:
        if (path / name).exists():
            man["files"][name] = {"sha256": sha256(path / name), "bytes": (path / name).stat().st_size}
    (path / MANIFEST_FILE).write_text(json.dumps(man))


def write_config(tmp: Path, text: str, name: str) -> Path:
    path = tmp / name
    path.write_text(text)
    return path


@pytest.fixture(scope="session")
def tiny_agent(tmp_path_factory) -> Path:
    """A residual-MBC PPO agent trained for 256 steps through the CLI (shared, read-only)."""
    from agents.training.train import main

    tmp = tmp_path_factory.mktemp("tiny_agent")
    cfg = write_config(tmp, TINY_PPO, "ppo.yml")
    out = tmp / "ppo-tiny"
    assert main(["--algo", "ppo", "--env", MBC_ID, "--seed", "5", "--out", str(out), "--config", str(cfg),
                 "--no-progress"]) == 0  # fmt: skip
    return out

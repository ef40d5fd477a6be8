"""The command lines of ``usv-train`` and ``usv-agent``: their parsers only, importing neither
Stable-Baselines3 nor torch, so that ``--help`` answers at once (:mod:`agents.cli`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from agents.envs import seeds as seeding
from agents.training.config import ALGOS, ENV_IDS

__all__ = ["train_parser", "agent_parser"]

TRAIN_DESCRIPTION = "Train an SB3 agent on a bare or residual env from the YAML hyperparameters."


def train_parser() -> argparse.ArgumentParser:
    """``python -m agents.training.train`` / ``usv-train``."""
    p = argparse.ArgumentParser(prog="python -m agents.training.train", description=TRAIN_DESCRIPTION)
    p.add_argument("--algo", choices=ALGOS, help="algorithm (rl_zoo3's names: SB3's and sb3-contrib's)")
    p.add_argument("--env", choices=ENV_IDS, help="env id (the key of the hyperparameter entry)")
    p.add_argument("--timesteps", type=int, help="total timesteps (default: the entry's n_timesteps)")
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help=f"training seed in [{seeding.TRAIN_SEEDS.start}, {seeding.TRAIN_SEEDS.stop})",
    )
    p.add_argument("--out", type=Path, help="output directory")
    p.add_argument("--config", type=Path, help="hyperparameter YAML (default agents/training/hyperparams/<algo>.yml)")
    p.add_argument("--resume", type=Path, metavar="DIR", help="continue the run in DIR from its last checkpoint")
    p.add_argument("--name", help="agent name recorded in meta.json (default: the output directory's name)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def agent_parser() -> argparse.ArgumentParser:
    """``usv-agent verify|convert``."""
    p = argparse.ArgumentParser(prog="usv-agent", description="Check or convert agent directories.")
    sub = p.add_subparsers(dest="cmd", required=True)
    v = sub.add_parser("verify", help="check an agent directory (manifest, hashes, weights, statistics)")
    v.add_argument("dirs", type=Path, nargs="+")
    c = sub.add_parser("convert", help="rewrite a Stable-Baselines3 agent (model.zip, vecnormalize.pkl) safely")
    c.add_argument("src", type=Path)
    c.add_argument("--out", type=Path, default=None, help="output directory (default: in place)")
    c.add_argument("--trust", action="store_true", help="I made these files: reading them runs their code")
    return p

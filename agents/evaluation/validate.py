"""Validation during development: an agent against its base controller on fresh draws of the
training distribution, with validation seeds (disjoint from training and evaluation seeds).

    python -m agents.evaluation.validate DIR [--episodes K] [--max-steps N]

Hyperparameters were chosen on this, never on the benchmark's evaluation seeds or scenarios.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from agents.envs import draw_degraded
from agents.envs.seeds import VALIDATION_SEEDS
from agents.evaluation.evaluate import PolicySpec, baseline_policy, evaluate, trained_policy
from agents.format import BASE_DIR
from usv_gym.cli import run_cli

__all__ = ["validation_scenarios", "main"]


def validation_scenarios(k: int, *, base: str = "paper"):
    """``k`` draws of the degraded training distribution from validation seeds, with their seeds."""
    seeds = [VALIDATION_SEEDS.start + i for i in range(k)]
    return [draw_degraded(np.random.default_rng(s), base) for s in seeds], seeds


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m agents.evaluation.validate")
    p.add_argument("agent", type=Path)
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--max-steps", type=int, default=None)
    args = p.parse_args(argv)
    spec = trained_policy(args.agent)
    scens, seeds = validation_scenarios(args.episodes)
    if spec.controller == "agent":  # a residual around a trained agent: that agent is the base
        base = trained_policy(Path(args.agent) / BASE_DIR)
        policies = [spec, PolicySpec(name=f"{base.name} (base)", kind="trained", path=base.path)]
    else:
        policies = [spec] + ([baseline_policy(spec.controller)] if spec.controller else [])
    res = {pol.name: evaluate(pol, scens, seeds, max_steps=args.max_steps) for pol in policies}
    print(f"{'scenario':28s}" + "".join(f"{name:>14s}" for name in res))
    for i, s in enumerate(scens):
        print(f"{s.name:28s}" + "".join(f"{res[n][i]['episode_cost']:14.0f}" for n in res))
    for n, rows in res.items():
        c = np.array([r["episode_cost"] for r in rows])
        v = np.mean([r["violated"] for r in rows])
        print(
            f"{n}: mean cost {c.mean():.1f}, violation rate {v:.2f}, "
            f"mean return {np.mean([r['env_return'] for r in rows]):.0f}"
        )
    return 0


def cli() -> int:
    """The console entry point: user errors as one line and exit status 2 (``--debug``: traceback)."""
    return run_cli(main, prog="python -m agents.evaluation.validate")


if __name__ == "__main__":
    sys.exit(cli())

"""Rendering rate: frames per second of ``rgb_array`` rendering with MBC driving a scenario.

python -m benchmarks.render [--scenario paper] [--frames 200] [--repeats 5] [--save frame.png]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import gymnasium as gym
import matplotlib.pyplot as plt

import usv_gym  # noqa: F401  (registers the env)
from baselines import MBC
from usv_gym.cli import run_cli
from usv_gym.env import UnderactuatedUSVEnv


def main(argv: list[str] | None = None) -> int:
    """``python -m benchmarks.render``: frames per second of ``rgb_array`` rendering, with MBC
    driving the paper scenario, min / median / max over repeats."""
    p = argparse.ArgumentParser(prog="python -m benchmarks.render", description=main.__doc__)
    p.add_argument("--scenario", default="paper")
    p.add_argument("--frames", type=int, default=200, help="frames per repeat (one per control period)")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--save", default=None, help="write the last frame to this PNG file")
    args = p.parse_args(argv)

    rates = []
    frame = None
    for rep in range(args.repeats + 1):  # the first repeat warms up compiled code and fonts
        env = gym.make("UnderactuatedUSV-v0", scenario=args.scenario, render_mode="rgb_array",
                       terminate_on_violation=False)  # fmt: skip
        assert isinstance(env.unwrapped, UnderactuatedUSVEnv)
        ctrl = MBC(env)
        obs, _ = env.reset(seed=rep)
        env.render()
        elapsed = 0.0
        for _ in range(args.frames):
            action = ctrl.predict(obs)[0]
            obs, *_ = env.step(action)
            t0 = time.perf_counter()
            frame = env.render()
            elapsed += time.perf_counter() - t0
        env.close()
        if rep:
            rates.append(args.frames / elapsed)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"rgb_array rendering, {args.scenario}, {args.frames} frames x {args.repeats} repeats, "
          f"frame {frame.shape[1]}x{frame.shape[0]}: min {min(rates):.1f} / median {statistics.median(rates):.1f} "
          f"/ max {max(rates):.1f} frames/s (render() alone; load {load:.1f}, {os.cpu_count()} CPUs)")  # fmt: skip
    if args.save:
        plt.imsave(args.save, frame)
    return 0


def cli() -> int:
    """The console entry point: user errors as one line and exit status 2 (``--debug``: traceback)."""
    return run_cli(main, prog="python -m benchmarks.render")


if __name__ == "__main__":
    sys.exit(cli())

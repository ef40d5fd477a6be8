"""``usv-enjoy``: run a shipped agent, an agent directory, MBC or ANNC on a scenario and print each
episode's cost, violation and return, then a one-line summary; ``--video`` records the first
episode as an mp4.

The episodes are those of :func:`agents.evaluation.evaluate.evaluate` (one per seed, the env
never terminating on a violation, so the cost counts every step outside the bounds):

.. code-block:: bash

    usv-enjoy lagppo-residual-mbc-paper --scenario paper-noisy --episodes 5
    usv-enjoy mbc --scenario paper --episodes 1 --video mbc-paper.mp4
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import warnings
from pathlib import Path
from typing import Any

from agents.evaluation.arguments import check_episode_args, enjoy_parser
from agents.evaluation.evaluate import PolicySpec, as_policy_spec, evaluate, run_episodes
from agents.policies.load import trained_scenario
from usv_gym.cli import MissingExtra, run_cli
from usv_gym.scenarios import Scenario

__all__ = ["policy_and_scenario", "record_video", "format_row", "main", "cli"]

#: The scenario of a reference controller when none is given.
DEFAULT_SCENARIO = "paper"


def policy_and_scenario(policy: str, scenario: str | Scenario | None) -> tuple[PolicySpec, Scenario]:
    """The policy named on a command line (``mbc``, ``annc``, ``nmpc``, a shipped agent's name, an
    agent directory or ``package.module:factory``) and the scenario to run it on: ``scenario`` (a
    name, ``package.module:factory`` or a YAML file), by default the one a trained agent was
    trained on, else ``paper``.

    Raises
    ------
    ValueError
        An unknown policy or scenario, naming it.
    """
    from agents.envs.custom import load_scenario

    spec = as_policy_spec(policy)
    if scenario is None:
        scenario = (trained_scenario(spec.path) if spec.kind == "trained" else None) or DEFAULT_SCENARIO
    return spec, load_scenario(scenario)


def _need_moviepy() -> None:
    try:
        import moviepy  # noqa: F401  # gymnasium's RecordVideo writes through it
    except ImportError:
        raise MissingExtra("--video needs moviepy: pip install 'usv-gym[video]'") from None


def record_video(
    policy: Any, scenario: str | Scenario, seed: int, out: str | Path, *, max_steps: int | None = None
) -> Path:
    """The episode of ``policy`` on ``scenario`` with ``seed`` recorded to the mp4 ``out``
    (gymnasium's ``RecordVideo`` on the bare env, ``render_mode="rgb_array"``); returns ``out``.

    Raises
    ------
    usv_gym.cli.MissingExtra
        moviepy is not installed (``pip install 'usv-gym[video]'``).
    """
    _need_moviepy()
    from gymnasium.wrappers import RecordVideo

    out = Path(out)
    if out.suffix.lower() != ".mp4":
        raise ValueError(f"--video {out}: the video is an mp4; give a file name ending in .mp4")
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out.parent, prefix=".usv-video-") as tmp:
        folder = Path(tmp) / "video"  # a new folder: RecordVideo warns about overwriting an existing one

        def wrap(i: int, env: Any) -> Any:
            # episode 0 only: the vec env resets a finished env once more before the batch ends
            return RecordVideo(env, str(folder), episode_trigger=lambda e: e == 0, name_prefix="usv")

        run_episodes(policy, [scenario], [seed], max_steps=max_steps, render_mode="rgb_array", wrap=wrap)
        videos = sorted(folder.glob("*.mp4"))
        if not videos:
            raise OSError(f"--video {out}: RecordVideo wrote no file")
        shutil.move(str(videos[0]), out)
    return out


def format_row(k: int, row: dict[str, Any]) -> str:
    """One episode as a line: seed, steps, cost (steps outside the bounds), violation, margin, return."""
    fault = f"  fault: {row['fault']}" if row["fault"] else ""
    return (f"episode {k}  seed {row['seed']}  steps {row['steps']}  cost {row['episode_cost']:g}  "
            f"violated {'yes' if row['violated'] else 'no'}  min margin {row['min_margin']:.3f}  "
            f"return {row['env_return']:.2f}{fault}")  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    args = enjoy_parser().parse_args(argv)
    check_episode_args(args)
    if args.video is not None:  # before the episodes, not after them
        if args.video.suffix.lower() != ".mp4":
            raise SystemExit(f"--video {args.video}: the video is an mp4; give a file name ending in .mp4")
        _need_moviepy()
    spec, scenario = policy_and_scenario(args.policy, args.scenario)
    seeds = list(range(args.seed, args.seed + args.episodes))
    with warnings.catch_warnings():
        # the steady-state RMS columns are not shown here, so a short episode is no concern
        warnings.filterwarnings("ignore", message="the episodes of .* end before the steady window")
        rows = evaluate(spec, scenario, seeds, max_steps=args.max_steps)
    print(f"{spec.name} on {scenario.name}:")
    for k, row in enumerate(rows):
        print(format_row(k, row))
    n = len(rows)
    violated = sum(r["violated"] for r in rows)
    print(f"summary: {n} episode(s), mean cost {sum(r['episode_cost'] for r in rows) / n:g}, "
          f"{violated}/{n} violated, mean return {sum(r['env_return'] for r in rows) / n:.2f}")  # fmt: skip
    if args.video is not None:
        path = record_video(spec, scenario, seeds[0], args.video, max_steps=args.max_steps)
        print(f"video of episode 0 (seed {seeds[0]}): {path}")
    return 0


def cli() -> int:
    """The console entry point: user errors as one line and exit status 2 (``--debug``: traceback)."""
    return run_cli(main, prog="usv-enjoy")


if __name__ == "__main__":
    sys.exit(cli())

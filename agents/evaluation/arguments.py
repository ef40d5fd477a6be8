"""The command lines of ``usv-benchmark``, ``usv-enjoy`` and ``usv-dataset``: their parsers and the
names they offer, importing neither Stable-Baselines3 nor torch, so that ``--help`` answers at once
(:mod:`agents.cli`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from agents.envs.seeds import EVAL_SEEDS
from agents.evaluation.suites import RESULTS

__all__ = ["SUITES", "DEFAULT_BASELINES", "FEASIBILITY_FILE", "benchmark_parser", "enjoy_parser", "dataset_parser",
           "check_episode_args"]  # fmt: skip

SUITES: dict[str, tuple[str, ...]] = {
    "default": (
        "paper",
        "paper-limited",
        "paper-saturated",
        "paper-noisy",
        "paper-mismatch",
        "paper-2x",
        "paper-4x",
        "cybership-lab",
        "station-keeping",
        "station-keeping-lab",
    ),  # fmt: skip
    "tiny": ("paper", "paper-noisy"),
}
#: Reference controllers in the benchmark by default (keys of ``baselines.CONTROLLERS``).
DEFAULT_BASELINES = ("mbc", "annc", "nmpc", "nmpc-oracle")
#: Where the benchmark looks for the feasibility verdicts of its scenarios.
FEASIBILITY_FILE = RESULTS / "feasibility" / "feasibility.json"


def benchmark_parser() -> argparse.ArgumentParser:
    """``python -m agents.evaluation.benchmark`` / ``usv-benchmark``."""
    p = argparse.ArgumentParser(
        prog="python -m agents.evaluation.benchmark", description="Benchmark MBC, ANNC and trained agents."
    )
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--episodes", type=int, default=5, help="episodes (evaluation seeds) per policy and scenario")
    p.add_argument("--suite", choices=sorted(SUITES), default="default")
    p.add_argument("--agents", type=Path, nargs="*", default=None,
                   help="trained agent directories (default: every one in agents/trained/)")  # fmt: skip
    p.add_argument("--baselines", nargs="*", default=list(DEFAULT_BASELINES), metavar="KEY",
                   help=f"reference controllers (default: {' '.join(DEFAULT_BASELINES)}; the MPCs take about a "
                   "minute per episode)")  # fmt: skip
    p.add_argument("--no-baselines", action="store_true", help="no reference controllers at all")
    p.add_argument("--feasibility", type=Path, default=FEASIBILITY_FILE,
                   help="feasibility.json whose verdicts label the scenarios")  # fmt: skip
    p.add_argument("--policy", action="append", default=[], metavar="PKG.MODULE:FACTORY",
                   help="your own policy: factory(venv) returns an object with SB3's predict (repeatable)")  # fmt: skip
    p.add_argument("--scenario", action="append", default=[], metavar="NAME|PKG.MODULE:FACTORY|FILE.yml",
                   help="run these scenarios instead of --suite: a name, a factory returning a usv_gym.Scenario, "
                   "or a scenario YAML file (repeatable)")  # fmt: skip
    p.add_argument("--filter", choices=("also", "only"), default=None,
                   help="pass the policies' actions through the honest predictive safety filter: 'also' adds a "
                   "filtered twin ('NAME + filter') of every policy, 'only' runs the filtered ones alone (needs "
                   "casadi: pip install 'usv-gym[mpc]')")  # fmt: skip
    p.add_argument("--filter-lookahead", type=float, default=None, metavar="SECONDS",
                   help="the filter's terminal look-ahead: the backup plan's last node held to the band as it will "
                   "be this long after the horizon ('inf': the final band, which the lab ship needs; default: "
                   "none)")  # fmt: skip
    p.add_argument("--filter-terminal-margin", type=float, default=None, metavar="MARGIN",
                   help="the margin the filter's backup plan keeps at its last node, in [0, 1) (0.4 with "
                   "--filter-lookahead inf holds the lab ship under MBC; default: the NMPC's, 0.05)")  # fmt: skip
    p.add_argument("--filter-sqp-iter", type=int, default=None, metavar="N",
                   help="the most SQP steps a filtering call takes (default: the real-time MPC's, 3)")  # fmt: skip
    p.add_argument("--max-steps", "--horizon", dest="max_steps", type=int, default=None,
                   help="cap on the steps per episode (default: each scenario's horizon)")  # fmt: skip
    p.add_argument("--t-steady", type=float, default=30.0, help="steady state starts here (s)")
    p.add_argument("--ray", nargs="?", const="", default=None, metavar="ADDRESS",
                   help="run the cells as Ray tasks (local ray.init(), or at ADDRESS)")  # fmt: skip
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --out: the cells in its cells.jsonl are kept")  # fmt: skip
    p.add_argument("--no-progress", action="store_true")
    return p


_POLICY_HELP = "'mbc', 'annc', the name of a shipped agent (agents/trained/NAME) or an agent directory"
_SCENARIO_HELP = ("a scenario name, 'package.module:factory' returning a usv_gym.Scenario, or a scenario YAML file "
                  "(default: the scenario a trained agent was trained on; paper for a controller)")  # fmt: skip


def enjoy_parser() -> argparse.ArgumentParser:
    """``python -m agents.evaluation.enjoy`` / ``usv-enjoy``."""
    p = argparse.ArgumentParser(
        prog="usv-enjoy",
        description="Run a shipped agent, an agent directory, MBC or ANNC on a scenario: each episode's cost, "
        "violation and return, then a summary; optionally a video of the first episode.",
    )
    p.add_argument("policy", metavar="DIR_OR_NAME", help=_POLICY_HELP)
    p.add_argument("--scenario", default=None, metavar="NAME|PKG.MODULE:FACTORY|FILE.yml", help=_SCENARIO_HELP)
    p.add_argument("--episodes", type=int, default=3, help="episodes, one per seed (default: 3)")
    p.add_argument("--seed", type=int, default=EVAL_SEEDS.start,
                   help=f"seed of the first episode, seed + k of episode k (default: {EVAL_SEEDS.start})")  # fmt: skip
    p.add_argument("--max-steps", type=int, default=None, help="cap on the steps per episode (default: the horizon)")
    p.add_argument("--video", type=Path, default=None, metavar="OUT.mp4",
                   help="record the first episode as an mp4 (needs moviepy: pip install 'usv-gym[video]')")  # fmt: skip
    return p


def dataset_parser() -> argparse.ArgumentParser:
    """``python -m agents.evaluation.dataset`` / ``usv-dataset``."""
    p = argparse.ArgumentParser(
        prog="usv-dataset",
        description="Write a Minari dataset of a policy's episodes on the bare UnderactuatedUSV-v0 env: observations, "
        "actions, rewards, the constraint info of every step, the env spec and the seeds (pip install "
        "'usv-gym[data]').",
    )
    p.add_argument("--policy", required=True, metavar="DIR_OR_NAME",
                   help=_POLICY_HELP.replace("'annc',", "'annc', 'nmpc' (needs casadi),"))  # fmt: skip
    p.add_argument("--scenario", default=None, metavar="NAME|PKG.MODULE:FACTORY|FILE.yml", help=_SCENARIO_HELP)
    p.add_argument("--episodes", type=int, default=10, help="episodes, one per seed (default: 10)")
    p.add_argument("--seed", type=int, default=EVAL_SEEDS.start,
                   help=f"seed of the first episode, seed + k of episode k (default: {EVAL_SEEDS.start})")  # fmt: skip
    p.add_argument("--max-steps", type=int, default=None, help="cap on the steps per episode (default: the horizon)")
    p.add_argument("--out", required=True, metavar="ID|DIR",
                   help="a Minari dataset id such as usv/paper/mbc-v0 (written under MINARI_DATASETS_PATH, default "
                   "~/.minari/datasets), or a directory path ./DIR/NAME-v0 (written there: NAME-v0 is the id, DIR "
                   "the datasets path)")  # fmt: skip
    p.add_argument("--author", default=None, help="the dataset's author (Minari metadata)")
    return p


def check_episode_args(args: argparse.Namespace) -> None:
    """The episode arguments ``usv-enjoy`` and ``usv-dataset`` share (``--episodes``,
    ``--max-steps``, ``--seed``), refused with a line naming the value before anything runs."""
    if args.episodes < 1:
        raise SystemExit(f"--episodes must be >= 1, got {args.episodes}")
    if args.max_steps is not None and args.max_steps < 1:
        raise SystemExit(f"--max-steps must be >= 1, got {args.max_steps}")
    if args.seed < 0:
        raise SystemExit(f"--seed must be >= 0, got {args.seed}")

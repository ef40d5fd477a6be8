"""The console scripts of :mod:`agents`: ``--help`` from the light parsers of the
``arguments`` modules (no Stable-Baselines3, torch or Ray imported: about 2 s instead of 8-10),
everything else handed to the command's own ``cli()`` with its one-line errors.

``usv-train`` (:mod:`agents.training.train`), ``usv-benchmark``
(:mod:`agents.evaluation.benchmark`), ``usv-sweep`` (:mod:`agents.lab.sweep`), ``usv-agent``
(:mod:`agents.training.sb3_files`), ``usv-enjoy`` (:mod:`agents.evaluation.enjoy`) and
``usv-dataset`` (:mod:`agents.evaluation.dataset`).
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable

__all__ = ["train", "benchmark", "sweep", "agent", "enjoy", "dataset"]


def _run(parser: Callable[[], object], module: str) -> int:
    argv = sys.argv[1:]
    if "-h" in argv or "--help" in argv:
        parser().parse_args(argv)  # type: ignore[attr-defined]  # prints the help, exits 0
    return int(importlib.import_module(module).cli())


def train() -> int:
    """``usv-train``."""
    from agents.training.arguments import train_parser

    return _run(train_parser, "agents.training.train")


def benchmark() -> int:
    """``usv-benchmark``."""
    from agents.evaluation.arguments import benchmark_parser

    return _run(benchmark_parser, "agents.evaluation.benchmark")


def sweep() -> int:
    """``usv-sweep``."""
    from agents.lab.arguments import sweep_parser

    return _run(sweep_parser, "agents.lab.sweep")


def agent() -> int:
    """``usv-agent``."""
    from agents.training.arguments import agent_parser

    return _run(agent_parser, "agents.training.sb3_files")


def enjoy() -> int:
    """``usv-enjoy``."""
    from agents.evaluation.arguments import enjoy_parser

    return _run(enjoy_parser, "agents.evaluation.enjoy")


def dataset() -> int:
    """``usv-dataset``."""
    from agents.evaluation.arguments import dataset_parser

    return _run(dataset_parser, "agents.evaluation.dataset")

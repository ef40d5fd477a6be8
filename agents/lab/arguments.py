"""The command line of ``usv-sweep``: its parser only, importing neither Ray, Stable-Baselines3
nor torch, so that ``--help`` answers at once (:mod:`agents.cli`)."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["sweep_parser"]

SWEEP_DESCRIPTION = "Sweeps: training over seeds x configurations and their evaluation, as Ray tasks, resumable."


def sweep_parser() -> argparse.ArgumentParser:
    """``python -m agents.lab.sweep`` / ``usv-sweep``."""
    p = argparse.ArgumentParser(prog="python -m agents.lab.sweep", description=SWEEP_DESCRIPTION)
    p.add_argument("sweep", type=Path, help="sweep YAML")
    p.add_argument("--out", type=Path, required=True, help="sweep directory (runs/, eval/, aggregate.json)")
    p.add_argument("--address", help="Ray cluster address (default: a local ray.init())")
    p.add_argument("--workers", type=int, help="CPUs of the local Ray cluster (tasks running at once)")
    p.add_argument("--no-ray", action="store_true", help="run the tasks in this process, one after another")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--only-train", action="store_true", help="train, do not evaluate")
    g.add_argument("--only-eval", action="store_true", help="evaluate finished runs and aggregate, do not train")
    p.add_argument("--families", nargs="+", help="only these families (default: all)")
    p.add_argument("--results", type=Path, help="also write aggregate.json and aggregate.png here")
    p.add_argument("--collect", type=Path, metavar="DEST",
                   help="only copy finished runs' small artefacts, evaluation CSVs, aggregate to DEST")  # fmt: skip
    p.add_argument("--ship", type=Path, metavar="DEST",
                   help="only copy the median-seed agent of each family the sweep file marks `ship: true` "
                        "(or of --families) to DEST/<family> (e.g. agents/trained)")  # fmt: skip
    return p

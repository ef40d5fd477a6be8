"""Each learned family against its base controller on every scenario of a sweep, paired by
evaluation episode (episode ``k`` is the same draw for the base and every training seed).

Per (family, scenario): the scenario's feasibility verdict (:func:`agents.evaluation.suites.verdicts`), the
IQM cost of the family and of the base and their ratio, both violation rates, and among the
episodes where the base never leaves the bounds the share the family turns into violating ones
("turned"), with the steady position error ratio there.

    python -m agents.lab.targets SWEEP_DIR [--base MBC]   # targets.json and targets.md in SWEEP_DIR
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.evaluation import stats
from agents.evaluation.suites import verdicts
from usv_gym.cli import run_cli

__all__ = ["compare", "main"]


def _flag(v: Any) -> bool:
    return v in (True, "True", "true", "1", 1)


def _f(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def compare(rows: Sequence[Mapping[str, Any]], *, base: str = "MBC",
            verdicts: Mapping[str, str] | None = None) -> list[dict[str, Any]]:  # fmt: skip
    """One dict per (family, scenario) with a base cell: ``iqm_cost``, ``iqm_cost_base``,
    ``cost_ratio`` (family / base; ``None`` when the base's IQM is 0), ``violation_rate``,
    ``violation_rate_base``, ``base_clean_episodes`` (episodes where the base never violates,
    counted over training seeds), ``turned_violating`` (share of those the family violates),
    ``rms_position_ratio`` (family / base mean steady ``sqrt(e1² + e2²)`` on those episodes),
    ``verdict`` (the scenario's feasibility verdict from ``verdicts``, else ``"unverified"``)."""
    verdicts = verdicts or {}
    by: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for r in rows:
        by.setdefault((str(r["family"]), str(r["scenario"])), []).append(r)
    out = []
    for (fam, scen), rs in sorted(by.items()):
        if fam == base or (base, scen) not in by:
            continue
        b = {int(r["seed"]): r for r in by[(base, scen)]}
        cost = np.array([_f(r["episode_cost"]) for r in rs])
        bcost = np.array([_f(r["episode_cost"]) for r in b.values()])
        viol = np.array([_flag(r["violated"]) for r in rs])
        bviol = np.array([_flag(r["violated"]) for r in b.values()])
        clean = [r for r in rs if int(r["seed"]) in b and not _flag(b[int(r["seed"])]["violated"])]
        turned = float(np.mean([_flag(r["violated"]) for r in clean])) if clean else None

        def pos(r: Mapping[str, Any]) -> float:
            return math.hypot(_f(r["rms_e1"]), _f(r["rms_e2"]))

        pe = [pos(r) for r in clean]
        pb = [pos(b[int(r["seed"])]) for r in clean]
        ratio_pos = None
        if clean and np.all(np.isfinite(pe)) and np.all(np.isfinite(pb)) and np.mean(pb) > 0:
            ratio_pos = float(np.mean(pe) / np.mean(pb))
        iqm_b = stats.iqm(bcost)
        iqm_f = stats.iqm(cost)
        out.append({
            "family": fam, "scenario": scen, "iqm_cost": iqm_f, "iqm_cost_base": iqm_b,
            "cost_ratio": None if iqm_b == 0 else iqm_f / iqm_b, "violation_rate": float(viol.mean()),
            "violation_rate_base": float(bviol.mean()), "episodes": len(rs), "base_clean_episodes": len(clean),
            "turned_violating": turned, "rms_position_ratio": ratio_pos,
            "verdict": verdicts.get(scen, "unverified"),
        })  # fmt: skip
    return out


def markdown(cmp: Sequence[Mapping[str, Any]], base: str) -> str:
    def f(x: Any, fmt: str) -> str:
        return "–" if x is None else format(x, fmt)

    lines = [f"Each family against {base}, paired by evaluation episode.", "",
             f"| scenario | feasibility | family | IQM cost | IQM cost {base} | ratio | violation rate | {base} | "
             f"turned violating (of {base}-clean episodes) | steady position error ratio |",
             "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for c in cmp:
        turned = "–" if c["turned_violating"] is None else f"{c['turned_violating']:.2f} ({c['base_clean_episodes']})"
        lines.append(
            f"| {c['scenario']} | {c.get('verdict', 'unverified')} | {c['family']} | {c['iqm_cost']:.1f} | "
            f"{c['iqm_cost_base']:.1f} | "
            f"{f(c['cost_ratio'], '.2f')} | {c['violation_rate']:.2f} | {c['violation_rate_base']:.2f} | {turned} | "
            f"{f(c['rms_position_ratio'], '.2f')} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m agents.lab.targets", description=__doc__.split("\n\n")[0])
    p.add_argument("sweep_dir", type=Path, help="a sweep directory (its eval/*/*/*.csv)")
    p.add_argument("--base", default="MBC", help="the base family (default MBC)")
    args = p.parse_args(argv)
    files = sorted((args.sweep_dir / "eval").glob("*/*/*.csv"))
    if not files:
        raise SystemExit(f"{args.sweep_dir}: no evaluation CSVs under eval/")
    rows = [r for f in files for r in stats.read_episodes(f)]
    cmp = compare(rows, base=args.base, verdicts=verdicts())
    (args.sweep_dir / "targets.json").write_text(json.dumps(cmp, indent=2) + "\n")
    (args.sweep_dir / "targets.md").write_text(markdown(cmp, args.base))
    print(markdown(cmp, args.base))
    return 0


def cli() -> int:
    """The console entry point: user errors as one line and exit status 2 (``--debug``: traceback)."""
    return run_cli(main, prog="python -m agents.lab.targets")


if __name__ == "__main__":
    sys.exit(cli())

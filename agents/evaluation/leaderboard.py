"""One leaderboard per ship scale, generated from the committed evaluation results.

    python -m agents.evaluation.leaderboard            # results/leaderboard/*.md, *.png, leaderboard.json
    python -m agents.evaluation.leaderboard --readme README.md --docs docs   # and the pages that show them
    python -m agents.evaluation.leaderboard --check --readme README.md --docs docs   # exit 1 if stale

A board (:data:`BOARDS`) is a named, versioned list of tasks at one scale, each labelled with
its feasibility verdict, and a list of *selection tasks* (those inside the training distribution
of the scale's learned families).  Its rows are policy classes: the cheap baselines (zero action,
MBC scaled by 0.8), the paper's MBC and ANNC, each also through the predictive safety filter
(``+ filter``, beside its unfiltered row), the real-time MPC (honest, and privileged, marked †),
and one row per class of learned family (RL from scratch and residual RL per algorithm, the
Lagrangian variants, the distilled MPC).  A class's row is its best family at that scale, picked
on the selection tasks only (lowest mean IQM cost, then lowest mean violation rate), never on the
tasks it is also scored on; a family is at the scale of its training distribution.

Cells: the interquartile mean of the episode cost (steps outside the bounds, of 4000) with its 95 %
stratified-bootstrap interval over training seeds x evaluation episodes
(:func:`agents.evaluation.stats.interval_estimate`), and the share of violating episodes.  The
compute column is the median wall time per env step of the row's evaluation episodes (env step and
policy, one core, as measured in those runs).

Sources (under ``--results``): the benchmark runs of the controllers (``leaderboard/controllers``,
``leaderboard/mpc``, ``leaderboard/filter`` for the lab ship and ``leaderboard/filter-paper``:
``cells.jsonl`` of :mod:`agents.evaluation.benchmark`, made by
``experiments/leaderboard/controllers.sh``) and the
collected sweeps (:data:`SWEEPS`: ``eval/<family>/seed-<s>/<task>.csv`` and each run's
``meta.json``).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.evaluation import stats
from agents.evaluation.suites import RESULTS, verdicts
from usv_gym.cli import run_cli

__all__ = [
    "Board",
    "BOARDS",
    "SWEEPS",
    "CONTROLLER_RUNS",
    "Row",
    "policy_class",
    "load_episodes",
    "build",
    "markdown",
    "readme_block",
    "plot",
    "main",
    "cli",
]

#: Steps per episode of every task (80 s at 50 Hz): the scale of the cost.
EPISODE_STEPS = 4000
#: Sweeps whose collected results feed the boards (directories under ``--results``).
SWEEPS = ("sweep-main", "sweep-baselines")
#: Benchmark runs of the controllers (directories under ``--results`` holding ``cells.jsonl``).
CONTROLLER_RUNS = ("leaderboard/controllers", "leaderboard/mpc", "leaderboard/filter", "leaderboard/filter-paper")


@dataclass(frozen=True)
class Board:
    """A leaderboard: its versioned name, ship scale, tasks and selection tasks."""

    name: str
    version: int
    title: str
    tasks: tuple[str, ...]
    selection: tuple[str, ...]

    @property
    def id(self) -> str:
        return f"{self.name}-v{self.version}"


#: The boards.  A change of tasks, seeds or metric is a new version.
BOARDS: dict[str, Board] = {
    "paper": Board(
        "paper",
        1,
        "The paper's ship (CyberShip II at the paper's scale, 2 000 N / 2 000 N·m actuators)",
        (
            "paper",
            "paper-noisy",
            "paper-mismatch",
            "paper-2x",
            "paper-4x",
            "paper-limited",
            "paper-saturated",
            "station-keeping",
        ),
        ("paper", "paper-noisy", "paper-mismatch", "paper-2x", "paper-4x"),
    ),
    "lab": Board(
        "lab",
        1,
        "The lab ship (CyberShip II at model scale, 2 N / 1.5 N·m actuators)",
        (
            "cybership-lab",
            "lab-figure-eight",
            "lab-fast",
            "lab-slow-line",
            "lab-strong-current",
            "lab-strong-waves",
            "lab-high-noise",
            "lab-damping-low",
            "lab-damping-high",
            "lab-initial-edge",
            "station-keeping-lab",
        ),
        ("cybership-lab",),
    ),
}

#: Controller rows: benchmark policy name -> (row label, privileged).
CONTROLLER_ROWS: dict[str, tuple[str, bool]] = {
    "zero-action": ("zero action", False),
    "MBC x0.8": ("MBC x 0.8 (scaled controller)", False),
    "MBC": ("MBC", False),
    "MBC + filter": ("MBC + safety filter", False),
    "ANNC": ("ANNC", False),
    "ANNC + filter": ("ANNC + safety filter", False),
    "NMPC-RT": ("NMPC, real-time (honest)", False),
    "NMPC-RT-oracle": ("NMPC, real-time †", True),
}
#: The order of the learned classes in a board.
LEARNED_ORDER = (
    "PPO from scratch",
    "SAC from scratch",
    "TD3 from scratch",
    "TQC from scratch",
    "CROSSQ from scratch",
    "Lagrangian PPO from scratch",
    "PPO residual on MBC",
    "SAC residual on MBC",
    "TD3 residual on MBC",
    "TQC residual on MBC",
    "CROSSQ residual on MBC",
    "Lagrangian PPO residual on MBC",
    "distilled MPC (DAgger)",
    "Lagrangian PPO residual on the distilled MPC",
)


def policy_class(kind: str, algo: str, controller: str | None) -> str:
    """The leaderboard class of a learned family: its training method (``kind`` of the sweep:
    ``sb3``, ``lagppo``, ``dagger``), its algorithm and the base controller of a residual
    (``None``: from scratch; ``"agent"``: a residual around a trained agent, the distilled MPC)."""
    if kind == "dagger":
        return "distilled MPC (DAgger)"
    name = "Lagrangian PPO" if kind == "lagppo" else algo.upper()
    if not controller:
        return f"{name} from scratch"
    base = "the distilled MPC" if controller == "agent" else controller.upper()
    return f"{name} residual on {base}"


def scale_of(distribution: str) -> str:
    """The ship scale of a training distribution (a mix of :mod:`agents.envs.mixes`, a stress mix,
    or a scenario): ``"lab"`` or ``"paper"``."""
    return "lab" if distribution.startswith(("lab", "cybership-lab", "station-keeping-lab")) else "paper"


@dataclass
class Family:
    """A learned family of a sweep, or a controller, with its episodes."""

    name: str
    label: str  # the row label (the class, for a learned family)
    scale: str | None  # None: a controller, at every scale
    privileged: bool = False
    learned: bool = False
    budget: str = ""
    episodes: dict[str, list[dict[str, Any]]] = field(default_factory=dict)  # task -> rows


def _float(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _episode(r: Mapping[str, Any], train_seed: int) -> dict[str, Any]:
    steps = _float(r.get("steps"))
    wall = _float(r.get("wall_time_s"))
    return {
        "train_seed": train_seed,
        "seed": int(r["seed"]),
        "episode_cost": _float(r["episode_cost"]),
        "violated": str(r["violated"]) in ("True", "true", "1"),
        "step_s": wall / steps if steps and steps > 0 else math.nan,
        "intervention_rate": _float(r.get("intervention_rate")),
    }


def _controller_families(results: Path) -> dict[str, Family]:
    fams: dict[str, Family] = {}
    for run in CONTROLLER_RUNS:
        path = results / run / "cells.jsonl"
        if not path.exists():
            continue
        for line in path.read_text().splitlines():
            cell = json.loads(line)
            if "policy" not in cell:
                continue
            if cell["policy"] in CONTROLLER_ROWS:
                label, priv = CONTROLLER_ROWS[cell["policy"]]
            elif cell["policy"].endswith(" + filter"):  # a shipped agent through the filter: one seed, a row of its own
                label, priv = f"{cell['policy'].removesuffix(' + filter')} (shipped) + safety filter", False
            else:
                continue
            fam = fams.setdefault(cell["policy"], Family(cell["policy"], label, None, privileged=priv))
            fam.episodes[cell["scenario"]] = [_episode(r, 0) for r in cell["rows"]]
    return fams


def _budget(timesteps: Any, runs: Sequence[Path]) -> str:
    """The training budget of a family: the sweep's ``timesteps`` per run (env steps; a DAgger
    family's labelled steps) and the median wall time of its finished runs (``DONE`` files)."""
    hours = [
        float(json.loads((r / "DONE").read_text()).get("wall_time_s", math.nan)) / 3600
        for r in runs
        if (r / "DONE").exists()
    ]
    steps = f"{int(timesteps) / 1000:.0f}k steps" if timesteps else "? steps"
    return f"{steps}, {float(np.median(hours)):.1f} h x {len(hours)} seeds" if hours else steps


def _sweep_families(results: Path) -> dict[str, Family]:
    fams: dict[str, Family] = {}
    for sweep in SWEEPS:
        root = results / sweep
        spec_file = root / "sweep.json"
        if not spec_file.exists():
            continue
        for spec in json.loads(spec_file.read_text())["families"]:
            name = spec["name"]
            runs = sorted(p.parent for p in (root / "runs" / name).glob("seed-*/meta.json"))
            if not runs:
                continue
            m = json.loads((runs[0] / "meta.json").read_text())
            dist = str(m.get("training_distribution") or "paper")
            label = policy_class(spec.get("kind", "sb3"), str(m.get("algo", "ppo")), m.get("controller"))
            fam = Family(name, label, scale_of(dist), learned=True, budget=_budget(spec.get("timesteps"), runs))
            for csv_path in sorted((root / "eval" / name).glob("seed-*/*.csv")):
                seed = int(csv_path.parent.name.removeprefix("seed-"))
                with open(csv_path, newline="", encoding="utf-8") as fh:
                    rows = [_episode(r, seed) for r in csv.DictReader(fh)]
                fam.episodes.setdefault(csv_path.stem, []).extend(rows)
            fams[name] = fam
    return fams


def load_episodes(results: str | Path = RESULTS) -> dict[str, Family]:
    """Every controller and learned family found under ``results``, with its episodes per task."""
    results = Path(results)
    return {**_controller_families(results), **_sweep_families(results)}


@dataclass
class Row:
    """A leaderboard row: the family shown, its class label, cells per task, the compute."""

    label: str
    family: str
    privileged: bool
    learned: bool
    budget: str
    cells: dict[str, dict[str, Any]]
    step_ms: float
    candidates: list[str]


def _cell(rows: list[dict[str, Any]], key: str) -> dict[str, Any] | None:
    """IQM cost with its interval and the violation rate of one family on one task; ``None`` when
    the grid of training seeds x evaluation episodes is incomplete (a run still being evaluated)."""
    if not rows:
        return None
    try:
        cost, tr, ev = stats.score_matrix(rows, "episode_cost")
        viol, _, _ = stats.score_matrix(rows, "violated")
    except ValueError:
        return None
    rng = np.random.default_rng([stats.DEFAULT_SEED, *(ord(c) for c in key)])
    c = stats.interval_estimate(cost, stats.iqm, rng=rng)
    share = [r["intervention_rate"] for r in rows if not math.isnan(r.get("intervention_rate", math.nan))]
    return {
        "iqm_cost": c.estimate,
        "ci_cost": c.as_list(),
        "violation_rate": float(viol.mean()),
        "n_seeds": len(tr),
        "n_episodes": len(ev),
        # a filtered policy's share of MPC periods whose input the filter changed (mean over episodes)
        "intervention_rate": float(np.mean(share)) if share else math.nan,
    }


def _score(fam: Family, board: Board) -> tuple[float, float] | None:
    """(mean IQM cost, mean violation rate) over the board's selection tasks, or ``None`` when a
    selection task lacks a complete grid."""
    cells = [_cell(fam.episodes.get(t, []), f"{fam.name}\0{t}") for t in board.selection]
    if any(c is None for c in cells):
        return None
    return (
        float(np.mean([c["iqm_cost"] for c in cells if c])),
        float(np.mean([c["violation_rate"] for c in cells if c])),
    )


def build(board: Board, families: Mapping[str, Family]) -> list[Row]:
    """The rows of ``board``: each controller with data on the board's tasks, then the best family
    of each learned class at the board's scale, picked on the selection tasks only."""
    out: list[Row] = []

    def row(fam: Family, candidates: list[str]) -> Row:
        cells = {}
        for t in board.tasks:
            c = _cell(fam.episodes[t], f"{fam.name}\0{t}") if t in fam.episodes else None
            if c is not None:
                cells[t] = c
        times = [e["step_s"] for t in cells for e in fam.episodes[t] if not math.isnan(e["step_s"])]
        return Row(
            fam.label,
            fam.name,
            fam.privileged,
            fam.learned,
            fam.budget,
            cells,
            1e3 * float(np.median(times)) if times else math.nan,
            candidates,
        )

    shipped = sorted(n for n, f in families.items() if f.scale is None and n not in CONTROLLER_ROWS)
    for name in [*CONTROLLER_ROWS, *shipped]:
        fam = families.get(name)
        if fam is not None and any(t in fam.episodes for t in board.tasks):
            out.append(row(fam, [name]))
    by_class: dict[str, list[tuple[tuple[float, float, str], Family]]] = {}
    for fam in families.values():
        if not fam.learned or fam.scale != board.name:
            continue
        score = _score(fam, board)
        if score is not None:
            by_class.setdefault(fam.label, []).append(((*score, fam.name), fam))
    order = {c: i for i, c in enumerate(LEARNED_ORDER)}
    for label in sorted(by_class, key=lambda c: (order.get(c, len(order)), c)):
        ranked = sorted(by_class[label], key=lambda x: x[0])
        out.append(row(ranked[0][1], [f.name for _, f in ranked]))
    return out


def _fmt_cost(c: Mapping[str, Any]) -> str:
    return f"{c['iqm_cost']:.0f}"


def _headline(board: Board, rows: Sequence[Row], verdict: Mapping[str, str]) -> list[str]:
    """The findings of a board, stated plainly from its cells."""
    lines = []
    honest = [r for r in rows if not r.privileged]
    learned = [r for r in rows if r.learned]
    scaled = next((r for r in rows if r.family == "MBC x0.8"), None)
    mpc = next((r for r in rows if r.family == "NMPC-RT"), None)
    feasible = [t for t in board.tasks if verdict.get(t) == "feasible"]
    if mpc is not None:
        best = [
            t
            for t in board.tasks
            if t in mpc.cells
            and all(mpc.cells[t]["iqm_cost"] <= r.cells[t]["iqm_cost"] for r in honest if t in r.cells)
        ]
        held = [t for t in feasible if t in mpc.cells and mpc.cells[t]["violation_rate"] == 0]
        lines.append(
            f"The honest real-time MPC has the lowest cost of the honest policies on {len(best)} of "
            f"{sum(t in mpc.cells for t in board.tasks)} tasks and holds the bounds in every episode on "
            f"{len(held)} of the {len(feasible)} feasible tasks ({', '.join(held) or 'none'})."
        )
    if scaled is not None and learned:
        wins, tried = [], 0
        for t in board.tasks:
            if t not in scaled.cells or verdict.get(t) == "infeasible":  # no policy can hold those
                continue
            tried += 1
            ref = scaled.cells[t]["iqm_cost"]
            better = [r for r in learned if t in r.cells and r.cells[t]["ci_cost"][1] < ref]
            if better:
                best = min(better, key=lambda r: r.cells[t]["iqm_cost"])
                wins.append(f"{t} ({best.label} {best.cells[t]['iqm_cost']:.0f} against {ref:.0f})")
        if wins:
            lines.append(
                f"A learned class beats the scaled controller (its whole 95 % interval below the scaled "
                f"controller's cost) on {len(wins)} of the {tried} tasks not certified infeasible: "
                + "; ".join(wins)
                + " (the best such class named)."
            )
        else:
            lines.append(
                "No learned class beats the scaled controller (MBC x 0.8) with confidence on a task not "
                "certified infeasible."
            )
    mpc_held = [t for t in board.tasks if mpc is not None and t in mpc.cells and mpc.cells[t]["violation_rate"] == 0]
    parts = []
    for r in rows:
        if not r.family.endswith(" + filter"):
            continue
        tasks = [t for t in mpc_held if t in r.cells]
        if not tasks:
            continue
        held = [t for t in tasks if r.cells[t]["violation_rate"] <= 0.05]
        share = [r.cells[t]["intervention_rate"] for t in tasks if not math.isnan(r.cells[t]["intervention_rate"])]
        parts.append(
            f"{r.family.removesuffix(' + filter')} on {len(held)} of {len(tasks)}"
            + (f" ({', '.join(held)})" if held else "")
            + (f", changing {100 * min(share):.1f}-{100 * max(share):.1f} % of the periods' inputs" if share else "")
        )
    if parts:
        lines.append(
            "Through the safety filter, the violation rate stays at or below 0.05, of the tasks where the honest "
            "MPC holds every episode: " + "; ".join(parts) + "."
        )
    if learned:
        safe = [
            f"{t} ({', '.join(r.label for r in learned if t in r.cells and r.cells[t]['violation_rate'] <= 0.05)})"
            for t in feasible
            if any(t in r.cells and r.cells[t]["violation_rate"] <= 0.05 for r in learned)
        ]
        if safe:
            lines.append(
                "Learned classes with a violation rate of at most 0.05 on a feasible task: " + "; ".join(safe) + "."
            )
        else:
            lines.append("No learned class keeps its violation rate at or below 0.05 on any feasible task.")
    else:
        lines.append("No learned family has been evaluated at this scale yet.")
    return lines


def _label(r: Row) -> str:
    return f"{r.label} (`{r.family}`)" if r.learned else r.label


def _columns(board: Board, verdict: Mapping[str, str]) -> list[str]:
    return [f"{t} ({verdict.get(t, 'unverified')})" for t in board.tasks]


#: How the MPC-based rows were solved (what their cells in ``results/leaderboard`` were run with).
SOLVER_NOTE = (
    "The real-time MPC rows and the rows through the safety filter were run with the real-time "
    "iteration's defaults (the QP solved by the project's Riccati interior point, `rti_qp=\"riccati\"`; "
    "an episode's first calls a cold start from the reference path, without IPOPT). The filter keeps its "
    "defaults at the paper's scale; on the lab ship its backup plan ends deep inside the final band "
    "(`--filter-lookahead inf --filter-terminal-margin 0.4`)."
)


def markdown(board: Board, rows: Sequence[Row], verdict: Mapping[str, str]) -> str:
    """The board's page: the findings, then a table of IQM cost [95 % CI] and violation rate per
    task, the compute per step and the training budget, and the families each row was picked from."""
    lines = [
        f"# Leaderboard `{board.id}`: {board.title}",
        "",
        "_Generated by `python -m agents.evaluation.leaderboard` from the committed results; do not edit by hand._",
        "",
    ]
    lines += _headline(board, rows, verdict)
    lines += [
        "",
        f"Tasks with their feasibility verdicts. Each learned row is the best family of its class at this "
        f"scale, picked on {', '.join(board.selection)} only. Cells: IQM episode cost (steps outside the bounds "
        f"of {EPISODE_STEPS}) [95 % CI], then the violation rate (share of episodes with any violation) and "
        "training seeds x episodes; for a row with the safety filter, the share of MPC periods whose input "
        "the filter changed. † privileged: true model, state and load (a ceiling, not a competitor).",
        "",
        SOLVER_NOTE,
        "",
    ]
    head = ["policy", *_columns(board, verdict), "ms / step", "training budget"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = []
        for t in board.tasks:
            c = r.cells.get(t)
            cells.append(
                "—"
                if c is None
                else f"{c['iqm_cost']:.0f} [{c['ci_cost'][0]:.0f}, {c['ci_cost'][1]:.0f}]"
                f"<br>{c['violation_rate']:.2f} · {c['n_seeds']}x{c['n_episodes']}"
                + (
                    ""
                    if math.isnan(c.get("intervention_rate", math.nan))
                    else f"<br>filter changes {100 * c['intervention_rate']:.1f} % of periods"
                )  # fmt: skip
            )
        ms = "—" if math.isnan(r.step_ms) else f"{r.step_ms:.2g}"
        lines.append("| " + " | ".join([_label(r), *cells, ms, r.budget or "—"]) + " |")
    lines += ["", "Families compared per learned class (the first is shown):", ""]
    lines += [f"- {r.label}: {', '.join(f'`{c}`' for c in r.candidates)}" for r in rows if r.learned]
    lines += ["", f"![{board.id}](img/leaderboard-{board.name}.png)", ""]
    return "\n".join(lines)


def readme_block(board: Board, rows: Sequence[Row], verdict: Mapping[str, str]) -> str:
    """The compact table of ``board`` for the README: IQM cost and violation rate per task."""
    lines = [f"**{board.title}** (`{board.id}`). " + " ".join(_headline(board, rows, verdict)), ""]
    short = {"feasible": "", "infeasible": " ✗", "unclear": " ?", "unverified": " ?"}
    head = ["IQM cost · violation rate", *(t + short.get(verdict.get(t, "unverified"), " ?") for t in board.tasks)]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [
            "—" if (c := r.cells.get(t)) is None else f"{_fmt_cost(c)} · {c['violation_rate']:.2g}" for t in board.tasks
        ]
        lines.append("| " + " | ".join([r.label, *cells]) + " |")
    return "\n".join(lines) + "\n"


def plot(board: Board, rows: Sequence[Row], verdict: Mapping[str, str], path: str | Path) -> Path:
    """A heatmap: a row per policy class, a column per task, coloured by the share of the episode
    spent outside the bounds (IQM cost / 4000), annotated with the IQM cost and violation rate."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    z = np.full((len(rows), len(board.tasks)), np.nan)
    for i, r in enumerate(rows):
        for j, t in enumerate(board.tasks):
            if t in r.cells:
                z[i, j] = r.cells[t]["iqm_cost"] / EPISODE_STEPS
    fig, ax = plt.subplots(figsize=(1.2 + 1.05 * len(board.tasks), 0.9 + 0.42 * len(rows)))
    cmap = plt.get_cmap("magma_r").copy()
    cmap.set_bad("#dddddd")
    im = ax.imshow(np.ma.masked_invalid(z), cmap=cmap, vmin=0, vmax=1, aspect="auto")
    for i, r in enumerate(rows):
        for j, t in enumerate(board.tasks):
            c = r.cells.get(t)
            txt = "—" if c is None else f"{c['iqm_cost']:.0f}\n{c['violation_rate']:.1f}"
            ax.text(
                j,
                i,
                txt,
                ha="center",
                va="center",
                fontsize=7,
                color="white" if c is not None and z[i, j] > 0.5 else "black",
            )
    ax.set_xticks(range(len(board.tasks)))
    ax.set_xticklabels(
        [f"{t}\n({verdict.get(t, 'unverified')})" for t in board.tasks], rotation=35, ha="right", fontsize=7
    )
    ax.set_yticks(range(len(rows)))
    ax.set_yticklabels([r.label for r in rows], fontsize=8)
    ax.set_title(f"{board.id}: IQM episode cost (top) and violation rate (bottom)", fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.025, pad=0.01, label="share of the episode outside the bounds")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


_BLOCK = re.compile(r"(<!-- leaderboard:(?P<name>[a-z]+) -->\n)(.*?)(<!-- /leaderboard:(?P=name) -->)", re.S)


def _replace_blocks(text: str, blocks: Mapping[str, str]) -> str:
    def sub(m: re.Match) -> str:
        name = m.group("name")
        return m.group(1) + blocks[name] + m.group(4) if name in blocks else m.group(0)

    return _BLOCK.sub(sub, text)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m agents.evaluation.leaderboard", description=__doc__.split("\n\n")[0])
    p.add_argument("--results", type=Path, default=RESULTS, help="the committed results (default: %(default)s)")
    p.add_argument("--out", type=Path, default=None, help="where the boards go (default: RESULTS/leaderboard)")
    p.add_argument(
        "--readme",
        type=Path,
        default=None,
        help="a markdown file whose <!-- leaderboard:NAME --> blocks get the compact tables",
    )
    p.add_argument("--docs", type=Path, default=None, help="a docs directory: leaderboard.md and img/ written there")
    p.add_argument("--check", action="store_true", help="write nothing; exit 1 if a page differs from what it would be")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    out = args.out or args.results / "leaderboard"
    families = load_episodes(args.results)
    if not families:
        raise ValueError(f"no evaluation results under {args.results} (see {__name__}'s docstring for the sources)")
    verdict = verdicts()
    pages: dict[Path, str] = {}
    blocks: dict[str, str] = {}
    summary: dict[str, Any] = {}
    docs_page = []
    for board in BOARDS.values():
        rows = build(board, families)
        md = markdown(board, rows, verdict)
        pages[out / f"{board.name}.md"] = md
        docs_page.append(md.replace("# Leaderboard", "## Leaderboard", 1))
        blocks[board.name] = readme_block(board, rows, verdict)
        summary[board.id] = {
            "tasks": list(board.tasks),
            "selection": list(board.selection),
            "rows": [
                {
                    "label": r.label,
                    "family": r.family,
                    "privileged": r.privileged,
                    "step_ms": r.step_ms,
                    "budget": r.budget,
                    "candidates": r.candidates,
                    "cells": r.cells,
                }
                for r in rows
            ],
        }
        if not args.check:
            plot(board, rows, verdict, out / "img" / f"leaderboard-{board.name}.png")
            if args.docs is not None:
                plot(board, rows, verdict, args.docs / "img" / f"leaderboard-{board.name}.png")
    pages[out / "leaderboard.json"] = json.dumps(summary, indent=1, default=float) + "\n"
    if args.docs is not None:
        pages[args.docs / "leaderboard.md"] = "# Leaderboards\n\n" + "\n".join(docs_page)
    if args.readme is not None:
        text = args.readme.read_text(encoding="utf-8")
        missing = [b for b in blocks if f"<!-- leaderboard:{b} -->" not in text]
        if missing:
            raise ValueError(
                f"{args.readme} has no <!-- leaderboard:{missing[0]} --> ... <!-- /leaderboard:{missing[0]} --> block"
            )
        pages[args.readme] = _replace_blocks(text, blocks)
    stale = [p for p, text in pages.items() if not p.exists() or p.read_text(encoding="utf-8") != text]
    if args.check:
        for p in stale:
            print(
                f"stale: {p} (regenerate: python -m agents.evaluation.leaderboard --readme README.md --docs docs)",
                file=sys.stderr,
            )
        return 1 if stale else 0
    for p, text in pages.items():
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")
    for board in BOARDS.values():
        print(f"{board.id}: {out / (board.name + '.md')}")
    return 0


def cli() -> int:
    """The console entry point: user errors as one line and exit status 2."""
    return run_cli(main, prog="python -m agents.evaluation.leaderboard")


if __name__ == "__main__":
    sys.exit(cli())

"""Interval estimates over training seeds x evaluation episodes: interquartile mean (IQM) and 95 %
stratified-bootstrap confidence intervals, as recommended by Agarwal et al. (2021, "Deep RL at the
edge of the statistical precipice").

The ``rliable`` package implements this method, but it does not import with this project's stack
(its ``arch`` dependency fails against pandas 3, and its resampling draws from numpy's global
generator, so a seed does not make it reproducible); the method is a few lines, written here with
an explicit ``numpy.random.Generator``.

Scores of one (policy family, scenario) cell form a matrix ``x[i, j]``: training seed ``i``,
evaluation episode ``j`` (episode ``j`` uses the same evaluation seed for every training seed, so
the columns are the strata, like rliable's tasks).  A bootstrap replicate draws, independently in
every column, ``n_seeds`` training seeds with replacement, and evaluates the statistic on the
resampled matrix; the interval is the percentile interval of the replicates.  With one training
seed (the deterministic baselines) there is nothing to resample within a column, so the episodes
are resampled instead (one stratum); the method used is recorded with every cell.

    python -m agents.evaluation.stats EPISODES.csv --out results   # aggregate.json, .md and .png

``EPISODES.csv`` has one row per episode with at least ``family``, ``train_seed``, ``scenario``,
``seed`` (evaluation seed), ``episode_cost`` and ``violated``.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from usv_gym.cli import run_cli

__all__ = [
    "iqm",
    "stratified_bootstrap",
    "Interval",
    "interval_estimate",
    "score_matrix",
    "aggregate_rows",
    "write_aggregate",
    "plot_intervals",
    "markdown",
    "median_seed",
    "main",
]

#: Bootstrap replicates per interval (rliable's recommendation is >= 2000 for 95 % intervals).
DEFAULT_REPS = 5000
DEFAULT_CONFIDENCE = 0.95
DEFAULT_SEED = 20211208


def iqm(x: np.ndarray, axis: int | None = None) -> np.ndarray | float:
    """Interquartile mean: the mean of the middle half after sorting, with
    ``floor(n / 4)`` values cut at each end (``scipy.stats.trim_mean(x, 0.25)``, rliable's
    ``aggregate_iqm``).  ``axis=None`` flattens."""
    a = np.asarray(x, dtype=float)
    if axis is None:
        a = a.reshape(-1)
        axis = 0
    a = np.moveaxis(a, axis, -1)
    n = a.shape[-1]
    if n == 0:
        raise ValueError("iqm of an empty array")
    if not np.all(np.isfinite(a)):
        raise ValueError("iqm: scores must be finite")
    k = n // 4
    s = np.sort(a, axis=-1)[..., k : n - k]
    out = s.mean(axis=-1)
    return float(out) if out.ndim == 0 else out


def _mean(a: np.ndarray, axis: int = -1) -> np.ndarray:
    return np.mean(a, axis=axis)


def stratified_bootstrap(
    x: np.ndarray,
    statistic: Callable[[np.ndarray, int], np.ndarray],
    *,
    reps: int = DEFAULT_REPS,
    rng: np.random.Generator,
) -> np.ndarray:
    """``reps`` bootstrap replicates of ``statistic`` on ``x`` (shape ``(n_seeds, n_episodes)``),
    resampling the rows independently within every column (the strata).

    ``statistic(samples, axis)`` reduces a ``(reps, n)`` array along ``axis=-1``; each replicate
    passes the resampled matrix flattened (``n = n_seeds * n_episodes``).
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.size == 0:
        raise ValueError(f"x must be a non-empty (n_seeds, n_episodes) matrix, got shape {x.shape}")
    if isinstance(reps, bool) or not isinstance(reps, int) or reps < 1:
        raise ValueError(f"reps must be a positive integer, got {reps!r}")
    n_rows, n_cols = x.shape
    rows = rng.integers(0, n_rows, size=(reps, n_rows, n_cols))
    resampled = x[rows, np.arange(n_cols)[None, None, :]]  # column j keeps its own stratum
    return np.asarray(statistic(resampled.reshape(reps, -1), -1), dtype=float)


@dataclass(frozen=True)
class Interval:
    """A point estimate and its percentile bootstrap interval ``[lo, hi]``."""

    estimate: float
    lo: float
    hi: float
    method: str

    def as_list(self) -> list[float]:
        return [self.lo, self.hi]


def interval_estimate(
    x: np.ndarray,
    statistic: Callable[..., Any] = iqm,
    *,
    reps: int = DEFAULT_REPS,
    confidence: float = DEFAULT_CONFIDENCE,
    rng: np.random.Generator | None = None,
) -> Interval:
    """Point estimate of ``statistic`` on all of ``x`` (``(n_seeds, n_episodes)``) with its
    stratified-bootstrap percentile interval.  One training seed: episodes resampled instead."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.size == 0:
        raise ValueError(f"x must be a non-empty (n_seeds, n_episodes) matrix, got shape {x.shape}")
    if not (isinstance(confidence, float) and 0.0 < confidence < 1.0):
        raise ValueError(f"confidence must be a float in (0, 1), got {confidence!r}")
    rng = np.random.default_rng(DEFAULT_SEED) if rng is None else rng
    if x.shape[0] == 1:
        method = "bootstrap over episodes (one training seed)"
        data = x.reshape(-1, 1)  # rows = episodes, one stratum
    else:
        method = "stratified bootstrap over training seeds within each evaluation episode"
        data = x

    def stat(a: np.ndarray, axis: int) -> np.ndarray:
        return np.asarray(statistic(a, axis=axis))

    est = float(stat(x.reshape(1, -1), -1)[0])
    reps_values = stratified_bootstrap(data, stat, reps=reps, rng=rng)
    alpha = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(reps_values, [alpha, 1.0 - alpha])
    return Interval(est, float(lo), float(hi), method)


def score_matrix(rows: Iterable[Mapping[str, Any]], key: str) -> tuple[np.ndarray, list[int], list[int]]:
    """``(x, train_seeds, eval_seeds)`` with ``x[i, j]`` = ``key`` of training seed ``i`` on
    evaluation seed ``j``; every training seed must have every evaluation seed, once."""
    cells: dict[tuple[int, int], float] = {}
    for r in rows:
        k = (int(r["train_seed"]), int(r["seed"]))
        if k in cells:
            raise ValueError(f"duplicate episode: train_seed={k[0]}, seed={k[1]}")
        v = r[key]
        cells[k] = float(v in (True, "True", "true", "1", 1)) if key == "violated" else float(v)
    tr = sorted({a for a, _ in cells})
    ev = sorted({b for _, b in cells})
    missing = [(a, b) for a in tr for b in ev if (a, b) not in cells]
    if missing:
        raise ValueError(f"incomplete seeds x episodes grid: missing (train_seed, seed) {missing[:5]}")
    x = np.array([[cells[(a, b)] for b in ev] for a in tr])
    return x, tr, ev


def aggregate_rows(
    rows: Sequence[Mapping[str, Any]],
    *,
    reps: int = DEFAULT_REPS,
    confidence: float = DEFAULT_CONFIDENCE,
    seed: int = DEFAULT_SEED,
) -> dict[str, Any]:
    """``{"method": ..., "families": {family: {scenario: cell}}}``; a cell holds ``iqm_cost``,
    ``ci_cost`` [lo, hi], ``violation_rate``, ``ci_violation`` [lo, hi], ``n_seeds``,
    ``n_episodes`` (per training seed), ``mean_cost`` and the bootstrap method used."""
    groups: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault((str(r["family"]), str(r["scenario"])), []).append(r)
    families: dict[str, dict[str, Any]] = {}
    for (fam, scen), rs in sorted(groups.items()):
        # one generator per cell, derived from (seed, family, scenario): a cell's interval does
        # not depend on which other cells were aggregated with it
        key = [seed, *(ord(c) for c in f"{fam}\0{scen}")]
        rng = np.random.default_rng(key)
        cost, tr, ev = score_matrix(rs, "episode_cost")
        viol, _, _ = score_matrix(rs, "violated")
        c = interval_estimate(cost, iqm, reps=reps, confidence=confidence, rng=rng)
        v = interval_estimate(viol, _mean, reps=reps, confidence=confidence, rng=rng)
        families.setdefault(fam, {})[scen] = {
            "iqm_cost": c.estimate,
            "ci_cost": c.as_list(),
            "violation_rate": v.estimate,
            "ci_violation": v.as_list(),
            "n_seeds": len(tr),
            "n_episodes": len(ev),
            "mean_cost": float(cost.mean()),
            "train_seeds": tr,
            "bootstrap": c.method,
        }
    return {
        "method": {
            "point": "interquartile mean of episode cost (steps outside the bounds); mean violation flag",
            "interval": f"{confidence:.0%} percentile stratified bootstrap, {reps} replicates",
            "strata": "evaluation episodes (same evaluation seed across training seeds)",
            "seed": seed,
        },
        "families": families,
    }


def median_seed(rows: Sequence[Mapping[str, Any]], family: str) -> int:
    """The training seed of ``family`` whose mean episode cost over all its evaluated episodes
    (every scenario) is the median of its seeds' (the lower median for an even count): the run
    to ship as the family's representative."""
    per: dict[int, list[float]] = {}
    for r in rows:
        if str(r["family"]) == family:
            per.setdefault(int(r["train_seed"]), []).append(float(r["episode_cost"]))
    if not per:
        raise ValueError(f"no episodes of family {family!r}")
    ranked = sorted(per, key=lambda s: (float(np.mean(per[s])), s))
    return ranked[(len(ranked) - 1) // 2]


def read_episodes(path: str | Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    need = {"family", "train_seed", "scenario", "seed", "episode_cost", "violated"}
    if rows and not need <= set(rows[0]):
        raise ValueError(f"{path}: missing columns {sorted(need - set(rows[0]))}")
    return rows


def write_aggregate(agg: Mapping[str, Any], out: str | Path) -> Path:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "aggregate.json"
    path.write_text(json.dumps(agg, indent=2) + "\n")
    (out / "aggregate.md").write_text(markdown(agg))
    return path


def markdown(agg: Mapping[str, Any]) -> str:
    """A table per scenario: each family's IQM cost [95 % CI], violation rate [95 % CI], seeds x
    episodes."""
    fams = sorted(agg["families"])
    scens = sorted({s for f in fams for s in agg["families"][f]})
    lines = [f"Interval estimates: {agg['method']['interval']}; strata: {agg['method']['strata']}.", ""]
    lines += ["| scenario | family | IQM cost [95 % CI] | violation rate [95 % CI] | seeds x episodes |",
              "|---|---|---|---|---|"]  # fmt: skip
    for scen in scens:
        for fam in fams:
            c = agg["families"][fam].get(scen)
            if c is None:
                continue
            lines.append(
                f"| {scen} | {fam} | {c['iqm_cost']:.1f} [{c['ci_cost'][0]:.1f}, {c['ci_cost'][1]:.1f}] | "
                f"{c['violation_rate']:.2f} [{c['ci_violation'][0]:.2f}, {c['ci_violation'][1]:.2f}] | "
                f"{c['n_seeds']} x {c['n_episodes']} |"
            )
    return "\n".join(lines) + "\n"


def plot_intervals(agg: Mapping[str, Any], path: str | Path) -> Path:
    """rliable-style interval plot: one column per metric (IQM cost, violation rate), one row per
    scenario, a horizontal bar per family spanning its 95 % interval with the point estimate."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fams = sorted(agg["families"])
    scens = sorted({s for f in fams for s in agg["families"][f]})
    fig, axes = plt.subplots(len(scens), 2, figsize=(9, 0.4 + 0.35 * len(fams) * len(scens) + 0.6 * len(scens)),
                             squeeze=False)  # fmt: skip
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for r, scen in enumerate(scens):
        for c, (est, ci, label) in enumerate(
            (("iqm_cost", "ci_cost", "IQM episode cost"), ("violation_rate", "ci_violation", "violation rate"))
        ):
            ax = axes[r, c]
            for i, fam in enumerate(fams):
                cell = agg["families"][fam].get(scen)
                if cell is None:
                    continue
                lo, hi = cell[ci]
                col = colors[i % len(colors)]
                ax.barh(i, max(hi - lo, 1e-9), left=lo, height=0.6, color=col, alpha=0.75)
                ax.plot([cell[est]] * 2, [i - 0.3, i + 0.3], color="k", lw=1.5)
            ax.set_yticks(range(len(fams)))
            ax.set_yticklabels(fams if c == 0 else [""] * len(fams), fontsize=8)
            ax.set_title(f"{scen}: {label}", fontsize=9)
            ax.grid(axis="x", alpha=0.3)
            if c == 1:
                ax.set_xlim(-0.02, 1.02)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m agents.evaluation.stats", description=__doc__.split("\n\n")[0])
    p.add_argument("episodes", type=Path, nargs="+", help="episode CSV(s) (family, train_seed, scenario, seed, ...)")
    p.add_argument("--out", type=Path, required=True, help="directory for aggregate.json and aggregate.png")
    p.add_argument("--reps", type=int, default=DEFAULT_REPS, help="bootstrap replicates")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED, help="bootstrap generator seed")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    rows = [r for p in args.episodes for r in read_episodes(p)]
    if not rows:
        raise SystemExit("no episodes to aggregate")
    agg = aggregate_rows(rows, reps=args.reps, seed=args.seed)
    path = write_aggregate(agg, args.out)
    plot_intervals(agg, args.out / "aggregate.png")
    for fam, cells in agg["families"].items():
        for scen, c in cells.items():
            print(f"{fam:32s} {scen:24s} IQM cost {c['iqm_cost']:8.1f} [{c['ci_cost'][0]:.1f}, {c['ci_cost'][1]:.1f}]"
                  f"  violation {c['violation_rate']:.2f} [{c['ci_violation'][0]:.2f}, {c['ci_violation'][1]:.2f}]"
                  f"  seeds {c['n_seeds']} x {c['n_episodes']}")  # fmt: skip
    print(f"wrote {path}")
    return 0


def cli() -> int:
    """The console entry point: user errors as one line and exit status 2 (``--debug``: traceback)."""
    return run_cli(main, prog="python -m agents.evaluation.stats")


if __name__ == "__main__":
    sys.exit(cli())

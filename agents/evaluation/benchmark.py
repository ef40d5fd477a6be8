"""The benchmark: the paper's controllers and the trained agents on a suite of scenarios.

    python -m agents.evaluation.benchmark --out DIR [--episodes K] [--suite default|tiny] [--agents DIR ...]
                               [--max-steps N] [--t-steady S] [--ray [ADDRESS]]

Every policy (MBC, ANNC, and each trained agent found in ``agents/trained/`` or given with
``--agents``) runs ``K`` episodes per scenario with the evaluation seeds ``1e9 + k`` (never
training seeds, asserted against each agent's ``meta.json``), with ``terminate_on_violation=False``
so the cost counts every step outside the bounds.  Written to ``DIR``:

* ``episodes.csv`` / ``episodes.json``: one row per episode (:data:`agents.evaluation.evaluate.METRICS`);
* ``summary.json``: per policy and scenario, mean / std / min / max over the seeds;
* ``results.md``: the table, and the residual target (cost -20 % without a higher violation rate)
  checked per degraded scenario;
* ``cost_violation.png`` (bar charts) and ``learning_curves.png`` (the agents' monitor logs).

Definitions: *episode cost* = Σ ``info["cost"]`` = number of steps outside the bounds;
*violation rate* = fraction of episodes with at least one violation; *first violation* = time of
the first report outside the bounds (over the episodes that violate); *RMS e_i* over ``t > 30 s``;
*effort* = ∫(τ_u² + τ_r²)dt of the applied force; *min margin* = smallest per-axis margin (1 mid-band,
0 on a bound, < 0 outside); *return* = Σ of the env's own reward.

Each finished cell is appended to ``DIR/cells.jsonl`` (flushed and fsynced) as it finishes;
``--resume`` keeps the cells already there (the seeds, step cap and steady-state start must be
the same) and runs only the rest.  An agent whose files do not verify (:mod:`agents.format`) is
skipped with one line saying why; the other policies run.

``--ray``: run each (policy, scenario) cell as a Ray task (``ray.init()`` locally, or at ADDRESS);
needs ``pip install 'usv-gym[ray]'``.  The default is local and sequential.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.envs import seeds as seeding
from agents.envs.custom import load_scenario
from agents.envs.digest import agent_digest, scenario_digest
from agents.evaluation.arguments import FEASIBILITY_FILE, SUITES, benchmark_parser
from agents.evaluation.evaluate import (
    FILTER_METRICS,
    METRICS,
    SOLVE_METRICS,
    PolicySpec,
    baseline_policy,
    custom_policy,
    evaluate,
    filtered_policy,
    trained_policy,
)
from agents.evaluation.suites import CASES, get_case
from agents.format import BASE_DIR, TRAINED_DIR, AgentFileError, atomic_write, read_meta
from agents.policies import verify_agent
from usv_gym.cli import run_cli
from usv_gym.scenarios import Scenario, get_scenario

__all__ = ["SUITES", "DEGRADED", "TRAINED_DIR", "find_agents", "run", "summarise", "target_check", "main"]

#: The degraded scenarios on which the residual target is checked.
DEGRADED = ("paper-limited", "paper-saturated", "paper-noisy", "paper-mismatch", "paper-2x", "paper-4x")
#: Policies with privileged information (never a fair competitor; a ceiling).
PRIVILEGED = ("NMPC-oracle",)
#: Cost reduction a residual agent must reach on a degraded scenario (fraction of its base's cost).
TARGET_REDUCTION = 0.20
SUMMARY_METRICS = (
    "episode_cost",
    "first_violation_s",
    "rms_e1",
    "rms_e2",
    "rms_e3",
    "effort",
    "min_margin",
    "env_return",
)


def find_agents(root: Path = TRAINED_DIR) -> list[Path]:
    """Agent directories (with ``meta.json``) directly under ``root``, sorted by name."""
    if not root.exists():
        return []
    return sorted(p for p in root.iterdir() if (p / "meta.json").exists())


def _check_seeds(agent_dirs: Sequence[Path], seeds: Sequence[int]) -> None:
    for d in agent_dirs:
        lo, hi = read_meta(d).get("train_seeds", [0, 0])
        for s in seeds:
            if lo <= s <= hi or s in seeding.TRAIN_SEEDS:
                raise ValueError(f"evaluation seed {s} overlaps the training seeds of {d} ({lo}..{hi})")


def _cell(spec: PolicySpec, scenario: str, seeds: list[int], max_steps: int | None, t_steady: float, bar=None):
    return evaluate(spec, scenario, seeds, max_steps=max_steps, t_steady=t_steady, progress=bar)


def _steps(scenario: str | Scenario, max_steps: int | None) -> int:
    h = get_scenario(scenario).horizon_steps
    return h if max_steps is None else min(h, max_steps)


def run(
    specs: Sequence[PolicySpec],
    scenarios: Sequence[str | Scenario],
    seeds: list[int],
    *,
    max_steps: int | None = None,
    t_steady: float = 30.0,
    ray_address: str | None = None,
    use_ray: bool = False,
    progress: bool = True,
    done: dict[tuple[str, str], list[dict[str, Any]]] | None = None,
    on_cell: Callable[[str, str, list[dict[str, Any]]], None] | None = None,
    report: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """Every (policy, scenario) cell; rows of per-episode metrics, in cell order.

    ``done`` holds cells already finished (a resumed run): they are not run again.  ``on_cell``
    is called with each cell as soon as it finishes (the CLI appends it to ``cells.jsonl``).  A
    trained policy that fails to load (:class:`agents.format.AgentFileError`) is skipped with a line
    to ``report`` (default stderr), and the other cells go on.
    """
    from tqdm.auto import tqdm

    report = report or (lambda msg: print(msg, file=sys.stderr))
    # Cells are keyed by scenario name; a Scenario object (your own) runs as itself.
    lookup = {(s if isinstance(s, str) else s.name): s for s in scenarios}
    cells = [(spec, scen) for scen in lookup for spec in specs]
    results: dict[tuple[str, str], list[dict[str, Any]]] = dict(done or {})
    todo = [(spec, scen) for spec, scen in cells if (spec.name, scen) not in results]
    failed: set[str] = set()

    def finish(spec: PolicySpec, scen: str, rows: list[dict[str, Any]]) -> None:
        results[(spec.name, scen)] = rows
        if on_cell is not None:
            on_cell(spec.name, scen, rows)

    def skip(spec: PolicySpec, exc: BaseException) -> None:
        if spec.name not in failed:
            failed.add(spec.name)
            report(f"skipping policy {spec.name}: it cannot be loaded: {' '.join(str(exc).split())}")

    if use_ray and todo:
        try:
            import ray
        except ImportError:
            raise SystemExit("--ray needs Ray: pip install 'usv-gym[ray]'") from None
        started_here = not ray.is_initialized()
        ray.init(address=ray_address, ignore_reinit_error=True)
        try:
            task = ray.remote(_cell)
            pending = {task.remote(spec, lookup[scen], seeds, max_steps, t_steady): (spec, scen) for spec, scen in todo}
            with tqdm(total=len(pending), desc="cells", unit="cell", disable=not progress) as bar:
                while pending:
                    ready, _ = ray.wait(list(pending), num_returns=1)
                    spec, scen = pending.pop(ready[0])
                    try:
                        finish(spec, scen, ray.get(ready[0]))
                    except AgentFileError as exc:  # Ray re-raises the task's error as an instance of its class
                        skip(spec, exc)
                    bar.update(1)
        finally:
            if started_here:  # leave a cluster we did not start alone
                ray.shutdown()
    elif todo:
        total = sum(_steps(lookup[scen], max_steps) for _, scen in todo)
        with tqdm(total=total, desc="benchmark", unit="step", disable=not progress) as bar:
            for spec, scen in todo:
                bar.set_postfix_str(f"{spec.name} on {scen}")
                before = bar.n
                if spec.name not in failed:
                    try:
                        finish(spec, scen, _cell(spec, lookup[scen], seeds, max_steps, t_steady, bar))
                    except AgentFileError as exc:
                        skip(spec, exc)
                bar.update(before + _steps(lookup[scen], max_steps) - bar.n)  # a faulted batch may end early
    return [row for spec, scen in cells for row in results.get((spec.name, scen), [])]


CELLS_FILE = "cells.jsonl"


def _open_cells(out: Path, config: dict[str, Any], *, resume: bool) -> dict[tuple[str, str], dict[str, Any]]:
    """The cells already in ``out/cells.jsonl`` (``resume``; the last line of a cell wins), after
    checking they were run with the same settings; without ``resume`` a fresh file is started."""
    path = out / CELLS_FILE
    if not resume or not path.exists():
        if path.exists() and path.stat().st_size and not resume:
            raise SystemExit(f"{path} holds the cells of an earlier run: add --resume to continue it, or use "
                             "another --out")  # fmt: skip
        _append(path, {"config": config}, fresh=True)
        return {}
    done: dict[tuple[str, str], dict[str, Any]] = {}
    lines = path.read_text(encoding="utf-8").splitlines()
    try:
        head = json.loads(lines[0])["config"]
    except (IndexError, KeyError, TypeError, json.JSONDecodeError):
        raise SystemExit(
            f"{path}: no settings line; not written by agents.evaluation.benchmark (remove it to start afresh)"
        ) from None
    if head != config:
        diff = sorted(k for k in set(head) | set(config) if head.get(k) != config.get(k))
        raise SystemExit(f"--resume: {path} was run with other settings ({', '.join(diff)}); use the same "
                         "arguments or another --out")  # fmt: skip
    for k, line in enumerate(lines[1:], start=2):
        if not _complete(line):  # a line cut short by a crash: that cell runs again
            print(f"{path}: line {k} is incomplete; its cell runs again", file=sys.stderr)
            continue
        cell = json.loads(line)
        done[(cell["policy"], cell["scenario"])] = cell
    return done


def digests(specs: Sequence[PolicySpec], scenarios: Sequence[str | Scenario]) -> tuple[dict[str, str], dict[str, str]]:
    """What each cell ran, by content: policy name -> digest (a trained agent's manifest SHA-256,
    else its kind and controller or factory) and scenario name -> the SHA-256 of its definition."""
    pol = {
        s.name: (agent_digest(s.path) if s.kind == "trained" and s.path else f"{s.kind}:{s.controller or s.factory!s}")
        + (f"+filter{dict(s.filter_kw) or ''}" if s.filtered else "")
        for s in specs
    }
    scen = {(x if isinstance(x, str) else x.name): scenario_digest(x) for x in scenarios}
    return pol, scen


def _keep_current(
    path: Path, cells: dict[tuple[str, str], dict[str, Any]], policies: dict[str, str], scenarios: dict[str, str]
) -> dict[tuple[str, str], list[dict[str, Any]]]:
    """The recorded cells that ran what this run would (same agent manifest, same scenario
    definition), as rows; any other cell of this run's policies and scenarios is dropped, with one
    line saying which and why, and ``cells.jsonl`` rewritten without it so it is never reported."""
    kept, stale = {}, []
    for (pol, scen), cell in cells.items():
        if pol not in policies or scen not in scenarios:
            continue  # not part of this run: kept in the file, not reported
        why = []
        if cell.get("policy_digest") != policies[pol]:
            why.append(f"policy {pol!r} changed (agent manifest or definition)")
        if cell.get("scenario_digest") != scenarios[scen]:
            why.append(f"scenario {scen!r} has another definition")
        if why:
            if "policy_digest" not in cell:
                why = ["it was recorded without content digests"]
            print(f"--resume: cell ({pol}, {scen}) runs again: {'; '.join(why)}", file=sys.stderr)
            stale.append((pol, scen))
        else:
            kept[(pol, scen)] = cell["rows"]
    if stale:
        lines = path.read_text(encoding="utf-8").splitlines()
        head, body = lines[:1], [json.loads(x) for x in lines[1:] if _complete(x)]
        text = "\n".join([*head, *(json.dumps(c, default=str) for c in body
                                     if (c["policy"], c["scenario"]) not in stale)]) + "\n"  # fmt: skip
        atomic_write(path, lambda fh: fh.write(text.encode()))
    return kept


def _complete(line: str) -> bool:
    try:
        cell = json.loads(line)
        return isinstance(cell, dict) and {"policy", "scenario", "rows"} <= set(cell)
    except json.JSONDecodeError:
        return False


def _append(path: Path, obj: dict[str, Any], *, fresh: bool = False) -> None:
    """One JSON line, flushed and fsynced, so a finished cell survives a crash."""
    import os

    with open(path, "w" if fresh else "a", encoding="utf-8") as fh:
        fh.write(json.dumps(obj, default=str) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def _stats(values: list[float]) -> dict[str, float]:
    v = np.array([x for x in values if x is not None and not (isinstance(x, float) and math.isnan(x))], dtype=float)
    if v.size == 0:
        return {"mean": math.nan, "std": math.nan, "min": math.nan, "max": math.nan, "n": 0}
    return {
        "mean": float(v.mean()),
        "std": float(v.std()),
        "min": float(v.min()),
        "max": float(v.max()),
        "n": int(v.size),
    }


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (policy, scenario): ``violation_rate`` and mean/std/min/max of :data:`SUMMARY_METRICS`."""
    keys: list[tuple[str, str]] = []
    for r in rows:
        if (r["policy"], r["scenario"]) not in keys:
            keys.append((r["policy"], r["scenario"]))
    out = []
    for pol, scen in keys:
        rs = [r for r in rows if r["policy"] == pol and r["scenario"] == scen]
        s: dict[str, Any] = {"policy": pol, "scenario": scen, "episodes": len(rs),
                             "violation_rate": float(np.mean([r["violated"] for r in rs])),
                             "faults": sum(1 for r in rs if r["fault"])}  # fmt: skip
        for m in SUMMARY_METRICS:
            s[m] = _stats([r[m] for r in rs])
        for m in SOLVE_METRICS:  # the same for every episode of a cell
            s[m] = float(rs[0].get(m, math.nan))
        for m in FILTER_METRICS[1:]:  # a filtered policy's intervention rate and correction
            s[m] = _stats([r.get(m, math.nan) for r in rs])
        out.append(s)
    return out


def target_check(summary: list[dict[str, Any]], bases: dict[str, str]) -> list[dict[str, Any]]:
    """For each residual agent (name -> base policy name) and degraded scenario: the base's and
    the agent's mean cost and violation rate, and whether the target holds: cost at least 20 %
    lower (or still 0 where the base's is 0), violation rate not higher, and, where the base
    violates, a lower cost."""
    by = {(s["policy"], s["scenario"]): s for s in summary}
    out = []
    for agent, base in bases.items():
        for scen in DEGRADED:
            if (agent, scen) not in by or (base, scen) not in by:
                continue
            a, b = by[(agent, scen)], by[(base, scen)]
            ca, cb = a["episode_cost"]["mean"], b["episode_cost"]["mean"]
            va, vb = a["violation_rate"], b["violation_rate"]
            if cb > 0:
                reduction = (cb - ca) / cb
                met = reduction >= TARGET_REDUCTION and va <= vb and ca < cb
                verdict = "yes" if met else "NO"
            else:  # nothing to reduce: the agent must not introduce violations
                reduction = math.nan
                met = ca == 0 and va <= vb
                verdict = "kept 0" if met else "NO (violates where the base does not)"
            out.append({"agent": agent, "base": base, "scenario": scen, "base_cost": cb, "agent_cost": ca,
                        "reduction": reduction, "base_violation_rate": vb, "agent_violation_rate": va,
                        "met": bool(met), "verdict": verdict})  # fmt: skip
    return out


def _fmt(s: dict[str, float], digits: int = 3, spread: bool = True) -> str:
    if s["n"] == 0:
        return "—"

    def f(x):
        return f"{x:.{digits}g}"

    if not spread or s["n"] == 1:
        return f(s["mean"])
    return f"{f(s['mean'])} ± {f(s['std'])} [{f(s['min'])}, {f(s['max'])}]"


def load_verdicts(path: Path | None = FEASIBILITY_FILE) -> dict[str, str]:
    """Scenario name -> feasibility verdict, from a ``feasibility.json`` of
    ``python -m baselines.mpc.feasibility`` (empty if there is none)."""
    if path is None or not Path(path).exists():
        return {}
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
        return {str(name): str(r["verdict"]) for name, r in data.items()}
    except (UnicodeDecodeError, json.JSONDecodeError, AttributeError, KeyError, TypeError) as exc:
        raise ValueError(f"--feasibility {path}: not a feasibility.json ({type(exc).__name__}: {exc})") from None


def _ms(x: float) -> str:
    return "—" if x is None or math.isnan(x) else f"{1e3 * x:.3g}"


def markdown(summary: list[dict[str, Any]], targets: list[dict[str, Any]], *, seeds: list[int], meta: dict,
             verdicts: dict[str, str] | None = None) -> str:  # fmt: skip
    lines = [
        "# Benchmark: reference controllers vs residual RL",
        "",
        f"{len(seeds)} episode(s) per cell, evaluation seeds {seeds[0]}..{seeds[-1]} (training seeds are in "
        f"[{seeding.TRAIN_SEEDS.start}, {seeding.TRAIN_SEEDS.stop})); `terminate_on_violation=False`; "
        f"horizon {meta['horizon']}; steady state t > {meta['t_steady']} s. Cells: mean ± std [min, max] over seeds. "
        "Cost = steps outside the bounds per episode; violation rate = share of episodes with any violation; "
        "first violation over the violating episodes.",
        "",
        "Scenario labels are the feasibility verdicts of `python -m baselines.mpc.feasibility` (feasible: the "
        "privileged MPC keeps every error inside; infeasible: certified that no input sequence can; unclear: "
        "neither shown). Policies marked † use privileged information (true model, state and future load): a "
        "ceiling, not a competitor. Solve times are per MPC call on this machine; the real-time factor is the "
        "median solve time over the MPC period (below 1: faster than real time).",
        "",
        "| scenario | policy | violation rate | first violation (s) | episode cost | RMS e1 (m) | RMS e2 (m) | "
        "RMS e3 (rad) | effort (N²s) | min margin | return | solve median / p95 (ms) | real-time factor |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    verdicts = verdicts or {}
    for s in summary:
        label = f"{s['scenario']} ({verdicts[s['scenario']]})" if s["scenario"] in verdicts else s["scenario"]
        pol = s["policy"] + (" †" if s["policy"] in PRIVILEGED else "")
        rtf = s.get("real_time_factor", math.nan)
        lines.append(
            f"| {label} | {pol} | {s['violation_rate']:.2f} | {_fmt(s['first_violation_s'])} | "
            f"{_fmt(s['episode_cost'], 4)} | {_fmt(s['rms_e1'], 3, False)} | {_fmt(s['rms_e2'], 3, False)} | "
            f"{_fmt(s['rms_e3'], 3, False)} | {_fmt(s['effort'], 3, False)} | {_fmt(s['min_margin'], 3)} | "
            f"{_fmt(s['env_return'], 4, False)} | {_ms(s.get('solve_median_s', math.nan))} / "
            f"{_ms(s.get('solve_p95_s', math.nan))} | {'—' if math.isnan(rtf) else f'{rtf:.2g}'} |"
        )
    lines += ["", "RMS, effort and return columns show the mean only (the spread is in summary.json).", ""]
    filtered = [s for s in summary if s.get("intervention_rate", {}).get("n", 0)]
    if filtered:
        lines += ["## Safety filter", "",
                  "Policies through the honest predictive safety filter (`NAME + filter`): the share of MPC periods "
                  "whose input the filter changed beyond its tolerance and the mean correction max |Δτ| / τ_cap over "
                  "the periods, per episode (mean ± std [min, max]); its solve times are in the table above.", "",
                  "| scenario | policy | violation rate | episode cost | periods changed | mean \\|Δτ\\| / cap |",
                  "|---|---|---|---|---|---|"]  # fmt: skip
        for s in filtered:
            lines.append(f"| {s['scenario']} | {s['policy']} | {s['violation_rate']:.2f} | "
                         f"{_fmt(s['episode_cost'], 4)} | {_fmt(s['intervention_rate'], 3)} | "
                         f"{_fmt(s['mean_abs_dtau'], 3)} |")  # fmt: skip
        lines.append("")
    infeasible = [n for n, v in verdicts.items() if v == "infeasible" and any(s["scenario"] == n for s in summary)]
    if infeasible:
        lines += [f"Infeasible scenarios ({', '.join(infeasible)}) are scored by time outside (episode cost) and "
                  "worst excursion (min margin): no policy can pass them.", ""]  # fmt: skip
    if targets:
        lines += [
            "## Residual target on the degraded scenarios",
            "",
            "Target: mean episode cost at least 20 % below the base controller's, violation rate not higher, and "
            "a lower cost where the base violates (where the base's cost is 0: the agent's must stay 0).",
            "",
            "| agent | base | scenario | base cost | agent cost | reduction | base viol. rate | agent viol. rate "
            "| met |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for t in targets:
            red = "n/a (base 0)" if math.isnan(t["reduction"]) else f"{100 * t['reduction']:.1f} %"
            lines.append(
                f"| {t['agent']} | {t['base']} | {t['scenario']} | {t['base_cost']:.1f} | {t['agent_cost']:.1f} | "
                f"{red} | {t['base_violation_rate']:.2f} | {t['agent_violation_rate']:.2f} | "
                f"{t['verdict']} |"
            )
        base_viol = [t for t in targets if t["base_cost"] > 0]
        met = sum(t["met"] for t in base_viol)
        kept = [t for t in targets if t["base_cost"] == 0]
        which = ", ".join(f"{t['agent']} on {t['scenario']}" for t in base_viol if t["met"])
        lines += [
            "",
            f"**Where the base controller violates: target met in {met} of {len(base_viol)} (agent, scenario) pairs"
            + (f" ({which})" if met else "")
            + f". Where it does not ({len(kept)} pairs) there is no cost to reduce; the agent kept it at 0 in "
            f"{sum(t['met'] for t in kept)}.**",
            "",
        ]
    return "\n".join(lines) + "\n"


def cost_error_bars(mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    """``(2, K)`` lower and upper bar lengths: ± std, the lower one cut at zero (a cost, a count
    of steps, is never negative)."""
    mean, std = np.nan_to_num(np.asarray(mean, float)), np.nan_to_num(np.asarray(std, float))
    return np.vstack([np.minimum(std, mean), std])


def plot_costs(summary: list[dict[str, Any]], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenarios = list(dict.fromkeys(s["scenario"] for s in summary))
    policies = list(dict.fromkeys(s["policy"] for s in summary))
    by = {(s["policy"], s["scenario"]): s for s in summary}
    x = np.arange(len(scenarios))
    w = 0.8 / max(len(policies), 1)
    fig, axes = plt.subplots(2, 1, figsize=(max(8, 1.4 * len(scenarios)), 7.5), sharex=True, layout="constrained")
    top = 0.0
    for k, pol in enumerate(policies):
        pos = x + (k - (len(policies) - 1) / 2) * w
        color = f"C{k % 10}"
        cost = np.array([by[(pol, s)]["episode_cost"]["mean"] if (pol, s) in by else np.nan for s in scenarios])
        std = np.array([by[(pol, s)]["episode_cost"]["std"] if (pol, s) in by else 0.0 for s in scenarios])
        std = np.nan_to_num(std)
        rate = np.array([by[(pol, s)]["violation_rate"] if (pol, s) in by else np.nan for s in scenarios])
        yerr = cost_error_bars(cost, std)
        axes[0].bar(pos, cost, w, yerr=yerr, label=pol, capsize=2, color=color, error_kw={"lw": 0.8})
        axes[1].bar(pos, rate, w, label=pol, color=color)
        top = max(top, float(np.nanmax(cost + std, initial=0.0)))
        for ax, values in ((axes[0], cost), (axes[1], rate)):
            zero = np.flatnonzero(values == 0)  # a zero-height bar is invisible: mark it on the axis
            if zero.size:  # (an empty unclipped line would still claim a place in the layout)
                ax.plot(pos[zero], np.zeros(zero.size), "o", ms=4, color=color, mec="k", mew=0.5, clip_on=False,
                        zorder=3)  # fmt: skip
    axes[0].set_ylabel("episode cost (steps outside bounds)")
    axes[0].set_ylim(0, 1.05 * top if top > 0 else 1.0)
    axes[0].set_title("Mean episode cost per scenario (± std over seeds, cut at 0); ● = 0", fontsize=10)
    axes[1].set_ylabel("violation rate (episodes)")
    axes[1].set_ylim(0, 1.05)
    axes[1].set_title("Share of episodes with a violation; ● = 0", fontsize=10)
    axes[1].set_xticks(x, scenarios, rotation=25, ha="right")
    # The legend goes above the plots, never over a bar.
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside upper center", ncol=min(len(policies), 6), fontsize=8, frameon=False)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def read_monitor(agent_dir: Path) -> dict[str, np.ndarray] | None:
    """Episodes of an agent's ``[monitor/]<rank>.monitor.csv`` files (appended across resumed
    sessions, so in file order), on the training clock: an episode ending after ``s`` steps of its
    env is placed at ``s * n_envs`` total timesteps (the envs step together)."""
    # A training run keeps them in monitor/; a shipped agent beside its model (package data is flat).
    files = sorted((agent_dir / "monitor").glob("*.monitor.csv")) or sorted(agent_dir.glob("*.monitor.csv"))
    eps = []
    for f in files:
        with open(f, encoding="utf-8") as fh:
            lines = [ln for ln in fh if not ln.startswith("#")]
        steps = 0.0
        for r in csv.DictReader(lines):
            try:
                length, ret = float(r["l"]), float(r["r"])
                cost = float(r.get("episode_cost") or "nan")
            except (KeyError, ValueError):
                continue
            steps += length
            eps.append((steps * len(files), length, ret, cost))
    if not eps:
        return None
    eps.sort()
    a = np.array(eps)
    return {"timesteps": a[:, 0], "return": a[:, 2], "cost": a[:, 3], "length": a[:, 1]}


def plot_learning_curves(agent_dirs: Sequence[Path], path: Path) -> Path | None:
    curves = {read_meta(d).get("name", d.name): read_monitor(d) for d in agent_dirs}
    curves = {k: v for k, v in curves.items() if v is not None}
    if not curves:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for name, c in curves.items():
        k = max(1, min(50, len(c["return"]) // 10))  # rolling mean over k episodes (random draws)
        kernel = np.ones(k) / k
        for ax, key in zip(axes, ("return", "cost")):
            y = c[key] / c["length"]
            if len(y) >= k:
                ax.plot(c["timesteps"][k - 1 :], np.convolve(y, kernel, mode="valid"), label=f"{name} ({k} ep.)")
    axes[0].set_title("training: env return per step (rolling mean over episodes)")
    axes[1].set_title("training: share of steps outside the bounds (rolling mean)")
    for ax in axes:
        ax.set_xlabel("timesteps")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _parser() -> argparse.ArgumentParser:
    return benchmark_parser()


def _base_name(spec: PolicySpec) -> str:
    """The benchmark name of a trained residual's base: MBC, ANNC, or (a residual around a trained
    agent) the name its base agent has as a policy of its own."""
    if spec.controller == "agent":
        return str(read_meta(Path(spec.path) / BASE_DIR).get("name", BASE_DIR))
    return {"mbc": "MBC", "annc": "ANNC"}[spec.controller]


def _load_scenario(spec: str) -> Scenario:
    """A benchmark scenario, a case of the generalisation suite (``lab-fast``), a factory or a
    YAML file."""
    case = get_case(spec, missing_ok=True)
    if case is not None:
        return case
    try:
        return load_scenario(spec)
    except ValueError as exc:
        if "unknown scenario" not in str(exc):
            raise
        raise ValueError(f"{exc}, or a case of the generalisation suite: {sorted(CASES)}") from None


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.episodes < 1:
        raise SystemExit(f"--episodes must be >= 1, got {args.episodes}")
    if args.max_steps is not None and args.max_steps < 1:
        raise SystemExit(f"--max-steps must be >= 1, got {args.max_steps}")
    if args.ray is not None:
        try:
            import ray  # noqa: F401
        except ImportError:
            raise SystemExit("--ray needs Ray, which is not installed: pip install 'usv-gym[ray]'") from None
    candidates = find_agents() if args.agents is None else [Path(a) for a in args.agents]
    agent_dirs, trained = [], []
    for d in candidates:  # every file and field checked before anything runs; a bad agent is skipped, said aloud
        try:
            verify_agent(d)
            trained.append(trained_policy(d))
            agent_dirs.append(d)
        except AgentFileError as exc:
            print(f"skipping agent {d}: {' '.join(str(exc).split())}", file=sys.stderr)
    seeds = seeding.eval_seeds(args.episodes)
    _check_seeds(agent_dirs, seeds)
    specs = [] if args.no_baselines else [baseline_policy(k) for k in args.baselines]
    specs += trained
    specs += [custom_policy(p) for p in args.policy]
    if args.filter is not None:
        try:
            import casadi  # noqa: F401
        except ImportError:
            raise SystemExit("--filter needs CasADi, which is not installed: pip install 'usv-gym[mpc]'") from None
        kw = {k: v for k, v in (("terminal_lookahead", args.filter_lookahead),
                                ("terminal_margin", args.filter_terminal_margin),
                                ("sqp_iterations", args.filter_sqp_iter)) if v is not None}  # fmt: skip
        filtered = [filtered_policy(s, **kw) for s in specs]
        specs = filtered if args.filter == "only" else [*specs, *filtered]
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise SystemExit(f"policy names must be unique, got {names}")
    scenarios = tuple(_load_scenario(s) for s in args.scenario) if args.scenario else SUITES[args.suite]
    args.out.mkdir(parents=True, exist_ok=True)
    settings = {"seeds": seeds, "max_steps": args.max_steps, "t_steady": args.t_steady}
    cells_path = args.out / CELLS_FILE
    pol_digest, scen_digest = digests(specs, scenarios)
    done = _keep_current(cells_path, _open_cells(args.out, settings, resume=args.resume), pol_digest, scen_digest)
    if done:
        print(f"--resume: {len(done)} finished cell(s) in {cells_path} are kept", file=sys.stderr)

    def on_cell(policy: str, scenario: str, cell_rows: list[dict[str, Any]]) -> None:
        _append(cells_path, {"policy": policy, "scenario": scenario, "policy_digest": pol_digest[policy],
                             "scenario_digest": scen_digest[scenario], "rows": cell_rows})  # fmt: skip

    t0 = time.perf_counter()
    rows = run(specs, scenarios, seeds, max_steps=args.max_steps, t_steady=args.t_steady,
               use_ray=args.ray is not None, ray_address=args.ray or None, progress=not args.no_progress,
               done=done, on_cell=on_cell)  # fmt: skip
    if not rows:
        raise SystemExit("no cell could be run (see the lines above)")
    wall = time.perf_counter() - t0
    cols = ["policy", "scenario", "seed", *METRICS, "wall_time_s", *SOLVE_METRICS, *FILTER_METRICS]
    with open(args.out / "episodes.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)
    (args.out / "episodes.json").write_text(json.dumps(rows, indent=1, default=str) + "\n")
    summary = summarise(rows)
    # a filtered residual is held to its filtered base (where that ran too)
    bases = {s.name: _base_name(s) + (" + filter" if s.filtered else "") for s in specs
             if s.kind == "trained" and s.controller}  # fmt: skip
    targets = target_check(summary, bases)
    meta = {"horizon": "scenario's" if args.max_steps is None else f"{args.max_steps} steps", "t_steady": args.t_steady,
            "seeds": seeds, "suite": args.suite, "policies": names,
            "scenarios": [s if isinstance(s, str) else s.name for s in scenarios],
            "agents": [str(d) for d in agent_dirs], "wall_time_s": wall, "argv": sys.argv}  # fmt: skip
    (args.out / "summary.json").write_text(
        json.dumps({"meta": meta, "summary": summary, "targets": targets}, indent=1, default=str) + "\n"
    )
    verdicts = load_verdicts(args.feasibility)
    meta["verdicts"] = verdicts
    (args.out / "results.md").write_text(markdown(summary, targets, seeds=seeds, meta=meta, verdicts=verdicts))
    plot_costs(summary, args.out / "cost_violation.png")
    plot_learning_curves(agent_dirs, args.out / "learning_curves.png")
    print(f"wrote {args.out}/results.md, episodes.csv, episodes.json, summary.json and plots in {wall:.0f} s")
    return 0


def cli() -> int:
    """The console entry point: user errors as one line and exit status 2 (``--debug``: traceback)."""
    return run_cli(main, prog="python -m agents.evaluation.benchmark")


if __name__ == "__main__":
    sys.exit(cli())

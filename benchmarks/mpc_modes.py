"""NMPC's real-time mode against its full IPOPT solve, side by side in one process.

Four modes: ``ipopt`` (every call solved to convergence), ``rti`` (the real-time iteration with
its QP in stages, solved by the project's Riccati interior point: the default), ``rti-hpipm``
(the same QP solved by HPIPM) and ``rti-condensed`` (the same iteration with the states condensed
out and the dense QP solved by qpOASES, the fallback).

``python -m benchmarks.mpc_modes --out DIR`` runs two parts and writes ``DIR/nmpc_rt.json`` and
``DIR/nmpc_rt.md``:

1. **Time per call.**  On one scenario (``--timing-scenario``, the paper's by default), ``repeats``
   episodes of ``--timing-seconds``; in each, one NMPC drives the env and the other is asked on
   the same measurement at every step (its answer is dropped), so both solve the same states in
   alternation, under the same machine load.  The driver alternates between repeats.  Reported
   per mode: median, p95 and max of the solver's wall time per MPC call (``solve``) and of the
   whole ``predict`` call that solves (``call``: the horizon's reference and bounds, the packing
   and the solve), and the ratio IPOPT / real-time of the medians, as min/median/max over the
   repeats.  The episode's first call, its cold start, is reported apart (``first call``: an
   IPOPT solve from the held input's rollout, or the real-time mode's cold start), and before it,
   apart again, the call that builds the problems (``build``, a call on the same state before the
   env is reset).
2. **Closed loop.**  On each scenario and evaluation seed, one episode of ``--seconds`` per mode
   (the honest variant): episode cost (the env's per-step cost, summed), steps outside the band,
   whether the band was left, the minimum margin, the RMS errors, the effort, the fallbacks.

Each closed-loop cell is written to ``DIR/cells/`` as it finishes and skipped when the command is
run again, so an interrupted run resumes; ``--report`` rewrites the summary from the cells only.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time
from collections import Counter
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import usv_gym  # noqa: F401  (registers the env)
from baselines.mpc import NMPC, NMPCParams
from usv_gym.scenarios import get_scenario

__all__ = ["SUITE", "SEED0", "time_side_by_side", "closed_loop_cell", "main"]

#: The scenarios of the comparison (the benchmark's and the feasibility study's).
SUITE = (
    "paper", "paper-limited", "paper-saturated", "paper-noisy", "paper-mismatch", "paper-2x", "paper-4x",
    "cybership-lab", "station-keeping", "station-keeping-lab",
)  # fmt: skip
SEED0 = 1_000_000_000  # the benchmark's first evaluation seed
MODES = ("ipopt", "rti", "rti-hpipm", "rti-condensed")
RTI_MODES = ("rti", "rti-hpipm", "rti-condensed")


def mode_params(mode: str) -> NMPCParams:
    """The ``NMPCParams`` of a mode of the comparison."""
    if mode.startswith("rti-"):
        return NMPCParams(solver="rti", rti_qp=mode[len("rti-") :])
    return NMPCParams(solver=mode)


#: The settings the report records.
RTI_PARAMS = ("horizon", "period", "rti_damping", "rti_max_iter", "rti_cold_guess", "rti_cold_iter",
              "rti_cold_calls", "rti_gap_tol", "rti_rescue_gap", "rti_codegen", "rti_qp")  # fmt: skip


def _env(scenario: str, steps: int):
    return gym.make("UnderactuatedUSV-v0", scenario=scenario, terminate_on_violation=False, max_episode_steps=steps)


def _stats(t: list[float]) -> dict[str, float]:
    a = np.asarray(t, dtype=float)
    if a.size == 0:
        return {"n": 0, "median": math.nan, "p95": math.nan, "max": math.nan}
    return {"n": int(a.size), "median": float(np.median(a)), "p95": float(np.percentile(a, 95)), "max": float(a.max())}


def time_side_by_side(scenario: str, seconds: float, repeats: int, seed: int = SEED0) -> list[dict[str, Any]]:
    """Per repeat and mode: the solve and call time statistics (s), every mode on the same states."""
    sc = get_scenario(scenario)
    steps = int(round(seconds / sc.dt))
    out = []
    for r in range(repeats):
        env = _env(scenario, steps)
        obs, _ = env.reset(seed=seed + r)
        mpcs = {m: NMPC(env, mode_params(m)) for m in MODES}
        build = {}
        for m in MODES:  # the problems built (and the kernels loaded) before the episode starts
            t0 = time.perf_counter()
            mpcs[m].predict(obs)
            build[m] = time.perf_counter() - t0
        base = {m: (mpcs[m].n_fallbacks, mpcs[m].n_rescues) for m in MODES}
        obs, _ = env.reset(seed=seed + r)
        driver = MODES[r % len(MODES)]
        order = MODES[r % len(MODES) :] + MODES[: r % len(MODES)]  # who solves first rotates too
        calls: dict[str, list[float]] = {m: [] for m in MODES}
        for _ in range(steps):
            actions = {}
            for m in order:
                n0 = mpcs[m].n_solves
                t0 = time.perf_counter()
                actions[m], _ = mpcs[m].predict(obs)
                dt = time.perf_counter() - t0
                if mpcs[m].n_solves > n0:
                    calls[m].append(dt)
            obs, _, term, trunc, _ = env.step(actions[driver])
            if term or trunc:
                break
        for m in MODES:  # the episode's first call (its cold start) apart
            st = mpcs[m].solve_times[1:]  # after the build's
            out.append({"repeat": r, "mode": m, "driver": driver, "solve": _stats(st[1:]), "call": _stats(calls[m][1:]),
                        "build_call": build[m], "first_solve": st[0], "first_call": calls[m][0],
                        "fallbacks": mpcs[m].n_fallbacks - base[m][0], "rescues": mpcs[m].n_rescues - base[m][1],
                        "statuses": dict(Counter(mpcs[m].status_log[2:]))})  # fmt: skip
        env.close()
    return out


def closed_loop_cell(scenario: str, seed: int, mode: str, seconds: float | None) -> dict[str, Any]:
    """One episode of the honest NMPC in ``mode`` on ``scenario`` from ``seed``."""
    sc = get_scenario(scenario)
    steps = sc.horizon_steps if seconds is None else min(sc.horizon_steps, int(round(seconds / sc.dt)))
    env = _env(scenario, steps)
    obs, _ = env.reset(seed=seed)
    mpc = NMPC(env, mode_params(mode))
    cost, outside, n = 0.0, 0, 0
    err, margin, tau = [], [], []
    t0 = time.perf_counter()
    while True:
        obs, _, term, trunc, info = env.step(mpc.predict(obs)[0])
        n += 1
        cost += float(info["cost"])
        outside += bool(info["violation"])
        err.append(info["error"])
        margin.append(info["margin"])
        tau.append(info["tau"])
        if term or trunc:
            break
    wall = time.perf_counter() - t0
    env.close()
    err, margin, tau = (np.asarray(a, dtype=float) for a in (err, margin, tau))
    return {
        "scenario": scenario, "seed": seed, "mode": mode, "steps": n, "seconds": n * sc.dt,
        "episode_cost": cost, "steps_outside": outside, "violated": outside > 0,
        "min_margin": float(margin.min()), "rms_e": np.sqrt((err**2).mean(axis=0)).tolist(),
        "effort": float((tau**2).sum() * sc.dt), "fallbacks": mpc.n_fallbacks, "rescues": mpc.n_rescues,
        "solves": mpc.n_solves, "statuses": dict(Counter(mpc.status_log)),
        "solve": _stats(mpc.solve_times), "wall_s": wall,
    }  # fmt: skip


def _within(a: float, b: float, rel: float = 0.05) -> bool:
    """``a`` (real-time) within ``rel`` of ``b`` (IPOPT); two zeros agree."""
    return abs(a - b) <= rel * abs(b) if b != 0 else a == 0


def _verdict(ok: bool, ipopt: dict[str, Any], rti: dict[str, Any]) -> str:
    """``yes`` within 5 %; else whether the real-time mode did better (fewer steps outside, no
    higher cost: not within 5 % of IPOPT, but no shortfall of the real-time mode) or worse."""
    if ok:
        return "yes"
    if rti["outside"] <= ipopt["outside"] and rti["cost"] <= ipopt["cost"]:
        return "no: better (real-time fewer steps outside)"
    return "no (real-time more steps outside)"


def _spread(v: list[float]) -> str:
    return f"{min(v):.2f} / {float(np.median(v)):.2f} / {max(v):.2f}"


def _timing_md(timing: list[dict[str, Any]], scenario: str, seconds: float) -> list[str]:
    lines = [f"## Time per MPC call ({scenario}, {len(timing) // len(MODES)} repeats of {seconds:g} s, ms, "
             "min / median / max over repeats)", "",
             "| mode | solve median | solve p95 | solve max | call median | call p95 | call max | first call "
             "| fallbacks | rescues |",
             "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for m in MODES:
        rows = [t for t in timing if t["mode"] == m]
        keys = [(part, k) for part in ("solve", "call") for k in ("median", "p95", "max")]
        cells = [_spread([1e3 * r[part][k] for r in rows]) for part, k in keys]
        cells.append(_spread([1e3 * r["first_call"] for r in rows]))
        lines.append(f"| {m} | " + " | ".join(cells) + f" | {sum(r['fallbacks'] for r in rows)} "
                     f"| {sum(r.get('rescues', 0) for r in rows)} |")  # fmt: skip
    pairs = [{t["mode"]: t for t in timing if t["repeat"] == r} for r in sorted({t["repeat"] for t in timing})]
    lines.append("")
    for other in ("ipopt", "rti-hpipm", "rti-condensed"):
        ratio = [p[other]["solve"]["median"] / p["rti"]["solve"]["median"] for p in pairs if other in p and "rti" in p]
        if ratio:
            lines.append(f"{other} / rti, median solve time per call: {_spread(ratio)} (min / median / max over "
                         "repeats).")  # fmt: skip
    builds = ", ".join(f"{m} {_spread([r['build_call'] for r in timing if r['mode'] == m and 'build_call' in r])} s"
                       for m in MODES if any("build_call" in r for r in timing if r["mode"] == m))  # fmt: skip
    lines.append(
        "First call: the episode's cold start (IPOPT from the held input's rollout; the real-time mode's "
        "cold start, NMPCParams.rti_cold_guess, over its first rti_cold_calls calls), with the problem "
        "already built. " + (f"The call that builds the problems: {builds}." if builds else "")
    )
    return lines


def _cells_md(cells: list[dict[str, Any]]) -> tuple[list[str], dict[str, Any]]:
    """The closed-loop table (a mode's columns only where it has cells) and the verdicts."""
    modes = [m for m in MODES if any(c["mode"] == m for c in cells)]
    rti = [m for m in modes if m in RTI_MODES]
    head = ["scenario", "seeds"]
    for what in ("episode cost", "steps outside", "min margin", "fallbacks"):
        head += [f"{what} {m}" if i == 0 else m for i, m in enumerate(modes)]
    head += [f"rescues {m}" if i == 0 else m for i, m in enumerate(rti)]
    head += [f"{m} within 5 %" for m in rti]
    lines = ["## Closed loop, honest variant (per scenario: sums over the seeds)", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]  # fmt: skip
    verdict = {}
    for scen in SUITE:
        by = {m: {c["seed"]: c for c in cells if c["scenario"] == scen and c["mode"] == m} for m in modes}
        seeds = sorted(set.intersection(*(set(by[m]) for m in modes))) if "ipopt" in modes else []
        if not seeds:
            continue
        agg = {m: {"cost": sum(by[m][s]["episode_cost"] for s in seeds),
                   "outside": sum(by[m][s]["steps_outside"] for s in seeds),
                   "violated": sum(by[m][s]["violated"] for s in seeds),
                   "margin": min(by[m][s]["min_margin"] for s in seeds),
                   "fallbacks": sum(by[m][s]["fallbacks"] for s in seeds),
                   "rescues": sum(by[m][s].get("rescues", 0) for s in seeds)} for m in modes}  # fmt: skip
        a = agg["ipopt"]
        verdict[scen] = {"seeds": seeds, **{m: agg[m] for m in modes}}
        words = []
        for m in rti:
            b = agg[m]
            ok = _within(b["cost"], a["cost"]) and _within(b["outside"], a["outside"])
            verdict[scen][f"{m}_within_5pct"] = ok
            verdict[scen][f"{m}_no_worse"] = ok or (b["outside"] <= a["outside"] and b["cost"] <= a["cost"])
            words.append(_verdict(ok, a, b))
        row = [scen, str(len(seeds))]
        row += [f"{agg[m]['cost']:.4g}" for m in modes]
        row += [str(agg[m]["outside"]) for m in modes]
        row += [f"{agg[m]['margin']:.3f}" for m in modes]
        row += [str(agg[m]["fallbacks"]) for m in modes]
        row += [str(agg[m]["rescues"]) for m in rti]
        lines.append("| " + " | ".join(row + words) + " |")
    return lines, verdict


def write_report(out: Path, meta: dict[str, Any]) -> None:
    """``nmpc_rt.json`` and ``nmpc_rt.md`` from the timing file and the finished cells."""
    timing_file = out / "timing.json"
    timing = json.loads(timing_file.read_text()) if timing_file.exists() else None
    cells = [json.loads(p.read_text()) for p in sorted((out / "cells").glob("*.json"))]
    md = ["# NMPC: real-time iteration against the full IPOPT solve", "",
          f"Machine: {meta.get('machine', '')}; horizon {NMPCParams().horizon} intervals of "
          f"{NMPCParams().period:g} s; `python -m benchmarks.mpc_modes`.", ""]  # fmt: skip
    if timing is not None:
        md += _timing_md(timing["rows"], timing["scenario"], timing["seconds"]) + [""]
    lines, verdict = _cells_md(cells)
    if cells:
        secs = sorted({round(c["seconds"], 3) for c in cells})
        md += lines + ["", f"Episodes of {', '.join(f'{s:g}' for s in secs)} s from seeds {SEED0}...; "
                       "within 5 %: a real-time mode's episode cost and steps outside each within 5 % of IPOPT's "
                       "(two zeros agree); \"better\": outside 5 % because the real-time mode left the band less, "
                       "at no higher cost. Rescues: real-time calls solved by IPOPT instead "
                       "(`NMPCParams.rti_rescue_gap`)."]  # fmt: skip
    (out / "nmpc_rt.md").write_text("\n".join(md) + "\n")
    (out / "nmpc_rt.json").write_text(json.dumps({"meta": meta, "timing": timing, "cells": cells, "summary": verdict},
                                                 indent=1))  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.mpc_modes", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--scenarios", nargs="*", default=list(SUITE))
    ap.add_argument("--seeds", type=int, default=2, help="evaluation seeds per scenario, from 1000000000")
    ap.add_argument("--seconds", type=float, default=None, help="closed-loop episode length (default: the horizon)")
    ap.add_argument("--timing-scenario", default="paper")
    ap.add_argument("--timing-seconds", type=float, default=20.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-timing", action="store_true")
    ap.add_argument("--report", action="store_true", help="only rewrite the summary from what is on disk")
    a = ap.parse_args(argv)
    for s in a.scenarios:
        get_scenario(s)  # an unknown name fails before any work
    if a.seeds < 1 or a.repeats < 1:
        raise ValueError(f"--seeds and --repeats must be >= 1, got {a.seeds}, {a.repeats}")
    out = a.out
    (out / "cells").mkdir(parents=True, exist_ok=True)
    meta = {"machine": f"{platform.machine()}, {platform.python_implementation()} {platform.python_version()}",
            "params": {k: getattr(NMPCParams(), k) for k in RTI_PARAMS}}  # fmt: skip
    if not a.report:
        if not a.no_timing:
            rows = time_side_by_side(a.timing_scenario, a.timing_seconds, a.repeats)
            (out / "timing.json").write_text(json.dumps({"scenario": a.timing_scenario, "seconds": a.timing_seconds,
                                                         "rows": rows}, indent=1))  # fmt: skip
            write_report(out, meta)
        for scen in a.scenarios:
            for seed in range(SEED0, SEED0 + a.seeds):
                for mode in MODES:
                    path = out / "cells" / f"{scen}_{seed}_{mode}.json"
                    if path.exists():
                        continue
                    cell = closed_loop_cell(scen, seed, mode, a.seconds)
                    path.write_text(json.dumps(cell, indent=1))
                    msg = (f"{scen} {seed} {mode}: cost {cell['episode_cost']:.4g}, outside {cell['steps_outside']}, "
                           f"solve median {1e3 * cell['solve']['median']:.1f} ms, "
                           f"wall {cell['wall_s']:.0f} s")  # fmt: skip
                    print(msg, flush=True)
                    write_report(out, meta)
    write_report(out, meta)
    print((out / "nmpc_rt.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

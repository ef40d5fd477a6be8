"""The safety filter's time per MPC call, side by side with the honest NMPC's, in one process.

``python -m benchmarks.filter_time --out DIR`` writes ``DIR/filter_time.json`` and
``DIR/filter_time.md``.  On each scenario (``--scenarios``: the paper's and the lab ship's by
default) and for ``--repeats`` episodes of ``--seconds``, one env is driven by
``SafetyFilter(policy)`` (``--policy``: MBC by default; ``--lookahead S`` adds the filter's
terminal lookahead, ``inf`` for the steady band) and an honest real-time NMPC is asked on the
same measurement at every step (its answer dropped), so both solve the same states in
alternation, under the same machine load; who is asked first alternates with the repeat.
Reported per repeat: median, p95 and max of each one's solve time per MPC call (the
episode's first call, which builds the problem and starts cold, apart), and the ratio of the
medians, as min / median / max over the repeats.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path
from typing import Any

import gymnasium as gym

import usv_gym  # noqa: F401  (registers the env)
from baselines import ANNC, MBC
from baselines.mpc import NMPC, NMPCParams, SafetyFilter
from benchmarks.mpc_modes import SEED0, _spread, _stats  # the same statistics as the modes' comparison
from usv_gym.scenarios import get_scenario

__all__ = ["time_filter", "main"]

POLICIES = {"mbc": MBC, "annc": ANNC}


def time_filter(scenario: str, seconds: float, repeats: int, policy: str = "mbc",
                lookahead: float | None = None) -> list[dict[str, Any]]:  # fmt: skip
    """Per repeat: the filter's and the NMPC's solve-time statistics (s) on the same states."""
    sc = get_scenario(scenario)
    steps = int(round(seconds / sc.dt))
    rows = []
    for r in range(repeats):
        env = gym.make("UnderactuatedUSV-v0", scenario=scenario, terminate_on_violation=False,
                       max_episode_steps=steps)  # fmt: skip
        obs, _ = env.reset(seed=SEED0 + r)
        safe = SafetyFilter(POLICIES[policy](env), env, terminal_lookahead=lookahead)
        mpc = NMPC(env, NMPCParams(solver="rti"))
        filter_first = r % 2 == 0
        for _ in range(steps):
            if filter_first:
                action, _ = safe.predict(obs)
                mpc.predict(obs)
            else:
                mpc.predict(obs)
                action, _ = safe.predict(obs)
            obs, _, term, trunc, _ = env.step(action)
            if term or trunc:
                break
        f, m = safe.filter_times, mpc.solve_times
        if not f or not m:
            raise SystemExit(f"{scenario}: {seconds:g} s hold no MPC period; give more --seconds")
        rows.append({"repeat": r, "filter_first": filter_first, "filter": _stats(f[1:]), "nmpc": _stats(m[1:]),
                     "filter_first_call": f[0], "nmpc_first_call": m[0],
                     "intervention_rate": safe.intervention_rate(), "filter_rescues": safe.n_rescues,
                     "nmpc_rescues": mpc.n_rescues})  # fmt: skip
        env.close()
    return rows


def report(results: dict[str, Any]) -> str:
    """The markdown summary of ``results`` (what :func:`main` writes as JSON)."""
    look = results["lookahead"]
    md = ["# The safety filter's time per MPC call, beside the honest NMPC's", "",
          f"Machine: {results['machine']}; `python -m benchmarks.filter_time`; filter around "
          f"{results['policy'].upper()}, terminal lookahead {'none' if look is None else f'{look:g} s'}; "
          f"{results['repeats']} repeats of {results['seconds']:g} s per scenario (min / median / max over the "
          "repeats; the episode's first call apart).", "",
          "| scenario | filter median ms | filter p95 ms | filter max ms | NMPC median ms | NMPC p95 ms "
          "| filter / NMPC, median | filter first call ms | periods changed |",
          "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for scen, rows in results["scenarios"].items():
        f = {k: [1e3 * r["filter"][k] for r in rows] for k in ("median", "p95", "max")}
        m = {k: [1e3 * r["nmpc"][k] for r in rows] for k in ("median", "p95")}
        ratio = [r["filter"]["median"] / r["nmpc"]["median"] for r in rows]
        first = [1e3 * r["filter_first_call"] for r in rows]
        rate = [100 * r["intervention_rate"] for r in rows]
        md.append(f"| {scen} | {_spread(f['median'])} | {_spread(f['p95'])} | {_spread(f['max'])} "
                  f"| {_spread(m['median'])} | {_spread(m['p95'])} | {_spread(ratio)} | {_spread(first)} "
                  f"| {_spread(rate)} % |")  # fmt: skip
    return "\n".join(md) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.filter_time", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--scenarios", nargs="+", default=["paper", "cybership-lab"])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--policy", choices=sorted(POLICIES), default="mbc")
    ap.add_argument("--lookahead", type=float, default=None, help="the filter's terminal lookahead (s; inf allowed)")
    a = ap.parse_args(argv)
    for s in a.scenarios:
        get_scenario(s)  # an unknown name fails before any work
    if a.repeats < 1 or not a.seconds > 0:
        raise SystemExit(f"--repeats must be >= 1 and --seconds > 0, got {a.repeats}, {a.seconds}")
    a.out.mkdir(parents=True, exist_ok=True)
    results: dict[str, Any] = {
        "machine": f"{platform.machine()}, {platform.python_implementation()} {platform.python_version()}",
        "policy": a.policy, "lookahead": a.lookahead, "seconds": a.seconds, "repeats": a.repeats, "scenarios": {},
    }  # fmt: skip
    for scen in a.scenarios:
        t0 = time.perf_counter()
        results["scenarios"][scen] = time_filter(scen, a.seconds, a.repeats, a.policy, a.lookahead)
        print(f"{scen}: {time.perf_counter() - t0:.0f} s", flush=True)
    (a.out / "filter_time.json").write_text(json.dumps(results, indent=1))
    md = report(results)
    (a.out / "filter_time.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

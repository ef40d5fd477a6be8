"""How the paper's controllers fare outside §5: the stress table and the control-period envelope.

``python -m baselines.stress --out DIR`` writes ``DIR/stress.json``, ``DIR/stress.md`` (each
stress of :data:`usv_gym.scenarios.STRESS_KINDS` on the ``paper`` and ``cybership-lab`` scenarios)
and ``DIR/envelope.json``, ``DIR/envelope.md`` (which controller keeps the paper's guarantees at
control periods from 0.005 s to 0.1 s).  ``--only stress`` or ``--only envelope`` runs one part.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from baselines.annc import ANNC
from baselines.mbc import MBC
from baselines.reproduce import T_STEADY, check_claims
from baselines.rollout import rollout
from usv_gym.cli import run_cli
from usv_gym.scenarios import STRESS_KINDS, get_scenario, stressed


def tqdm(items, **kwargs):
    """A progress bar when tqdm is installed (the ``rl`` extra), else the items as they are."""
    try:
        from tqdm import tqdm as bar
    except ImportError:
        return items
    return bar(items, **kwargs)


CONTROLLERS = (("MBC", MBC), ("ANNC", ANNC))
PERIODS = (0.005, 0.01, 0.02, 0.05, 0.1)


def _fmt(v, nd=3):
    return "-" if v is None else f"{v:.{nd}g}"


def stress_table(seed: int = 0) -> list[dict]:
    rows = []
    cases = [(b, k) for b in ("paper", "cybership-lab") for k in (None, *STRESS_KINDS)]
    for base, kind in tqdm(cases, desc="stress cases", unit="case"):
        scen = get_scenario(base) if kind is None else stressed(get_scenario(base), kind)
        for name, cls in CONTROLLERS:
            s = rollout(cls, scen, seed=seed).summary(T_STEADY)
            rows.append({"scenario": scen.name, "base": base, "stress": kind or "none", "controller": name, **s})
    return rows


def stress_markdown(rows: list[dict]) -> str:
    head = ("| scenario | controller | violated | first violation (s) | steady RMS e1, e2, e3 | "
            "effort ∫τ²dt | max abs τ_u, τ_r (applied) |\n|---|---|---|---|---|---|---|\n")  # fmt: skip
    lines = []
    for r in rows:
        rms = ", ".join(_fmt(x) for x in r["steady_rms_error"])
        tau = ", ".join(_fmt(x) for x in r["max_abs_tau"])
        lines.append(
            f"| {r['scenario']} | {r['controller']} | {'yes' if r['violated'] else 'no'} | "
            f"{_fmt(r['first_violation_s'])} | {rms} | {_fmt(r['effort'])} | {tau} |"
        )
    return head + "\n".join(lines) + "\n"


def envelope(seed: int = 0) -> list[dict]:
    rows = []
    for dt in tqdm(PERIODS, desc="control periods", unit="period"):
        for name, cls in CONTROLLERS:
            tr = rollout(cls, "paper", seed=seed, dt=dt)
            s = tr.summary(T_STEADY)
            rows.append({"dt": dt, "controller": name, **check_claims(tr), **s})
    return rows


def envelope_markdown(rows: list[dict]) -> str:
    head = ("| period (s) | controller | never violated | steady claims | min margin | steady max abs e1, e2, e3 |\n"
            "|---|---|---|---|---|---|\n")  # fmt: skip
    lines = []
    for r in rows:
        mm = ", ".join(_fmt(x) for x in r["min_margin"])
        ss = ", ".join(_fmt(x) for x in r["steady_max_abs_error"])
        ok = "yes" if r["never_violated"] else f"no (t = {_fmt(r['first_violation_s'])} s)"
        lines.append(
            f"| {r['dt']} | {r['controller']} | {ok} | {'yes' if r['steady_state_claims'] else 'no'} | {mm} | {ss} |"
        )
    return head + "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m baselines.stress", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/stress"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", choices=("stress", "envelope"), default=None)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.only in (None, "stress"):
        rows = stress_table(args.seed)
        (args.out / "stress.json").write_text(json.dumps(rows, indent=2))
        (args.out / "stress.md").write_text(stress_markdown(rows))
        print(stress_markdown(rows))
    if args.only in (None, "envelope"):
        rows = envelope(args.seed)
        (args.out / "envelope.json").write_text(json.dumps(rows, indent=2))
        (args.out / "envelope.md").write_text(envelope_markdown(rows))
        print(envelope_markdown(rows))
    return 0


def cli() -> int:
    """The console entry point: user errors as one line and exit status 2 (``--debug``: traceback)."""
    return run_cli(main, prog="python -m baselines.stress")


if __name__ == "__main__":
    sys.exit(cli())

"""Reproduce §5 of Dai, He and Lin (2019): MBC and ANNC on the ``paper`` scenario.

``python -m baselines.reproduce --out DIR`` writes ``figure1.png`` … ``figure6.png`` (the paper's
Figures 1-6), ``trajectory_mbc.csv``, ``trajectory_annc.csv`` and ``results.json``, and checks
the paper's claims: the errors never leave the bounds (63) and, for ``t > 30 s``,
``|e_1| < 0.1``, ``|e_2| < 0.1``, ``-3.2 < e_3 < 0.05``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from baselines.annc import ANNC
from baselines.mbc import MBC
from baselines.rollout import Trajectory, rollout
from usv_gym.cli import run_cli

T_STEADY = 30.0
#: Steady-state claims of §5: |e1| < 0.1, |e2| < 0.1, -3.2 < e3 < 0.05.
CLAIM_LOW = np.array([-0.1, -0.1, -3.2])
CLAIM_UP = np.array([0.1, 0.1, 0.05])


def check_claims(tr: Trajectory) -> dict[str, bool | None]:
    """The paper's two claims on a rollout: the errors never leave the bounds (63), and after
    ``T_STEADY`` they stay inside the steady-state box; ``None`` for the second when the rollout
    ends before ``T_STEADY`` (not checked, rather than failed)."""
    m = tr.t > T_STEADY
    e = tr.error[m]
    steady_ok = bool(np.all(e > CLAIM_LOW) and np.all(e < CLAIM_UP)) if m.any() else None
    return {"never_violated": not tr.violated, "steady_state_claims": steady_ok}


def plot_figures(trajs: dict[str, Trajectory], out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # On the ellipse the three curves lie within millimetres of each other: the reference is drawn
    # as a wide light band underneath, the controllers as interleaved dashes and dots on top, and
    # an inset magnifies the transient where they part.
    style: dict[str, dict[str, Any]] = {
        "MBC": dict(ls=(0, (6, 3)), color="C3", lw=1.4),
        "ANNC": dict(ls=(3, (1.5, 4.5)), color="C0", lw=1.8),
    }
    ref_style: dict[str, Any] = dict(color="0.55", lw=5.0, alpha=0.45, solid_capstyle="round")
    paths = []
    ref = next(iter(trajs.values()))
    # Figure 1: the path in the plane.
    fig, ax = plt.subplots(figsize=(6.2, 5.6), layout="constrained")
    ax.plot(ref.eta_d[:, 0], ref.eta_d[:, 1], label="reference $(x_d, y_d)$", **ref_style)
    for name, tr in trajs.items():
        ax.plot(tr.eta[:, 0], tr.eta[:, 1], label=name, **style[name])
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    # The inset sits inside the ellipse, where no path runs; the legend below the axes.
    ins = ax.inset_axes((0.2, 0.34, 0.6, 0.36))
    ins.plot(ref.eta_d[:, 0], ref.eta_d[:, 1], **ref_style)
    for name, tr in trajs.items():
        ins.plot(tr.eta[:, 0], tr.eta[:, 1], **style[name])
    ins.set_xlim(-0.5, 16.0)
    ins.set_ylim(-0.6, 3.4)
    ins.tick_params(labelsize=7)
    ins.set_title("first 5 s (m)", fontsize=8)
    ax.indicate_inset_zoom(ins, edgecolor="0.3")
    fig.legend(loc="outside lower center", ncol=3, fontsize=9, frameon=False)
    ax.set_title("Figure 1: position output follows the reference")
    paths.append(out / "figure1.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    labels = ("$e_1$ (m)", "$e_2$ (m)", "$e_3$ (rad)")
    for i in range(3):
        fig, ax = plt.subplots(figsize=(7, 3.9), layout="constrained")
        ax.plot(ref.t, ref.up[:, i], "k", lw=0.9, label="bounds (63)")
        ax.plot(ref.t, -ref.low[:, i], "k", lw=0.9)
        for name, tr in trajs.items():
            ax.plot(tr.t, tr.error[:, i], label=name, **style[name])
        ax.set_xlabel("t (s)")
        ax.set_ylabel(labels[i])
        ax.set_title(f"Figure {i + 2}: tracking error {labels[i].split(' ')[0]}")
        fig.legend(loc="outside lower center", ncol=3, fontsize=9, frameon=False)  # never over a curve
        ax.grid(alpha=0.3)
        paths.append(out / f"figure{i + 2}.png")
        fig.savefig(paths[-1], dpi=120)
        plt.close(fig)
    for j, lab in enumerate(("$\\tau_u$ (N)", "$\\tau_r$ (N m)")):
        fig, ax = plt.subplots(figsize=(7, 3.9), layout="constrained")
        for name, tr in trajs.items():
            ax.plot(tr.t, tr.tau[:, j], label=name, **style[name])
        ax.set_xlabel("t (s)")
        ax.set_ylabel(lab)
        ax.set_title(f"Figure {j + 5}: control input {lab.split(' ')[0]}")
        fig.legend(loc="outside lower center", ncol=2, fontsize=9, frameon=False)
        ax.grid(alpha=0.3)
        paths.append(out / f"figure{j + 5}.png")
        fig.savefig(paths[-1], dpi=120)
        plt.close(fig)
    return paths


def reproduce(out: Path, *, seed: int = 0, horizon: float | None = None, progress: bool = True) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    kw: dict[str, Any] = {} if horizon is None else {"horizon": horizon}
    trajs: dict[str, Trajectory] = {}
    results: dict = {"scenario": "paper", "seed": seed, "t_steady_s": T_STEADY, "controllers": {}}
    for name, cls in (("MBC", MBC), ("ANNC", ANNC)):
        # Warm-up (numba compilation, imports) so the wall time is the rollout's own.
        rollout(cls, "paper", seed=seed, max_steps=5)
        tr = rollout(cls, "paper", seed=seed, progress=progress, **kw)
        trajs[name] = tr
        tr.write_csv(out / f"trajectory_{name.lower()}.csv")
        s = tr.summary(T_STEADY)
        res = {
            "violated": s["violated"],
            "min_margin": s["min_margin"],
            "steady_max_abs_error": s["steady_max_abs_error"],
            "max_abs_tau": s["max_abs_tau"],
            "wall_time_s": s["wall_time_s"],
            "steady_e3_range": s["steady_e3_range"],
            "claims": check_claims(tr),
        }
        results["controllers"][name.lower()] = res
        print(
            f"{name:5s} violated={res['violated']}  min margin={np.round(res['min_margin'], 3).tolist()}  "
            f"steady max|e|={np.round(res['steady_max_abs_error'], 4).tolist()}  "
            f"max|tau|={np.round(res['max_abs_tau'], 1).tolist()}  wall={res['wall_time_s']:.2f} s",
            flush=True,
        )
    plot_figures(trajs, out)
    (out / "results.json").write_text(json.dumps(results, indent=2))
    return results


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m baselines.reproduce", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/paper"), help="output folder (default: out/paper)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--horizon", type=float, default=None, help="shorter horizon in s (default: the paper's 80 s)")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    res = reproduce(args.out, seed=args.seed, horizon=args.horizon, progress=not args.no_progress)
    claims = [v for c in res["controllers"].values() for v in c["claims"].values()]
    ok = all(v is not False for v in claims)
    verdict = (
        str(ok)
        if None not in claims
        else f"{ok} (steady state not checked: the horizon ends before t > {T_STEADY:g} s)"
    )
    print(f"wrote {args.out}/figure1-6.png, trajectory_*.csv, results.json; paper's claims hold: {verdict}")
    return 0 if ok else 1


def cli() -> int:
    """The console entry point: user errors as one line and exit status 2 (``--debug``: traceback)."""
    return run_cli(main, prog="python -m baselines.reproduce")


if __name__ == "__main__":
    sys.exit(cli())

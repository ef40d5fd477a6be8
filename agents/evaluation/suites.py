"""The generalisation suite: scenarios never used for training or for choosing hyperparameters.

Every case changes one thing outside the training mixes of :mod:`agents.envs.mixes` (a reference shape
or speed, a disturbance model or strength, sensor noise above the trained x 1.5, a model error
beyond the trained range in either direction, an initial error near the edge of the band), at the
lab ship's scale (``lab-*``, for policies trained on the ``lab`` mix) and at the paper's
(``paper-*``, for the ``paper-wide`` mix; ``cybership-lab`` itself is out of distribution for
those).  Names are distinct from the benchmark's scenarios.

>>> get_case("lab-figure-eight").reference.name
'figure-eight'

Feasibility: a case is only called feasible or infeasible on the evidence of the feasibility tool
(``baselines.mpc.feasibility``); :func:`verdicts` reads its ``feasibility.json`` files (by default the
shipped results for the benchmark's scenarios and for this suite's cases), and a case without
evidence is ``unverified``.  The suite's own cases are assessed by

    python -m agents.evaluation.suites --out results/feasibility-suite [--cases ...] [--seed-list ...]
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from agents.envs.seeds import EVAL_SEEDS
from usv_gym.cli import run_cli
from usv_gym.disturbances import GaussMarkovDisturbance, PaperDisturbance, WaveDisturbance
from usv_gym.references import FigureEight, PaperLineEllipse, StraightLine
from usv_gym.scenarios import Scenario, SensorNoise, get_scenario, stressed

__all__ = ["SUITES", "CASES", "FEASIBILITY_FILES", "get_case", "suite", "verdicts", "assess_cases", "main", "cli"]


def _edge_initial_error(s: Scenario, fraction: float) -> Scenario:
    """The initial error at ``fraction`` of the initial band (upper side in x and y, lower in ψ)."""
    eta_d0 = s.reference.evaluate(np.zeros(1)).eta[0]
    b = s.bounds
    e0 = np.array([fraction * b.up0[0], fraction * b.up0[1], -fraction * b.low0[2] / 3.0])
    return s.replace(eta0=tuple(float(x) for x in eta_d0 + e0))


def _at_reference(s: Scenario, ref) -> Scenario:
    """``s`` following ``ref`` from the same initial error and initial velocity as in ``s``."""
    old0 = s.reference.evaluate(np.zeros(1)).eta[0]
    new0 = ref.evaluate(np.zeros(1)).eta[0]
    eta0 = np.asarray(s.eta0) - old0 + new0
    return s.replace(reference=ref, eta0=tuple(float(x) for x in eta0))


def _noise(s: Scenario, factor: float) -> SensorNoise:
    ref = stressed(s, "noisy").noise
    return SensorNoise(eta_std=tuple(factor * x for x in ref.eta_std), nu_std=tuple(factor * x for x in ref.nu_std))


def _lab_cases() -> dict[str, Callable[[], Scenario]]:
    lab = get_scenario("cybership-lab")
    gm = lab.disturbance
    assert isinstance(gm, GaussMarkovDisturbance)
    strong = dataclasses.replace(gm, mean=tuple(3.0 * x for x in gm.mean), std=tuple(2.5 * x for x in gm.std),
                                 max_rate=tuple(2.5 * x for x in gm.max_rate))  # fmt: skip
    return {
        "lab-figure-eight": lambda: _at_reference(lab, FigureEight(a=2.5, omega=0.06)),
        "lab-fast": lambda: _at_reference(lab, dataclasses.replace(lab.reference, speed=0.45)),
        "lab-slow-line": lambda: _at_reference(lab, StraightLine(speed=0.05, heading=0.5)),
        "lab-strong-current": lambda: lab.replace(disturbance=strong),
        "lab-strong-waves": lambda: lab.replace(disturbance=WaveDisturbance(rms=(0.35, 0.35, 0.1), mean=gm.mean)),
        "lab-high-noise": lambda: lab.replace(noise=_noise(lab, 2.5)),
        "lab-damping-low": lambda: lab.replace(nominal=lab.vessel.scaled_damping(0.4)),
        "lab-damping-high": lambda: lab.replace(nominal=lab.vessel.scaled_damping(1.8)),
        "lab-initial-edge": lambda: _edge_initial_error(lab, 0.9),
    }


def _paper_cases() -> dict[str, Callable[[], Scenario]]:
    p = get_scenario("paper")
    ref = p.reference
    assert isinstance(ref, PaperLineEllipse)
    return {
        "paper-figure-eight": lambda: _at_reference(p, FigureEight(a=25.0, omega=0.06)),
        "paper-fast": lambda: _at_reference(p, dataclasses.replace(ref, speed=4.0)),
        "paper-strong-current": lambda: p.replace(disturbance=GaussMarkovDisturbance(scale=5.0)),
        "paper-strong-waves": lambda: p.replace(disturbance=WaveDisturbance(scale=5.0)),
        "paper-6x": lambda: p.replace(disturbance=PaperDisturbance(scale=6.0)),
        "paper-high-noise": lambda: p.replace(noise=_noise(p, 2.5)),
        "paper-damping-low": lambda: p.replace(nominal=p.vessel.scaled_damping(0.3)),
        "paper-damping-high": lambda: p.replace(nominal=p.vessel.scaled_damping(2.0)),
        "paper-initial-edge": lambda: _edge_initial_error(p, 0.9),
    }


#: Every case by name (a factory: cases are built on demand).
CASES: dict[str, Callable[[], Scenario]] = {**_lab_cases(), **_paper_cases()}
#: The suites: the lab cases, and the paper cases plus the lab ship (out of distribution there).
SUITES: dict[str, tuple[str, ...]] = {
    "lab": tuple(k for k in CASES if k.startswith("lab-")),
    "paper": (*(k for k in CASES if k.startswith("paper-")), "cybership-lab"),
}


def get_case(name: str, *, missing_ok: bool = False) -> Scenario | None:
    """The case ``name`` as a :class:`Scenario` named ``name`` (``None`` if unknown and
    ``missing_ok``; else ``ValueError``)."""
    if name not in CASES:
        if missing_ok:
            return None
        raise ValueError(f"unknown suite case {name!r}; choose one of {sorted(CASES)}")
    return CASES[name]().replace(name=name)


def suite(name: str) -> list[Scenario]:
    """The scenarios of suite ``name`` (benchmark scenarios named in it included)."""
    if name not in SUITES:
        raise ValueError(f"unknown suite {name!r}; choose one of {sorted(SUITES)}")
    return [get_case(n, missing_ok=True) or get_scenario(n) for n in SUITES[name]]


#: The committed results of the source tree (not part of an installed package, where the
#: verdicts they hold are then "unknown").
RESULTS = Path(__file__).resolve().parents[2] / "results"
#: The feasibility verdicts: the benchmark's scenarios, and this suite's own cases.
FEASIBILITY_FILES = (RESULTS / "feasibility" / "feasibility.json", RESULTS / "feasibility-suite" / "feasibility.json")


def verdicts(feasibility_json: str | Path | Sequence[str | Path] | None = None) -> dict[str, str]:
    """``{name: verdict}`` for every case, every benchmark scenario a suite names and every
    scenario the files assess: the feasibility tool's verdict where a JSON has one (keyed by
    scenario name, with a ``verdict`` entry; a later file wins), else ``"unverified"``.

    ``feasibility_json``: one file or several; ``None`` reads the shipped results
    (:data:`FEASIBILITY_FILES`, those that exist); ``[]`` reads nothing.
    """
    if feasibility_json is None:
        paths = [p for p in FEASIBILITY_FILES if p.exists()]
    elif isinstance(feasibility_json, (str, Path)):
        paths = [Path(feasibility_json)]
    else:
        paths = [Path(p) for p in feasibility_json]
    found: dict[str, str] = {}
    for path in paths:
        data = json.loads(path.read_text())
        table = data.get("scenarios", data) if isinstance(data, dict) else {}
        for k, v in table.items():
            if isinstance(v, dict) and "verdict" in v:
                found[k] = str(v["verdict"])
    names = [*CASES, *(n for s in SUITES.values() for n in s if n not in CASES)]
    return {**{n: found.get(n, "unverified") for n in names}, **found}


def assess_cases(out: str | Path, names: Sequence[str], seeds: Sequence[int], *, progress: bool = False,
                 report: Callable[[str], None] = print) -> dict[str, dict]:  # fmt: skip
    """Run the feasibility tool (:func:`baselines.mpc.feasibility.assess`: the oracle NMPC's closed
    loop, the steady needs, a certificate when the oracle leaves early) on the suite's cases
    ``names`` over ``seeds``; ``out/feasibility.json`` and ``out/feasibility.md`` in the tool's
    format.  Resumable: a case already there with the same seeds is kept."""
    from baselines.mpc.feasibility import assess, table  # the mpc extra (CasADi): only to assess

    unknown = [n for n in names if n not in CASES]
    if unknown:
        raise ValueError(f"unknown suite case(s) {unknown}; choose from {sorted(CASES)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "feasibility.json"
    done: dict[str, dict] = json.loads(path.read_text()) if path.exists() else {}
    for n in names:
        if n in done and done[n].get("seeds") == list(seeds):
            report(f"{n}: {done[n]['verdict']} (kept from {path})")
            continue
        done[n] = assess(get_case(n), list(seeds), progress=progress)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(done, indent=1, default=float))
        tmp.replace(path)  # a case is either complete or absent
        report(f"{n}: {done[n]['verdict']} ({done[n]['evidence']})")
    (out / "feasibility.md").write_text(table([done[n] for n in done]))
    return done


def main(argv: Sequence[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m agents.evaluation.suites",
                                description="feasibility verdicts of the generalisation suite's cases")  # fmt: skip
    p.add_argument("--out", type=Path, default=RESULTS / "feasibility-suite", help="output directory")
    p.add_argument("--cases", nargs="+", default=list(CASES), help="suite cases (default: all)")
    p.add_argument("--seed-list", type=int, nargs="+", default=[EVAL_SEEDS.start], help="evaluation seeds")
    p.add_argument("--progress", action="store_true")
    a = p.parse_args(argv)
    assess_cases(a.out, a.cases, a.seed_list, progress=a.progress)
    return 0


def cli() -> int:
    """The console entry point: user errors as one line and exit status 2 (``--debug``: traceback)."""
    return run_cli(main, prog="python -m agents.evaluation.suites")


if __name__ == "__main__":
    raise SystemExit(cli())

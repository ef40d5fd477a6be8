"""A distilled student's inference time beside its teacher's.

    python -m agents.lab.teacher_timing DIR [--reference teacher|mbc|annc|nmpc] [--steps N] [--repeats R]

The student (an agent directory, with the wrappers it acts through) and the reference policy
(an expert of :data:`agents.training.imitation.EXPERTS`, or ``teacher``: the expert that
labelled it, with its settings) run on the same scenario, one env, in interleaved repeats; the
result is min/median/max per step of each and of their ratio per repeat.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from agents.evaluation.evaluate import make_eval_venv
from agents.format import BASE_DIR, read_meta
from agents.policies import load_agent
from agents.training.imitation import EXPERTS, make_expert
from usv_gym.cli import run_cli

__all__ = ["reference_factory", "taught_meta", "bench", "main", "cli"]


def reference_factory(meta: dict[str, Any], reference: str) -> Callable[[Any], Any]:
    """The per-env factory of the policy a student is timed beside: an expert of :data:`EXPERTS`
    with its default settings, or ``"teacher"``: the expert that labelled this student, with the
    settings it was trained under (``expert`` and ``expert_params`` of its ``meta.json``)."""
    if reference == "teacher":
        name, params = meta.get("expert"), meta.get("expert_params")
        if name not in EXPERTS:
            raise ValueError(f"reference 'teacher' needs an agent trained by imitation (meta.json field 'expert' "
                             f"one of {sorted(EXPERTS)}), got expert = {name!r}")  # fmt: skip
        return make_expert(name, params)
    if reference not in EXPERTS:
        raise ValueError(f"reference = {reference!r} is invalid: expected 'teacher' or one of {sorted(EXPERTS)}")
    return EXPERTS[reference]


def taught_meta(agent_dir: str | Path) -> dict[str, Any]:
    """The ``meta.json`` of the agent in ``agent_dir`` that was taught: its own, or for a residual
    around a trained agent its base's (whose teacher :func:`reference_factory` then names)."""
    meta = read_meta(agent_dir)
    return read_meta(Path(agent_dir) / BASE_DIR) if meta.get("controller") == "agent" else meta


def _timed_parts(env) -> list[Any]:
    """The wrappers of ``env`` whose own work is part of the policy's inference (their
    ``spent_s``): the appended observations (:mod:`agents.envs.appended`) and a residual's base
    controller, which run inside the env step."""
    parts = []
    while env is not None:
        if hasattr(env, "spent_s"):
            parts.append(env)
        env = getattr(env, "venv", None)
    return parts


def bench(
    agent_dir: str | Path, *, scenario: str | None = None, steps: int = 2000, repeats: int = 5, reference: str = "mbc"
) -> dict:
    """Inference time per control step of the student beside ``reference``'s ``predict`` (see
    :func:`reference_factory`; an MPC's time includes its solves) on the same scenario, one env,
    interleaved repeats: min/median/max of each and of their ratio per repeat.  A student that
    reads the NMPC's load estimate or the reference ahead is timed with those wrappers' work; a
    residual around a trained agent with its base's steps, beside the teacher of that base."""
    th.set_num_threads(1)
    meta = read_meta(agent_dir)
    factory = reference_factory(taught_meta(agent_dir), reference)
    scen = scenario or meta["config"]["env_kwargs"]["scenario"]
    times: dict[str, list[float]] = {"student": [], reference: []}
    solves: list[float] = []
    for _ in range(repeats):
        for who in ("student", reference):
            base = make_eval_venv([scen])
            if who == "student":
                model, env = load_agent(agent_dir, base)
                carried: list[Any] = [None]  # a held student's schedule (agents.envs.held.HeldPolicy)

                def act(o, s, model=model, carried=carried):
                    a, carried[0] = model.predict(o, state=carried[0], episode_start=s, deterministic=True)
                    return a
            else:
                env = base
                ctrl = factory(base)
                ref_ctrl = ctrl

                def act(o, s, ctrl=ctrl):
                    return ctrl.predict(o, episode_start=s)[0]

            extras = _timed_parts(env)
            obs = env.reset()
            start = np.ones(1, bool)
            spent = 0.0
            for _ in range(steps):
                t = time.perf_counter()
                a = act(obs, start)
                spent += time.perf_counter() - t
                before = sum(w.spent_s for w in extras)
                obs, _, d, _ = env.step(a)
                spent += sum(w.spent_s for w in extras) - before
                start = d
            times[who].append(spent / steps)
            if who != "student" and hasattr(ref_ctrl, "take_solve_times"):
                solves.extend(ref_ctrl.take_solve_times())
            env.close()
    ratio = [s / m for s, m in zip(times["student"], times[reference])]
    stat = {k: {"min": min(v), "median": float(np.median(v)), "max": max(v)} for k, v in times.items()}
    ratios = {"min": min(ratio), "median": float(np.median(ratio)), "max": max(ratio)}
    res = {"scenario": scen, "steps": steps, "repeats": repeats, "per_step_s": stat,
           f"ratio_student_over_{reference}": ratios}  # fmt: skip
    if solves:  # an MPC reference: its solves alone (one per MPC period), beside the per-step figures
        t = np.asarray(solves)
        res[f"{reference}_solve_s"] = {"n": int(t.size), "min": float(t.min()), "median": float(np.median(t)),
                                       "p95": float(np.percentile(t, 95)), "max": float(t.max())}  # fmt: skip
    return res


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m agents.lab.teacher_timing", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("bench", help="inference time per step of a cloned student beside its expert's predict")
    b.add_argument("agent", type=Path)
    b.add_argument("--scenario")
    b.add_argument("--steps", type=int, default=2000)
    b.add_argument("--repeats", type=int, default=5)
    b.add_argument(
        "--reference",
        default="mbc",
        choices=["teacher", *sorted(EXPERTS)],
        help="the policy timed beside it; teacher: the expert that labelled it, with its settings",
    )
    args = p.parse_args(argv)
    if args.steps < 1 or args.repeats < 1:
        raise SystemExit("--steps and --repeats must be >= 1")
    res = bench(args.agent, scenario=args.scenario, steps=args.steps, repeats=args.repeats, reference=args.reference)
    print(json.dumps(res, indent=2))
    return 0


def cli() -> int:
    """The console entry point: user errors as one line and exit status 2 (``--debug``: traceback)."""
    return run_cli(main, prog="python -m agents.lab.teacher_timing")


if __name__ == "__main__":
    sys.exit(cli())

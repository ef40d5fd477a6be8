"""First-use compilation benchmark: ``python -m benchmarks.first_use [--repeats R] [--compare DIR]``.

What a user pays the first time after an install or an edit, when numba compiles the kernels a
process uses: each case runs in a fresh Python process with an empty kernel cache of its own
(``NUMBA_CACHE_DIR`` set to a new temporary directory), and reports the **CPU seconds** of each
phase (``time.process_time``, which a busy machine inflates far less than wall time):

* ``env``: ``import usv_gym``, ``gym.make("UnderactuatedUSV-v0")``, ``reset``, the first ``step``,
  then MBC built on it and its first ``predict`` and ``step``;
* ``reproduction``: :func:`baselines.reproduce.reproduce` (MBC and ANNC on ``paper`` for the
  paper's 80 s, its figures included), the path of ``usv-reproduce``;
* ``env, warm cache``: the ``env`` case again in a new process with the cache the first one filled
  (what every later process pays).

``--compare DIR`` runs the same cases on another checkout of the project (put first on
``PYTHONPATH``), interleaved with this one round by round, and reports this checkout's CPU over
the other's within each round; ``--json PATH`` writes every figure.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]

#: The child programs; each prints one JSON line of ``{phase: CPU seconds}``.
ENV_CHILD = r"""
import json, time
cpu = time.process_time
out = {}
t = cpu(); import gymnasium as gym; import usv_gym; out["import"] = cpu() - t
out["source"] = usv_gym.__file__
t = cpu(); env = gym.make("UnderactuatedUSV-v0"); out["make"] = cpu() - t
t = cpu(); obs, _ = env.reset(seed=0); out["reset"] = cpu() - t
t = cpu(); obs, *_ = env.step(env.action_space.sample()); out["step"] = cpu() - t
t = cpu()
from baselines.mbc import MBC
ctrl = MBC(env.unwrapped)
act, _ = ctrl.predict(obs, deterministic=True)
env.step(act)
out["mbc"] = cpu() - t
print(json.dumps(out))
"""

REPRO_CHILD = r"""
import json, sys, tempfile, time
from pathlib import Path
cpu = time.process_time
out = {}
t = cpu(); from baselines.reproduce import reproduce; out["import"] = cpu() - t
import usv_gym; out["source"] = usv_gym.__file__
t = cpu()
with tempfile.TemporaryDirectory() as d:
    res = reproduce(Path(d), progress=False)
out["reproduce"] = cpu() - t
print(json.dumps(out))
"""

CASES = {"env": ENV_CHILD, "reproduction": REPRO_CHILD}


def run_child(program: str, src: Path, cache: str) -> dict[str, float]:
    """One child process on checkout ``src`` with kernel cache ``cache``; its phases' CPU seconds
    (and ``total``)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=os.pathsep.join(
        [str(src), *filter(None, [os.environ.get("PYTHONPATH")])]))  # fmt: skip
    # cwd=src too: ``python -c`` puts the working directory first on sys.path, ahead of PYTHONPATH.
    r = subprocess.run([sys.executable, "-c", program], env=env, cwd=src, capture_output=True, text=True,
                       check=False)  # fmt: skip
    if r.returncode != 0:
        raise SystemExit(f"the {src} child failed:\n{r.stderr[-3000:]}")
    phases = json.loads(r.stdout.strip().splitlines()[-1])
    if not Path(phases.pop("source")).is_relative_to(src):
        raise SystemExit(f"the child meant for {src} imported usv_gym from elsewhere")
    phases["total"] = sum(phases.values())
    return phases


def one_round(src: Path) -> dict[str, dict[str, float]]:
    res = {}
    with tempfile.TemporaryDirectory(prefix="usv-first-use-") as cache:
        res["env"] = run_child(ENV_CHILD, src, cache)
        res["env, warm cache"] = run_child(ENV_CHILD, src, cache)
    with tempfile.TemporaryDirectory(prefix="usv-first-use-") as cache:
        res["reproduction"] = run_child(REPRO_CHILD, src, cache)
    return res


def _mmm(xs: list[float]) -> str:
    return f"{min(xs):.1f} / {statistics.median(xs):.1f} / {max(xs):.1f}"


def report(rounds: dict[str, list[dict]]) -> str:
    """A Markdown table: per checkout, case and phase, min / median / max CPU seconds over the
    rounds, and (with two checkouts) the first's over the second's within each round."""
    names = list(rounds)
    lines = ["| checkout | case | phase | CPU s min / median / max |"
             + (" × other checkout, same round |" if len(names) == 2 else ""),
             "|---|---|---|---|" + ("---|" if len(names) == 2 else "")]  # fmt: skip
    first = rounds[names[0]]
    for name in names:
        for case, phases in first[0].items():
            for phase in phases:
                xs = [r[case][phase] for r in rounds[name]]
                row = f"| {name} | {case} | {phase} | {_mmm(xs)} |"
                if len(names) == 2:
                    if name == names[0]:
                        q = [a[case][phase] / max(b[case][phase], 1e-9)
                             for a, b in zip(rounds[names[0]], rounds[names[1]], strict=True)]  # fmt: skip
                        row += f" {statistics.median(q):.2f} ({min(q):.2f}-{max(q):.2f}) |"
                    else:
                        row += " |"
                lines.append(row)
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.first_use", description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=1, help="rounds (each compiles everything twice: 2-3 min of CPU)")
    ap.add_argument("--compare", type=Path, default=None, help="another checkout to run side by side")
    ap.add_argument("--json", type=Path, default=None, help="write every figure here")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error(f"--repeats must be at least 1, got {args.repeats}")
    srcs = {"this": HERE}
    if args.compare is not None:
        if not (args.compare / "usv_gym" / "__init__.py").is_file():
            ap.error(f"--compare {args.compare}: not a checkout of usv-gym (no usv_gym/__init__.py)")
        srcs[str(args.compare)] = args.compare.resolve()
    rounds: dict[str, list[dict]] = {k: [] for k in srcs}
    for i in range(args.repeats):
        for name, src in srcs.items():
            print(f"round {i + 1}/{args.repeats}: {name} ...", file=sys.stderr, flush=True)
            rounds[name].append(one_round(src))
    print(report(rounds))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({k: v for k, v in rounds.items()}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

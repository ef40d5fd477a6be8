"""Throughput benchmark: ``python -m usv_gym.bench [--quick] [--json PATH]``.

Measured side by side in one process, each figure as min/median/max over repeats:

* ``Pendulum-v1`` through ``gym.make`` (the reference for a cheap Gymnasium env);
* ``UnderactuatedUSV-v0`` through ``gym.make``, bare and with MBC in the loop;
* the native vector env at ``N = 1, 16, 256, 4096``, bare and with MBC;
* the paper reproduction (80 s, both controllers) wall time per controller, after warm-up;
* the machine's limit: the compiled plant-only kernel integrating one control period (RK4
  substeps, disturbance in every stage) for ``N`` vehicles.

Controllers are named by entry point (``"baselines.mbc:MBC"``), as Gymnasium names envs, so
``usv_gym`` has no import-time dependency on ``baselines``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np

import usv_gym
from usv_gym.disturbances import DisturbanceState, fill_state
from usv_gym.dynamics import plant_kernel
from usv_gym.scenarios import get_scenario

MBC_ENTRY = "baselines.mbc:MBC"
ANNC_ENTRY = "baselines.annc:ANNC"
ROLLOUT_ENTRY = "baselines.rollout:rollout"


def load(entry: str):
    module, _, attr = entry.partition(":")
    return getattr(importlib.import_module(module), attr)


def _stats(values: list[float]) -> dict[str, float]:
    return {"min": min(values), "median": statistics.median(values), "max": max(values)}


def repeat(fn: Callable[[], float], repeats: int) -> dict[str, float]:
    """Run ``fn`` (returning a rate) ``repeats`` times after one warm-up call."""
    fn()
    return _stats([fn() for _ in range(repeats)])


def single_env_rate(make: Callable[[], gym.Env], steps: int, policy_entry: str | None = None) -> Callable[[], float]:
    env = make()
    policy = load(policy_entry)(env) if policy_entry else None
    obs, _ = env.reset(seed=0)
    zero = np.zeros(env.action_space.shape, dtype=np.float32)

    def run() -> float:
        nonlocal obs
        t0 = time.perf_counter()
        for _ in range(steps):
            a = policy.predict(obs)[0] if policy is not None else zero
            obs, _, term, trunc, _ = env.step(a)
            if term or trunc:
                obs, _ = env.reset()
        return steps / (time.perf_counter() - t0)

    return run


def vector_env_rate(n: int, steps: int, policy_entry: str | None = None) -> Callable[[], float]:
    venv = gym.make_vec(usv_gym.ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                        terminate_on_violation=False)  # fmt: skip
    policy = load(policy_entry)(venv) if policy_entry else None
    obs, _ = venv.reset(seed=0)
    zero = np.zeros((n, 2), dtype=np.float32)

    def run() -> float:
        nonlocal obs
        t0 = time.perf_counter()
        for _ in range(steps):
            a = policy.predict(obs)[0] if policy is not None else zero
            obs, *_ = venv.step(a)
        return n * steps / (time.perf_counter() - t0)

    return run


def plant_rate(n: int, steps: int) -> Callable[[], float]:
    scen = get_scenario("paper")
    dist = DisturbanceState.zeros(n)
    rng = np.random.default_rng(0)
    for i in range(n):
        fill_state(scen.disturbance, dist, i, rng, scen.vessel, scen.dt)
    P = np.tile(scen.vessel.packed(), (n, 1))
    eta = np.tile(np.asarray(scen.eta0), (n, 1))
    nu = np.tile(np.asarray(scen.nu0), (n, 1))
    tau = np.full((n, 2), 50.0)
    t0 = np.zeros(n)

    def run() -> float:
        start = time.perf_counter()
        for k in range(steps):
            t0[:] = k * scen.dt
            plant_kernel(eta, nu, tau, t0, scen.dt, scen.substeps, P, dist.G, dist.c, dist.amp, dist.omega,
                         dist.phase, dist.gm_T, dist.gm_b, dist.gm_w)  # fmt: skip
        return n * steps / (time.perf_counter() - start)

    return run


def reproduction_time(entry: str) -> Callable[[], float]:
    rollout, cls = load(ROLLOUT_ENTRY), load(entry)

    def run() -> float:
        return rollout(cls, "paper", seed=0).wall_time

    return run


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m usv_gym.bench", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a smoke run: tiny step counts, one repeat, N <= 16")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    args = ap.parse_args(argv)
    quick = args.quick
    R = 1 if quick else args.repeats
    steps = 200 if quick else 20000
    sizes = (1, 16) if quick else (1, 16, 256, 4096)
    res: dict[str, dict] = {}
    t_compile = time.perf_counter()
    single_env_rate(lambda: gym.make(usv_gym.ENV_ID), 2, MBC_ENTRY)()  # compile (or load the cache)
    compile_s = time.perf_counter() - t_compile
    print(f"compile/cache load of the kernels: {compile_s:.2f} s (kept out of every timing below)", flush=True)

    def record(name: str, fn: Callable[[], float], unit: str) -> None:
        res[name] = {**repeat(fn, R), "unit": unit}
        r = res[name]
        print(f"{name:34s} {r['min']:>12.4g} {r['median']:>12.4g} {r['max']:>12.4g}  {unit}", flush=True)

    print(f"{'':34s} {'min':>12s} {'median':>12s} {'max':>12s}")
    record("Pendulum-v1 gym.make", single_env_rate(lambda: gym.make("Pendulum-v1"), steps), "steps/s")
    mk = lambda: gym.make(usv_gym.ENV_ID, terminate_on_violation=False)  # noqa: E731
    record("USV gym.make bare", single_env_rate(mk, steps), "steps/s")
    record("USV gym.make + MBC", single_env_rate(mk, steps, MBC_ENTRY), "steps/s")
    record("USV gym.make + ANNC", single_env_rate(mk, steps, ANNC_ENTRY), "steps/s")
    for n in sizes:
        vs = max(20, steps // max(1, n // 4)) if not quick else 50
        record(f"vector N={n} bare", vector_env_rate(n, vs), "vehicle-steps/s")
        record(f"vector N={n} + MBC", vector_env_rate(n, vs, MBC_ENTRY), "vehicle-steps/s")
        record(f"plant kernel N={n}", plant_rate(n, vs), "vehicle-steps/s")
    if not quick:
        record("paper reproduction MBC", reproduction_time(MBC_ENTRY), "s (80 s episode)")
        record("paper reproduction ANNC", reproduction_time(ANNC_ENTRY), "s (80 s episode)")
    pend = res["Pendulum-v1 gym.make"]["median"]
    nmax = sizes[-1]
    plant = res[f"plant kernel N={nmax}"]["median"]
    ratios = {
        "bare / Pendulum": res["USV gym.make bare"]["median"] / pend,
        "MBC / Pendulum": res["USV gym.make + MBC"]["median"] / pend,
        f"vector N={nmax} bare / plant kernel": res[f"vector N={nmax} bare"]["median"] / plant,
        f"vector N={nmax} MBC / plant kernel": res[f"vector N={nmax} + MBC"]["median"] / plant,
    }
    print("\nratios (medians, same run):")
    for k, v in ratios.items():
        print(f"  {k:40s} {v:8.3f}")
    out = {
        "results": res, "ratios": ratios, "compile_s": compile_s, "repeats": R, "quick": quick,
        "python": platform.python_version(), "machine": platform.machine(), "numpy": np.__version__,
    }  # fmt: skip
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2))
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

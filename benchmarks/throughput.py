"""Throughput benchmark: ``python -m benchmarks.throughput [--quick] [--repeats R] [--json PATH]``.

Measured side by side in one process; every case runs once per round, rounds interleave the
cases (so a busy spell of a shared machine hits all of them alike), and every ratio is taken
within a round, then reported as min/median/max over the rounds:

* the machine's reference, :func:`limit_kernel`: the paper's plant (eq. (1), RK4 substeps, the
  load of §5 in every stage) written as lean as it can be, one vehicle in registers, for ``N``
  vehicles; and ``Pendulum-v1`` through ``gym.make`` (a cheap Gymnasium env);
* the engine's compiled plant alone (``usv_gym.dynamics.plant_kernel``);
* ``UnderactuatedUSV-v0`` through ``gym.make``, bare and with MBC / ANNC in the loop
  (``predict`` then ``step``);
* the native vector env at ``N = 1, 16, 256, 4096``: bare, with MBC through ``predict`` then
  ``step``, and with MBC / ANNC fused into the compiled step (``baselines.closed_loop``);
* the evaluation of ``agents.evaluation.evaluate`` (MBC, 16 episodes of 80 s as one batch), fused and on a
  ``DummyVecEnv``, in episodes per second;
* the paper reproduction (80 s, both controllers) wall time per controller, after warm-up;
* optionally residual PPO's share of time in the environment, and memory over a long rollout.

Each rate is reported against the limit kernel at the same ``N`` (1 for the single env) and
against Pendulum-v1, the targets are checked, and the whole run's wall time is printed.
Controllers are named by entry point (``"baselines.mbc:MBC"``), as Gymnasium names envs, so
``usv_gym`` has no import-time dependency on ``baselines``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numba
import numpy as np

import usv_gym
from usv_gym.cli import run_cli
from usv_gym.disturbances import DisturbanceState, disturbance_kinds, fill_state
from usv_gym.dynamics import plant_kernel, vessel_rates
from usv_gym.scenarios import get_scenario

MBC_ENTRY = "baselines.mbc:MBC"
ANNC_ENTRY = "baselines.annc:ANNC"
ROLLOUT_ENTRY = "baselines.rollout:rollout"
CLOSED_LOOP_ENTRY = "baselines.closed_loop:ClosedLoop"
EVALUATE_ENTRY = "agents.evaluation.evaluate:evaluate"
BASELINE_SPEC_ENTRY = "agents.evaluation.evaluate:baseline_policy"


def load(entry: str):
    module, _, attr = entry.partition(":")
    return getattr(importlib.import_module(module), attr)


def _stats(values: list[float]) -> dict[str, float]:
    return {"min": min(values), "median": statistics.median(values), "max": max(values)}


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


@numba.njit(cache=True)
def limit_kernel(eta, nu, tau, t0, h, substeps, P, scale):
    """The machine's reference: the paper's plant as lean as it can be written, in place.

    RK4 of eq. (1) (the engine's own :func:`usv_gym.dynamics.vessel_rates`, so the model is the
    same code) under the load of §5 written out by hand, ``τ_w = (scale/2) M [1.5 + sin t,
    1.5 + cos t, 1.5 + sin t]`` with ``M`` from the packed row; one vehicle's state and stages
    in registers, nothing general: no disturbance kinds, no fault checks, no report.  It is
    tested equal to the engine's plant.
    """
    dt = h / substeps
    for i in range(eta.shape[0]):
        Pi = P[i]
        g11 = 0.5 * scale * Pi[0]
        g22 = 0.5 * scale * Pi[1]
        g23 = 0.5 * scale * Pi[2]
        g33 = 0.5 * scale * Pi[3]
        tu = tau[i, 0]
        tr = tau[i, 1]
        x0, x1, x2, x3, x4, x5 = eta[i, 0], eta[i, 1], eta[i, 2], nu[i, 0], nu[i, 1], nu[i, 2]
        for step in range(substeps):
            t = t0[i] + step * dt
            sa, ca = math.sin(t), math.cos(t)
            sb, cb = math.sin(t + 0.5 * dt), math.cos(t + 0.5 * dt)
            sc, cc = math.sin(t + dt), math.cos(t + dt)
            a = vessel_rates(x2, x3, x4, x5, tu, tr, g11 * (1.5 + sa), g22 * (1.5 + ca) + g23 * (1.5 + sa),
                             g23 * (1.5 + ca) + g33 * (1.5 + sa), Pi)  # fmt: skip
            wb0, wb1, wb2 = g11 * (1.5 + sb), g22 * (1.5 + cb) + g23 * (1.5 + sb), g23 * (1.5 + cb) + g33 * (1.5 + sb)
            hd = 0.5 * dt
            b = vessel_rates(x2 + hd * a[2], x3 + hd * a[3], x4 + hd * a[4], x5 + hd * a[5], tu, tr, wb0, wb1, wb2, Pi)
            c = vessel_rates(x2 + hd * b[2], x3 + hd * b[3], x4 + hd * b[4], x5 + hd * b[5], tu, tr, wb0, wb1, wb2, Pi)
            d = vessel_rates(x2 + dt * c[2], x3 + dt * c[3], x4 + dt * c[4], x5 + dt * c[5], tu, tr, g11 * (1.5 + sc),
                             g22 * (1.5 + cc) + g23 * (1.5 + sc), g23 * (1.5 + cc) + g33 * (1.5 + sc), Pi)  # fmt: skip
            g = dt / 6.0
            x0 += g * (a[0] + 2.0 * b[0] + 2.0 * c[0] + d[0])
            x1 += g * (a[1] + 2.0 * b[1] + 2.0 * c[1] + d[1])
            x2 += g * (a[2] + 2.0 * b[2] + 2.0 * c[2] + d[2])
            x3 += g * (a[3] + 2.0 * b[3] + 2.0 * c[3] + d[3])
            x4 += g * (a[4] + 2.0 * b[4] + 2.0 * c[4] + d[4])
            x5 += g * (a[5] + 2.0 * b[5] + 2.0 * c[5] + d[5])
        eta[i, 0], eta[i, 1], eta[i, 2] = x0, x1, x2
        nu[i, 0], nu[i, 1], nu[i, 2] = x3, x4, x5


def _plant_setup(n: int):
    scen = get_scenario("paper")
    dist = DisturbanceState.zeros(n)
    rng = np.random.default_rng(0)
    for i in range(n):
        fill_state(scen.disturbance, dist, i, rng, scen.vessel, scen.dt)
    P = np.tile(scen.vessel.packed(), (n, 1))
    eta = np.tile(np.asarray(scen.eta0), (n, 1))
    nu = np.tile(np.asarray(scen.nu0), (n, 1))
    tau = np.full((n, 2), 50.0)
    return scen, dist, P, eta, nu, tau


def fused_vector_rate(n: int, steps: int, policy_entry: str) -> Callable[[], float]:
    """The native vector env with the controller fused into its compiled step
    (``baselines.closed_loop.ClosedLoop``)."""
    venv = gym.make_vec(usv_gym.ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                        terminate_on_violation=False)  # fmt: skip
    loop = load(CLOSED_LOOP_ENTRY)(venv, load(policy_entry))
    loop.reset(seed=0)

    def run() -> float:
        t0 = time.perf_counter()
        for _ in range(steps):
            loop.step()
        return n * steps / (time.perf_counter() - t0)

    return run


def evaluation_rate(controller: str, episodes: int, max_steps: int | None, *, fused: bool) -> Callable[[], float]:
    """Episodes per second of ``agents.evaluation.evaluate.evaluate`` (a baseline on the paper scenario,
    ``episodes`` seeds as one batch, the full 80 s unless ``max_steps``)."""
    evaluate, spec = load(EVALUATE_ENTRY), load(BASELINE_SPEC_ENTRY)(controller)

    def run() -> float:
        t0 = time.perf_counter()
        evaluate(spec, "paper", range(episodes), max_steps=max_steps, fused=fused)
        return episodes / (time.perf_counter() - t0)

    return run


def plant_rate(n: int, steps: int) -> Callable[[], float]:
    """The engine's compiled plant alone (its disturbance kinds read from the arrays)."""
    scen, dist, P, eta, nu, tau = _plant_setup(n)
    dk, slots = disturbance_kinds(dist)
    t0 = np.zeros(n)

    def run() -> float:
        start = time.perf_counter()
        for k in range(steps):
            t0[:] = k * scen.dt
            plant_kernel(eta, nu, tau, t0, scen.dt, scen.substeps, P, dk, slots, dist.G, dist.c, dist.amp,
                         dist.omega, dist.phase, dist.gm_T, dist.gm_b, dist.gm_w)  # fmt: skip
        return n * steps / (time.perf_counter() - start)

    return run


def limit_rate(n: int, steps: int) -> Callable[[], float]:
    """:func:`limit_kernel` on the same vehicles as :func:`plant_rate`."""
    scen, _, P, eta, nu, tau = _plant_setup(n)
    t0 = np.zeros(n)
    scale = scen.disturbance.scale

    def run() -> float:
        start = time.perf_counter()
        for k in range(steps):
            t0[:] = k * scen.dt
            limit_kernel(eta, nu, tau, t0, scen.dt, scen.substeps, P, scale)
        return n * steps / (time.perf_counter() - start)

    return run


def reproduction_time(entry: str) -> Callable[[], float]:
    rollout, cls = load(ROLLOUT_ENTRY), load(entry)

    def run() -> float:
        return rollout(cls, "paper", seed=0).wall_time

    return run


def memory_check(steps: int, policy_entry: str | None = MBC_ENTRY) -> dict[str, float]:
    """Python-heap growth (tracemalloc) and peak RSS over a long single-env rollout."""
    import resource
    import tracemalloc

    env = gym.make(usv_gym.ENV_ID, terminate_on_violation=False)
    policy = load(policy_entry)(env) if policy_entry else None
    obs, _ = env.reset(seed=0)
    zero = np.zeros(2, dtype=np.float32)

    counts = {"episodes": 0, "faults": 0, "non_finite": 0}

    def run(n: int) -> None:
        nonlocal obs
        for _ in range(n):
            a = policy.predict(obs)[0] if policy is not None else zero
            obs, reward, term, trunc, info = env.step(a)
            if not (np.isfinite(obs).all() and np.isfinite(reward)):
                counts["non_finite"] += 1
            if info["fault"] is not None:
                counts["faults"] += 1
            if term or trunc:
                counts["episodes"] += 1
                obs, _ = env.reset()

    run(10_000)  # warm up
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    tracemalloc.start()
    base, _ = tracemalloc.get_traced_memory()
    run(steps)
    now, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {"steps": steps, "heap_growth_bytes": now - base, "heap_peak_bytes": peak - base,
            "max_rss_growth_kib": rss1 - rss0, **counts}  # fmt: skip


RESIDUAL_ENTRY = "agents.envs.residual:ResidualVecEnv"


def ppo_env_share(n_envs: int, timesteps: int) -> dict[str, float]:
    """Residual PPO (on MBC) trained on the native vector env through the SB3 adapter: the share
    of the wall time spent inside the environment (vector env + MBC + residual composition)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecEnvWrapper

    torch.set_num_threads(1)

    class Timed(VecEnvWrapper):
        def __init__(self, venv):
            super().__init__(venv)
            self.spent = 0.0

        def reset(self):
            t0 = time.perf_counter()
            out = self.venv.reset()
            self.spent += time.perf_counter() - t0
            return out

        def step_async(self, actions):
            t0 = time.perf_counter()
            self.venv.step_async(actions)
            self.spent += time.perf_counter() - t0

        def step_wait(self):
            t0 = time.perf_counter()
            out = self.venv.step_wait()
            self.spent += time.perf_counter() - t0
            return out

    venv = usv_gym.make_sb3_vec(n_envs, seed=0, terminate_on_violation=False)
    env = Timed(load(RESIDUAL_ENTRY)(venv, "mbc"))
    model = PPO("MlpPolicy", env, n_steps=256, batch_size=256, n_epochs=10, seed=0, verbose=0)
    t0 = time.perf_counter()
    model.learn(timesteps)
    total = time.perf_counter() - t0
    return {"n_envs": n_envs, "timesteps": timesteps, "wall_s": total, "env_s": env.spent,
            "env_share": env.spent / total}  # fmt: skip


#: The targets, as (case, reference, minimum ratio) within a round; the PPO share is separate.
TARGETS = (
    ("plant kernel N=4096", "limit kernel N=4096", 0.5),
    ("vector N=4096 bare", "limit kernel N=4096", 0.4),
    ("vector N=4096 + MBC fused", "limit kernel N=4096", 0.2),
    ("USV gym.make bare", "Pendulum-v1 gym.make", 1.0),
    ("USV gym.make + MBC", "Pendulum-v1 gym.make", 0.6),
)
PPO_SHARE_TARGET = 0.10
RATE_UNITS = ("steps/s", "vehicle-steps/s")


def _n_of(name: str) -> int:
    """The number of vehicles a case steps (1 for the single envs)."""
    return int(name.split("N=")[1].split()[0]) if "N=" in name else 1


def main(argv: list[str] | None = None) -> int:
    wall0 = time.perf_counter()
    ap = argparse.ArgumentParser(prog="python -m benchmarks.throughput", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a smoke run: tiny step counts, one repeat, N <= 16")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    ap.add_argument("--only", nargs="+", default=None, metavar="TEXT",
                    help="only the cases whose name contains one of these (with the references they are "
                    "measured against), e.g. --only fused")  # fmt: skip
    ap.add_argument(
        "--memory",
        type=int,
        default=0,
        metavar="STEPS",
        help="also check memory over a rollout of STEPS single-env steps with MBC (e.g. 1000000)",
    )
    ap.add_argument(
        "--ppo-share",
        type=int,
        default=0,
        metavar="STEPS",
        help="also train residual PPO for STEPS on 16 native envs and report the env's share of the time",
    )
    ap.add_argument("--soak", type=int, default=0, metavar="STEPS",
                    help="instead: a soak run of STEPS vector steps (NaNs, faults, memory growth)")  # fmt: skip
    ap.add_argument("--soak-envs", type=int, default=64, metavar="N", help="envs in the soak run")
    ap.add_argument("--soak-policy", choices=("random", "mbc"), default="random",
                    help="the soak's actions: random beyond the box, or MBC in the fused loop")  # fmt: skip
    args = ap.parse_args(argv)
    if args.soak:
        from benchmarks.soak import report, soak

        result = soak(args.soak, num_envs=args.soak_envs, policy=args.soak_policy)
        print(report(result))
        if args.json:
            args.json.write_text(json.dumps({"soak": result}, indent=1) + "\n")
        bad = (
            "non_finite_obs",
            "non_finite_reward",
            "non_finite_info",
            "bad_actions_accepted",
            "state_changed_by_refusal",
        )
        return 1 if any(result[k] for k in bad) else 0
    quick = args.quick
    R = 1 if quick else args.repeats
    steps = 200 if quick else 20000
    sizes = (1, 16) if quick else (1, 16, 256, 4096)
    t_compile = time.perf_counter()
    single_env_rate(lambda: gym.make(usv_gym.ENV_ID), 2, MBC_ENTRY)()  # compile (or load the cache)
    fused_vector_rate(2, 2, MBC_ENTRY)()
    compile_s = time.perf_counter() - t_compile
    print(f"compile/cache load of the kernels: {compile_s:.2f} s (kept out of every timing below)", flush=True)

    mk = lambda: gym.make(usv_gym.ENV_ID, terminate_on_violation=False)  # noqa: E731
    cases: dict[str, tuple[Callable[[], float], str]] = {
        "Pendulum-v1 gym.make": (single_env_rate(lambda: gym.make("Pendulum-v1"), steps), "steps/s"),
        "USV gym.make bare": (single_env_rate(mk, steps), "steps/s"),
        "USV gym.make + MBC": (single_env_rate(mk, steps, MBC_ENTRY), "steps/s"),
        "USV gym.make + ANNC": (single_env_rate(mk, steps, ANNC_ENTRY), "steps/s"),
    }
    for n in sizes:
        vs = max(20, steps // max(1, n // 4)) if not quick else 50
        cases[f"limit kernel N={n}"] = (limit_rate(n, vs), "vehicle-steps/s")
        cases[f"plant kernel N={n}"] = (plant_rate(n, vs), "vehicle-steps/s")
        cases[f"vector N={n} bare"] = (vector_env_rate(n, vs), "vehicle-steps/s")
        cases[f"vector N={n} + MBC"] = (vector_env_rate(n, vs, MBC_ENTRY), "vehicle-steps/s")
        cases[f"vector N={n} + MBC fused"] = (fused_vector_rate(n, vs, MBC_ENTRY), "vehicle-steps/s")
        cases[f"vector N={n} + ANNC fused"] = (fused_vector_rate(n, vs, ANNC_ENTRY), "vehicle-steps/s")
    episodes, horizon = (2, 50) if quick else (16, None)
    cases["evaluation MBC, fused"] = (evaluation_rate("mbc", episodes, horizon, fused=True), "episodes/s")
    cases["evaluation MBC, DummyVecEnv"] = (evaluation_rate("mbc", episodes, horizon, fused=False), "episodes/s")
    if not quick:
        cases["paper reproduction MBC"] = (reproduction_time(MBC_ENTRY), "s (80 s episode)")
        cases["paper reproduction ANNC"] = (reproduction_time(ANNC_ENTRY), "s (80 s episode)")
    if args.only:
        keep = [n for n in cases if any(t in n for t in args.only)]
        refs = {"Pendulum-v1 gym.make", *(f"limit kernel N={_n_of(n)}" for n in keep)}
        cases = {n: c for n, c in cases.items() if n in keep or n in refs}
    # Rounds interleave every case, so a busy spell of the shared machine hits all of them alike;
    # each ratio is taken within a round, then summarised over rounds.
    for fn, _ in cases.values():
        fn()  # warm-up
    rounds: list[dict[str, float]] = []
    for r in range(R):
        rounds.append({name: fn() for name, (fn, _) in cases.items()})
        print(f"round {r + 1}/{R} done", flush=True)
    res = {name: {**_stats([rd[name] for rd in rounds]), "unit": unit} for name, (_, unit) in cases.items()}
    # Every rate against the limit kernel at the same N and against Pendulum-v1, within a round.
    ratios: dict[str, dict[str, float]] = {}
    for name, (_, unit) in cases.items():
        if unit not in RATE_UNITS:
            continue
        lim = f"limit kernel N={_n_of(name)}"
        if lim in cases and name != lim:
            ratios[f"{name} / {lim}"] = _stats([rd[name] / rd[lim] for rd in rounds])
        if name != "Pendulum-v1 gym.make":
            ratios[f"{name} / Pendulum-v1"] = _stats([rd[name] / rd["Pendulum-v1 gym.make"] for rd in rounds])
    print(f"\n{'':34s} {'min':>12s} {'median':>12s} {'max':>12s}")
    for name, r in res.items():
        print(f"{name:34s} {r['min']:>12.4g} {r['median']:>12.4g} {r['max']:>12.4g}  {r['unit']}")
    print("\nratios within a round (min / median / max over rounds):")
    for k, v in ratios.items():
        print(f"  {k:58s} {v['min']:8.3f} {v['median']:8.3f} {v['max']:8.3f}")
    targets = []
    for case, ref, want in TARGETS:
        key = f"{case} / {'Pendulum-v1' if ref.startswith('Pendulum') else ref}"
        if key in ratios:
            v = ratios[key]
            targets.append({"ratio": key, "target": want, **v, "met_median": v["median"] >= want,
                            "met_every_round": v["min"] >= want})  # fmt: skip
    memory = None
    if args.memory:
        memory = memory_check(args.memory)
        print(
            f"\nmemory over {args.memory} steps with MBC: Python heap growth {memory['heap_growth_bytes']} B, "
            f"peak {memory['heap_peak_bytes']} B, max RSS growth {memory['max_rss_growth_kib']} KiB; "
            f"{memory['episodes']} episodes, {memory['faults']} faults, {memory['non_finite']} non-finite steps"
        )
    share = None
    if args.ppo_share:
        share = ppo_env_share(16, args.ppo_share)
        print(
            f"\nresidual PPO on {share['n_envs']} native envs, {share['timesteps']} steps: "
            f"{share['wall_s']:.1f} s, of which the environment {share['env_s']:.1f} s "
            f"= {100 * share['env_share']:.1f} %"
        )
        targets.append({"ratio": "residual PPO env share", "target": PPO_SHARE_TARGET, "value": share["env_share"],
                        "met_median": share["env_share"] < PPO_SHARE_TARGET})  # fmt: skip
    if targets:
        print("\ntargets (ratio medians over rounds; 'every round' when the minimum meets it too):")
        for t in targets:
            if "median" in t:
                verdict = "met in every round" if t["met_every_round"] else ("met" if t["met_median"] else "MISSED")
                print(f"  {t['ratio']:58s} median {t['median']:.3f} (>= {t['target']}): {verdict}")
            else:
                verdict = "met" if t["met_median"] else "MISSED"
                print(f"  {t['ratio']:58s} {100 * t['value']:.1f} % (< {100 * t['target']:.0f} %): {verdict}")
    wall = time.perf_counter() - wall0
    print(f"\nwhole benchmark wall time: {wall:.1f} s")
    out = {
        "ppo_env_share": share, "targets": targets, "wall_s": wall,
        "memory": memory, "results": res, "ratios": ratios, "compile_s": compile_s, "repeats": R, "quick": quick,
        "python": platform.python_version(), "machine": platform.machine(), "numpy": np.__version__,
    }  # fmt: skip
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2))
        print(f"wrote {args.json}")
    return 0


def cli() -> int:
    """The console entry point: user errors as one line and exit status 2 (``--debug``: traceback)."""
    return run_cli(main, prog="python -m benchmarks.throughput")


if __name__ == "__main__":
    sys.exit(cli())

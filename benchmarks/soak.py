"""A soak run: a long rollout that counts what must never happen and what may.

``python -m benchmarks.throughput --soak STEPS [--soak-envs N]`` steps ``N`` native vector envs
(random scenario draws at every reset; half terminate on violations, so episodes end and
restart all the time, half never do and run to a 400-step time limit) with random actions
beyond the box (clipped), or with MBC in the loop (``--soak-policy mbc``: the fused closed loop of
:class:`baselines.closed_loop.ClosedLoop`, the controller's state carried across autoresets), and
every ``refuse_every`` steps
offers a bad action (NaN, a wrong shape, booleans) that must be refused with a ``ValueError``
and leave the state bit-equal.  Reported: vehicle-steps, episodes, terminations and
truncations, faults (``info["fault"]``), non-finite values in observations, rewards and infos
(must be 0), refused and wrongly accepted bad actions (must be 0), and memory growth (Python
heap through ``tracemalloc`` and the process's resident set) between the first and the last
tenth of the run.
"""

from __future__ import annotations

import time
import tracemalloc
from typing import Any

import numpy as np

__all__ = ["MUST_BE_ZERO", "soak", "report"]

#: Counts a sound run leaves at 0 (the soak's exit status is 1 otherwise).
MUST_BE_ZERO = ("non_finite_obs", "non_finite_reward", "non_finite_info", "bad_actions_accepted",
                "state_changed_by_refusal")  # fmt: skip


def _rss_kib() -> int:
    try:
        with open("/proc/self/statm") as fh:
            import os

            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") // 1024
    except (OSError, ValueError, IndexError):
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


_BAD_ACTIONS = (
    lambda n: np.full((n, 2), np.nan),
    lambda n: np.zeros((2, n)) if n != 2 else np.zeros((3, 2)),
    lambda n: np.ones((n, 2), dtype=bool),
    lambda n: np.where(np.arange(2 * n).reshape(n, 2) == 1, np.inf, 0.0),
)


POLICIES = ("random", "mbc")


def soak(
    steps: int, *, num_envs: int = 64, seed: int = 0, refuse_every: int = 97, policy: str = "random"
) -> dict[str, Any]:
    """Run ``steps`` vector steps of ``num_envs`` envs (see the module docstring); the counts.
    ``policy``: ``"random"`` (actions beyond the box) or ``"mbc"`` (MBC in the fused loop)."""
    from usv_gym.vector_env import UnderactuatedUSVVectorEnv

    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 10:
        raise ValueError(f"soak steps must be an int >= 10, got {steps!r}")
    if policy not in POLICIES:
        raise ValueError(f"soak policy must be one of {POLICIES}, got {policy!r}")
    half = max(num_envs // 2, 1)
    # One half terminates on violations (short episodes, constant resets), the other never does
    # and runs to a 400-step time limit (truncations, long episodes far outside the bounds).
    venvs = [
        UnderactuatedUSVVectorEnv(half, "paper", sampler=True, terminate_on_violation=True, max_episode_steps=4000),
        UnderactuatedUSVVectorEnv(half, "paper", sampler=True, terminate_on_violation=False, max_episode_steps=400),
    ]
    rng = np.random.default_rng(seed)
    loops: list[Any] = []
    if policy == "mbc":
        from baselines.closed_loop import ClosedLoop

        loops = [ClosedLoop(venv, "mbc") for venv in venvs]
        for j, loop in enumerate(loops):
            loop.reset(seed=seed + j * half)
    else:
        for j, venv in enumerate(venvs):
            venv.reset(seed=seed + j * half)
    counts = {"vehicle_steps": 0, "episodes_ended": 0, "terminated": 0, "truncated": 0, "faults": 0,
              "non_finite_obs": 0, "non_finite_reward": 0, "non_finite_info": 0, "bad_actions_refused": 0,
              "bad_actions_accepted": 0, "state_changed_by_refusal": 0}  # fmt: skip
    fault_kinds: dict[str, int] = {}
    mark = max(steps // 10, 1)
    tracemalloc.start()
    heap0 = rss0 = None
    t0 = time.perf_counter()
    for k in range(steps):
        if k == mark:  # after warm-up: the reference point for memory growth
            heap0, rss0 = tracemalloc.get_traced_memory()[0], _rss_kib()
        for j, venv in enumerate(venvs):
            if k % refuse_every == refuse_every - 1:
                before = (venv.engine.S.copy(), [r.bit_generator.state for r in venv.rngs])
                bad = _BAD_ACTIONS[(k // refuse_every) % len(_BAD_ACTIONS)](half)
                try:
                    venv.step(bad)
                    counts["bad_actions_accepted"] += 1
                except ValueError:
                    counts["bad_actions_refused"] += 1
                after = (venv.engine.S, [r.bit_generator.state for r in venv.rngs])
                if not (np.array_equal(before[0], after[0], equal_nan=True) and before[1] == after[1]):
                    counts["state_changed_by_refusal"] += 1
            if loops:
                obs, reward, term, trunc, info = loops[j].step()
            else:
                actions = rng.uniform(-1.5, 1.5, (half, 2))  # beyond the box: clipped
                obs, reward, term, trunc, info = venv.step(actions)
            counts["vehicle_steps"] += half
            counts["terminated"] += int(term.sum())
            counts["truncated"] += int(trunc.sum())
            counts["episodes_ended"] += int((term | trunc).sum())
            counts["non_finite_obs"] += int((~np.isfinite(obs)).any(axis=1).sum())
            counts["non_finite_reward"] += int((~np.isfinite(reward)).sum())
            for key in ("margin", "z", "error", "tau"):
                counts["non_finite_info"] += int((~np.isfinite(info[key])).any(axis=1).sum())
            for f in info["fault"]:
                if f is not None:
                    counts["faults"] += 1
                    fault_kinds[f] = fault_kinds.get(f, 0) + 1
    wall = time.perf_counter() - t0
    heap1, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss1 = _rss_kib()
    return {
        **counts,
        "steps": steps,
        "num_envs": 2 * half,
        "policy": policy,
        "fault_kinds": fault_kinds,
        "heap_growth_bytes": int(heap1 - (heap0 or 0)),
        "heap_peak_bytes": int(peak),
        "rss_growth_kib": int(rss1 - (rss0 or rss1)),
        "wall_time_s": wall,
    }


def report(result: dict[str, Any]) -> str:
    """The soak figures as lines, the ones that must be 0 marked."""
    lines = [f"soak ({result['policy']} actions): {result['steps']} steps x {result['num_envs']} envs = "
             f"{result['vehicle_steps']} vehicle-steps in {result['wall_time_s']:.1f} s"]  # fmt: skip
    for k in ("episodes_ended", "terminated", "truncated", "faults", "bad_actions_refused", *MUST_BE_ZERO):
        flag = "  (must be 0)" if k in MUST_BE_ZERO else ""
        lines.append(f"  {k}: {result[k]}{flag}")
    lines.append(f"  fault kinds: {result['fault_kinds'] or 'none'}")
    lines.append(
        f"  memory growth after warm-up: heap {result['heap_growth_bytes']} B, RSS {result['rss_growth_kib']} KiB"
    )
    return "\n".join(lines)

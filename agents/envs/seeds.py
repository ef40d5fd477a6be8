"""Disjoint seed ranges: training, validation and evaluation never share a seed.

A training run with seed ``S`` and ``n`` envs seeds its envs ``S, ..., S + n - 1`` (SB3's
``VecEnv.seed``); all of them must lie in :data:`TRAIN_SEEDS`.  The benchmark uses
``EVAL_SEEDS.start + k`` for episode ``k``.

>>> check_train_seed(0, 4)
>>> eval_seeds(2)
[1000000000, 1000000001]
"""

from __future__ import annotations

__all__ = ["TRAIN_SEEDS", "VALIDATION_SEEDS", "EVAL_SEEDS", "check_train_seed", "eval_seeds", "assert_disjoint"]

TRAIN_SEEDS = range(0, 1_000_000)
VALIDATION_SEEDS = range(500_000_000, 501_000_000)
EVAL_SEEDS = range(1_000_000_000, 1_001_000_000)


def assert_disjoint() -> None:
    """The three ranges do not overlap."""
    ranges = [TRAIN_SEEDS, VALIDATION_SEEDS, EVAL_SEEDS]
    for i, a in enumerate(ranges):
        for b in ranges[i + 1 :]:
            assert a.stop <= b.start or b.stop <= a.start, (a, b)


def check_train_seed(seed: int, n_envs: int = 1) -> None:
    """``ValueError`` unless the seeds ``seed .. seed + n_envs - 1`` are all training seeds."""
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ValueError(f"seed must be an int, got {seed!r}")
    if seed not in TRAIN_SEEDS or seed + n_envs - 1 not in TRAIN_SEEDS:
        raise ValueError(
            f"training seeds {seed}..{seed + n_envs - 1} must lie in [{TRAIN_SEEDS.start}, {TRAIN_SEEDS.stop}); "
            f"evaluation uses [{EVAL_SEEDS.start}, {EVAL_SEEDS.stop})"
        )


def eval_seeds(k: int) -> list[int]:
    """The first ``k`` evaluation seeds (disjoint from every training seed, asserted)."""
    assert_disjoint()
    if k < 1 or k > len(EVAL_SEEDS):
        raise ValueError(f"number of evaluation episodes must be in [1, {len(EVAL_SEEDS)}], got {k!r}")
    seeds = [EVAL_SEEDS.start + i for i in range(k)]
    assert not any(s in TRAIN_SEEDS for s in seeds)
    return seeds

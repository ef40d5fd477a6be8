"""Seeds are checked alike at every entry point: numpy integers are ints, and a bool, a negative
number, a float or a string raises ``ValueError`` naming the value, before anything changes."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import usv_gym
from usv_gym import ENV_ID


def _single(seed):
    return gym.make(ENV_ID, scenario="paper").reset(seed=seed)[0]


def _guarded(seed):
    return usv_gym.make("paper").reset(seed=seed)[0]


def _vector(seed):
    return gym.make_vec(ENV_ID, 2, vectorization_mode="vector_entry_point", scenario="paper").reset(seed=seed)[0][0]


def _sb3_init(seed):
    return usv_gym.make_sb3_vec(2, seed=seed, scenario="paper").reset()[0]


def _sb3_seed(seed):
    venv = usv_gym.make_sb3_vec(2, scenario="paper")
    venv.seed(seed)
    return venv.reset()[0]


ENTRIES = {"gym.make": _single, "usv_gym.make": _guarded, "make_vec": _vector, "sb3(seed=)": _sb3_init,
           "sb3.seed()": _sb3_seed}  # fmt: skip


@pytest.mark.parametrize("entry", ENTRIES)
@pytest.mark.parametrize("seed", [np.int64(7), np.uint8(7), np.int32(7)], ids=repr)
def test_numpy_integer_seeds_are_the_int(entry, seed):
    """reset(seed=np.int64(7)) is reset(seed=7), whichever entry point (the single env refused it)."""
    np.testing.assert_array_equal(ENTRIES[entry](seed), ENTRIES[entry](7))


@pytest.mark.parametrize("entry", ENTRIES)
@pytest.mark.parametrize(
    "seed, shown",
    [(True, "True (bool)"), (np.bool_(False), "np.False_ (bool)"), (-1, "-1 (int)"),
     (np.int64(-3), "np.int64(-3) (int64)"),
     (1.5, "1.5 (float)"), (7.0, "7.0 (float)"), (np.float64(2.0), "np.float64(2.0) (float64)"), ("7", "'7' (str)")],
    ids=repr,
)  # fmt: skip
def test_bad_seeds_are_a_value_error_naming_the_value(entry, seed, shown):
    """Bools, negatives, floats (even integral ones) and strings raise ValueError (never gymnasium's Error, which is
    not one) with the value and its type in the message."""
    with pytest.raises(ValueError, match="must be a non-negative int or None, got ") as info:
        ENTRIES[entry](seed)
    assert shown in str(info.value)


def test_a_refused_seed_leaves_the_env_as_it_was():
    """A refused reset(seed=...) changes neither the episode nor the random generator."""
    env = gym.make(ENV_ID, scenario="paper")
    env.reset(seed=3)
    state = env.unwrapped.np_random.bit_generator.state
    with pytest.raises(ValueError):
        env.reset(seed=True)
    assert env.unwrapped.np_random.bit_generator.state == state
    env.step(np.zeros(2, np.float32))  # the episode goes on

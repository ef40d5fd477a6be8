"""Fuzzing the env's entry points: the single env (raw, ``gym.make``, ``usv_gym.make``), the native
vector env and its SB3 adapter get the same bad input and must give the same ``ValueError``
(same wording), and a refused call must change nothing, random generators included."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import usv_gym
from usv_gym.env import UnderactuatedUSVEnv
from usv_gym.sb3_vec import SB3VectorAdapter
from usv_gym.vector_env import UnderactuatedUSVVectorEnv

NAN, INF = float("nan"), float("inf")
N = 3
FUZZ = settings(max_examples=150, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
#: Scenarios whose step draws random numbers: measurement noise, and a Gauss-Markov current.
RANDOM_SCENARIOS = ("paper-noisy", "cybership-lab")


def _kind(message: str) -> str:
    for kind in ("must be real numbers", "must have shape", "must be finite"):
        if kind in message:
            return kind
    raise AssertionError(f"unexpected message {message!r}")


# -- bad actions: one row, and how it looks in a batch of N ------------------------------------------
non_finite_rows = st.tuples(
    st.sampled_from([NAN, INF, -INF]), st.floats(allow_nan=True, allow_infinity=True), st.booleans()
).map(lambda t: (t[0], t[1]) if t[2] else (t[1], t[0]))
bad_dtypes = st.sampled_from([np.bool_, np.complex128, np.complex64, np.str_, object])


@st.composite
def bad_action(draw) -> tuple[str, object, object]:
    """``(expected kind, single-env action, batch of N)`` for one kind of bad input."""
    case = draw(st.sampled_from(["non-finite", "dtype", "shape"]))
    if case == "non-finite":
        row = np.array(draw(non_finite_rows))
        with np.errstate(over="ignore"):  # a huge float64 becomes inf in float32: still non-finite
            row = row.astype(draw(st.sampled_from([np.float64, np.float32])))
        batch = np.zeros((N, 2), dtype=row.dtype)
        batch[draw(st.integers(0, N - 1))] = row
        return "must be finite", row, batch
    if case == "dtype":
        dt = draw(bad_dtypes)
        vals = draw(st.lists(st.floats(-1, 1), min_size=2, max_size=2))
        if dt is np.str_:
            return "must be real numbers", np.array([str(v) for v in vals]), np.array([[str(x) for x in vals]] * N)
        if dt is object:
            return "must be real numbers", np.array(vals, dtype=object), np.zeros((N, 2), dtype=object)
        row = np.array(vals).astype(dt)
        return "must be real numbers", row, np.tile(row, (N, 1))
    shape = draw(hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4).filter(lambda s: s != (2,)))
    row = draw(hnp.arrays(np.float64, shape, elements=st.floats(-1, 1)))
    batch_shape = draw(
        st.sampled_from([(2, N), (N,), (N, 3), (1, N, 2), (N * 2,), (N - 1, 2)]).filter(lambda s: s != (N, 2))
    )
    return "must have shape", row, np.zeros(batch_shape)


def _env_state(env: UnderactuatedUSVEnv):
    e = env.engine
    return (e.S.copy(), e.I.copy(), e.obs.copy(), e.rep.copy(), copy.deepcopy(env.np_random.bit_generator.state))


def _vec_state(venv: UnderactuatedUSVVectorEnv):
    e = venv.engine
    rngs = [copy.deepcopy(r.bit_generator.state) for r in venv._rngs]
    return (e.S.copy(), e.I.copy(), e.obs.copy(), e.rep.copy(), venv._done.copy(), rngs)


def _same(a, b) -> None:
    for x, y in zip(a, b):
        if isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y)
        else:
            assert x == y


def _fresh(scenario: str):
    env = UnderactuatedUSVEnv(scenario, terminate_on_violation=False)
    env.reset(seed=1)
    env.step(np.zeros(2, np.float32))
    venv = UnderactuatedUSVVectorEnv(N, scenario, terminate_on_violation=False)
    venv.reset(seed=1)
    venv.step(np.zeros((N, 2)))
    adapter = SB3VectorAdapter(UnderactuatedUSVVectorEnv(N, scenario, terminate_on_violation=False), seed=1)
    adapter.reset()
    return env, venv, adapter


ENVS = {s: _fresh(s) for s in RANDOM_SCENARIOS}


@FUZZ
@given(case=bad_action(), scenario=st.sampled_from(RANDOM_SCENARIOS))
def test_every_entry_point_refuses_the_same_bad_action_the_same_way_and_changes_nothing(case, scenario):
    """The single env, gym.make's wrappers, the vector env and the SB3 adapter refuse one bad action
    with the same kind of ValueError, on noisy and Gauss-Markov scenarios, leaving state and RNGs bit-equal."""
    kind, row, batch = case
    env, venv, adapter = ENVS[scenario]
    messages = []
    before = _env_state(env)
    with pytest.raises(ValueError) as exc:
        env.step(row)
    messages.append(str(exc.value))
    _same(before, _env_state(env))
    before = _vec_state(venv)
    with pytest.raises(ValueError) as exc:
        venv.step(batch)
    messages.append(str(exc.value))
    _same(before, _vec_state(venv))
    before = _vec_state(adapter.venv)
    with pytest.raises(ValueError) as exc:
        adapter.step(batch)
    messages.append(str(exc.value))
    _same(before, _vec_state(adapter.venv))
    assert {_kind(m) for m in messages} == {kind}, messages
    assert all(m.startswith("action must") for m in messages)


@pytest.mark.parametrize("scenario", RANDOM_SCENARIOS)
def test_a_refused_nan_action_leaves_the_next_steps_identical(scenario):
    """After a refused NaN (float32 fast path and list), the rollout equals one that never saw it."""
    a, b = (UnderactuatedUSVEnv(scenario, terminate_on_violation=False) for _ in range(2))
    a.reset(seed=4)
    b.reset(seed=4)
    for k in range(30):
        if k % 7 == 3:
            for bad in (np.array([NAN, 0.0], np.float32), [0.0, INF]):
                with pytest.raises(ValueError, match="must be finite"):
                    a.step(bad)
        act = np.array([0.3, -0.2], np.float32)
        oa, ra, *_ = a.step(act)
        ob, rb, *_ = b.step(act)
        np.testing.assert_array_equal(oa, ob)
        assert ra == rb


@FUZZ
@given(
    keys=st.lists(st.text("abcdefghijklmnopqrstuvwxyz_-0123456789", min_size=1, max_size=12), min_size=1, max_size=3),
    with_scenario=st.booleans(),
    scenario=st.sampled_from(RANDOM_SCENARIOS),
)
def test_reset_refuses_unknown_option_keys_and_changes_nothing(keys, with_scenario, scenario):
    """Any option key other than 'scenario' raises ValueError naming it; state and RNGs are untouched."""
    env, venv, _ = ENVS[scenario]
    keys = [k for k in keys if k != "scenario"] or ["scenari0"]
    options = dict.fromkeys(keys, 1)
    if with_scenario:
        options["scenario"] = "paper"
    before = _env_state(env)
    with pytest.raises(ValueError, match="not understood") as exc:
        env.reset(options=options)
    assert repr(sorted(keys)[0]) in str(exc.value) or sorted(keys)[0] in str(exc.value)
    _same(before, _env_state(env))
    before = _vec_state(venv)
    with pytest.raises(ValueError, match="not understood"):
        venv.reset(options=options)
    _same(before, _vec_state(venv))


@pytest.mark.parametrize("options", [[("scenario", "paper")], "scenario", 3, {"scenario": "no-such"}])
def test_reset_refuses_options_that_are_not_a_dict_or_name_no_scenario(options):
    """Options must be a dict with known keys and a valid scenario; a refused reset keeps the old episode."""
    env, venv, _ = ENVS["paper-noisy"]
    before = _env_state(env)
    with pytest.raises(ValueError):
        env.reset(seed=3, options=options)
    _same(before, _env_state(env))
    with pytest.raises(ValueError):
        venv.reset(seed=3, options=options)


def test_step_after_any_episode_end_raises():
    """step() after a truncation (a time limit, or the env's own horizon) or a termination raises, until reset()."""
    env = usv_gym.make("paper", max_episode_steps=3)
    env.reset(seed=0)
    for _ in range(2):
        assert env.step(np.zeros(2, np.float32))[3] is False
    assert env.step(np.zeros(2, np.float32))[3] is True
    with pytest.raises(ResetNeeded):
        env.step(np.zeros(2, np.float32))
    env.reset()
    env.step(np.zeros(2, np.float32))  # allowed again
    own = UnderactuatedUSVEnv("paper", horizon=0.1)  # the env's own truncation at its horizon (5 steps)
    own.reset(seed=0)
    assert [own.step(np.zeros(2, np.float32))[3] for _ in range(5)] == [False] * 4 + [True]
    with pytest.raises(ResetNeeded):
        own.step(np.zeros(2, np.float32))
    raw = UnderactuatedUSVEnv("paper-saturated")
    raw.reset(seed=0)
    terminated = False
    while not terminated:
        terminated = raw.step(np.ones(2, np.float32))[2]
    with pytest.raises(ResetNeeded):
        raw.step(np.zeros(2, np.float32))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"reward_weights": (1, 2, 3)}, "reward_weights"),
        ({"sampler": 0}, "sampler"),
        ({"sampler": "yes"}, "sampler"),
        ({"terminate_on_violation": 1}, "terminate_on_violation"),
    ],
)
def test_vector_env_arguments_are_checked_like_the_single_env(kwargs, match):
    """make_vec and the single env refuse the same bad arguments with a ValueError naming the field."""
    with pytest.raises(ValueError, match=match):
        gym.make_vec(usv_gym.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", **kwargs)
    with pytest.raises(ValueError, match=match):
        gym.make(usv_gym.ENV_ID, **kwargs)


def test_measurement_before_the_first_reset_is_refused():
    """controller_input() before any reset raises ResetNeeded (there is no measurement yet)."""
    with pytest.raises(ResetNeeded):
        UnderactuatedUSVEnv().controller_input()
    with pytest.raises(ResetNeeded):
        UnderactuatedUSVVectorEnv(2).controller_input()


def test_a_short_soak_counts_no_nan_and_no_accepted_bad_action():
    """The soak's must-be-zero counts are zero on a short run, and it did offer bad actions (and episodes ended)."""
    from benchmarks.soak import MUST_BE_ZERO, soak

    result = soak(120, num_envs=4, refuse_every=11)
    assert all(result[k] == 0 for k in MUST_BE_ZERO), result
    assert result["bad_actions_refused"] == 2 * (120 // 11) and result["vehicle_steps"] == 480
    assert result["episodes_ended"] == result["terminated"] + result["truncated"] > 0

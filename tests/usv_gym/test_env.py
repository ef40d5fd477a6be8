"""UnderactuatedUSV-v0: the Gymnasium contract, determinism, state round-trips and constraint reporting."""

from __future__ import annotations

import copy
import pickle
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import usv_gym
from usv_gym import core
from usv_gym.bounds import clipped_transformed_error, margin
from usv_gym.disturbances import ConstantDisturbance, GaussMarkovDisturbance, NoDisturbance
from usv_gym.env import UnderactuatedUSVEnv
from usv_gym.references import StraightLine
from usv_gym.scenarios import Actuator, SensorNoise

ENV_ID = "UnderactuatedUSV-v0"
NOISE = SensorNoise(eta_std=(0.02, 0.02, 0.01), nu_std=(0.05, 0.05, 0.02))
#: A configuration in which every random source matters: sensor noise and a Gauss-Markov load.
RANDOM_KW = dict(noise=NOISE, disturbance=GaussMarkovDisturbance(std=(2.0, 2.0, 0.5), max_rate=(5.0, 5.0, 2.0)))

INFO_KEYS = {
    "t", "state", "measurement", "reference", "bounds", "error", "margin", "z", "violation", "cost", "fault",
    "tau", "reward_tracking", "reward_effort", "reward_violation",
}  # fmt: skip
NESTED_KEYS = {
    "state": {"eta", "nu"},
    "measurement": {"eta", "nu"},
    "reference": {"eta_d", "deta_d", "ddeta_d"},
    "bounds": {"low", "up"},
}


def _make(**kw) -> gym.Env:
    return gym.make(ENV_ID, **kw)


def _actions(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (n, 2)).astype(np.float32)


def _assert_same(a, b, path="info"):
    """Exact, recursive equality of observations/infos (arrays, floats, strings, None)."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            _assert_same(a[k], b[k], f"{path}[{k!r}]")
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=path)
        assert a.dtype == b.dtype, path
    else:
        assert a == b, path


def _rollout(env, actions, seed=None):
    out = [env.reset(seed=seed)] if seed is not None else []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, term, trunc, info))
        if term or trunc:
            break
    return out


def _assert_same_rollouts(ra, rb):
    assert len(ra) == len(rb)
    for x, y in zip(ra, rb, strict=True):
        for u, v in zip(x, y, strict=True):
            _assert_same(u, v)


# -- checkers ----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kw",
    [{}, {"scenario": "cybership-lab"}, {"sampler": True}, RANDOM_KW],
    ids=["paper", "lab", "sampler", "noisy-gm"],
)
def test_gymnasium_and_sb3_env_checkers_pass_without_warnings(kw):
    """Gymnasium's and SB3's env checkers accept the env (spaces, seeding, dtypes, API) and emit no warning at all."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = _make(**kw)
        gym_check_env(env.unwrapped)
        sb3_check_env(_make(**kw).unwrapped)
        sb3_check_env(_make(**kw))
    assert [str(w.message) for w in caught] == []


def test_spaces():
    """Actions are Box(-1, 1, (2,), float32); observations Box((21,), float32) with the documented layout."""
    env = _make()
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    assert env.observation_space.shape == (core.OBS_DIM,) == (21,) and env.observation_space.dtype == np.float32
    assert len(core.OBS_LAYOUT) == 21
    assert env.spec.max_episode_steps is None  # the env truncates itself at its scenario's horizon


# -- determinism and round-trips -----------------------------------------------------------------


def test_seeded_rollouts_are_identical():
    """Two instances reset with the same seed produce identical rollouts, noise and Gauss-Markov load included."""
    acts = _actions(150)
    ra = _rollout(_make(terminate_on_violation=False, **RANDOM_KW), acts, seed=123)
    rb = _rollout(_make(terminate_on_violation=False, **RANDOM_KW), acts, seed=123)
    _assert_same_rollouts(ra, rb)
    rc = _rollout(_make(terminate_on_violation=False, **RANDOM_KW), acts, seed=124)
    assert not np.array_equal(ra[0][0], rc[0][0])  # the noise is seeded, so the randomness is real
    assert not np.array_equal(ra[-1][4]["state"]["eta"], rc[-1][4]["state"]["eta"])  # and the load differs


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_pickle_and_deepcopy_mid_episode_continue_identically(how):
    """A pickled or deep-copied env, taken mid-episode, continues exactly as the original (RNG included)."""
    env = _make(terminate_on_violation=False, **RANDOM_KW)
    env.reset(seed=7)
    for a in _actions(40, seed=1):
        env.step(a)
    clone = pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)
    acts = _actions(60, seed=2)
    _assert_same_rollouts(_rollout(env, acts), _rollout(clone, acts))
    # and both reset to the same place
    _assert_same_rollouts([env.reset(seed=3)], [clone.reset(seed=3)])


def _engine_state(env) -> dict:
    eng = env.unwrapped.engine
    # scenario_epoch counts the engine's scenario packings for the consumers' caches (the fused
    # closed loop): it only ever grows, so a cache keyed on it can never match a stale packing
    skip = ("dist", "scenario_epoch")
    state = {k: copy.deepcopy(v) for k, v in vars(eng).items() if k not in skip}
    state.update({f"dist.{k}": getattr(eng.dist, k).copy() for k in eng.dist.__dataclass_fields__})
    return state


def test_reset_with_seed_restores_all_state():
    """reset(seed=s) after a long, different rollout gives a fresh env's obs, info, engine state and future."""
    used = _make(terminate_on_violation=False, **RANDOM_KW)
    used.reset(seed=99)
    for a in _actions(400, seed=5):
        used.step(a)
    used.reset(options={"scenario": "cybership-lab"})  # even a different scenario in between
    used.step(np.ones(2, np.float32))
    fresh = _make(terminate_on_violation=False, **RANDOM_KW)
    ra, rb = used.reset(seed=11), fresh.reset(seed=11)
    _assert_same_rollouts([ra], [rb])
    sa, sb = _engine_state(used), _engine_state(fresh)
    assert sa.keys() == sb.keys()
    for k in sa:
        if isinstance(sa[k], np.ndarray):
            np.testing.assert_array_equal(sa[k], sb[k], err_msg=k)
        else:
            assert sa[k] == sb[k], k
    acts = _actions(50, seed=6)
    _assert_same_rollouts(_rollout(used, acts), _rollout(fresh, acts))


def test_sampler_varies_scenarios_and_is_seeded():
    """With sampler=True each reset draws a new scenario from np_random; equal seeds give equal scenario sequences."""

    def scenarios(seed):
        env = _make(sampler=True)
        env.reset(seed=seed)
        out = [env.unwrapped.scenario]
        for _ in range(5):
            env.reset()
            out.append(env.unwrapped.scenario)
        return out

    a, b, c = scenarios(5), scenarios(5), scenarios(6)
    assert a == b
    assert len({repr(s) for s in a}) == len(a)
    assert a != c
    # The initial observation follows the drawn scenario.
    env = _make(sampler=True)
    o1, i1 = env.reset(seed=5)
    np.testing.assert_array_equal(i1["state"]["eta"], a[0].eta0)


# -- info, reward, cost --------------------------------------------------------------------------------


def test_info_keys_are_exactly_the_documented_ones():
    """info at reset and step holds exactly the keys listed in the env docstring's Info section."""
    doc = UnderactuatedUSVEnv.__doc__
    section = doc[doc.index("Info\n") : doc.index("Arguments\n")]
    for key in INFO_KEYS - {"reward_tracking", "reward_effort", "reward_violation"}:
        assert f"``{key}``" in section, key
    assert "reward_<term>" in section
    for key in ("reward_tracking", "reward_effort", "reward_violation"):
        assert f'info["{key}"]' in doc
    for sub in NESTED_KEYS["reference"]:
        assert sub in section
    env = _make(terminate_on_violation=False)
    _, info = env.reset(seed=0)
    infos = [info] + [env.step(a)[4] for a in _actions(5)]
    for info in infos:
        assert set(info) == INFO_KEYS
        for k, sub in NESTED_KEYS.items():
            assert set(info[k]) == sub
        assert isinstance(info["violation"], bool) and isinstance(info["cost"], float)
        assert info["fault"] is None
    assert infos[0]["reward_tracking"] == infos[0]["reward_effort"] == infos[0]["reward_violation"] == 0.0


def test_reward_is_exact_sum_of_terms():
    """The reward equals info['reward_tracking'] + info['reward_effort'] + info['reward_violation'] exactly."""
    env = _make(terminate_on_violation=False, **RANDOM_KW)
    env.reset(seed=1)
    seen_violation = False
    for a in _actions(300, seed=3):
        _, r, _, _, info = env.step(a)
        assert r == info["reward_tracking"] + info["reward_effort"] + info["reward_violation"]
        assert info["reward_effort"] == pytest.approx(-0.01 * float(np.mean(a.astype(np.float64) ** 2)), rel=1e-12)
        assert info["reward_violation"] == (-10.0 if info["violation"] else 0.0)
        seen_violation |= info["violation"]
    assert seen_violation  # both branches of the violation term were exercised


def test_cost_is_one_iff_true_error_outside_bounds():
    """cost = 1.0 exactly when some true error e = η - η_d leaves -e_low < e < e_up of (3); margin and z agree."""
    env = _make(terminate_on_violation=False, **RANDOM_KW)
    _, info = env.reset(seed=2)
    infos = [info] + [env.step(a)[4] for a in np.zeros((250, 2), np.float32)]
    costs = set()
    for info in infos:
        e = info["state"]["eta"] - info["reference"]["eta_d"]
        low, up = info["bounds"]["low"], info["bounds"]["up"]
        np.testing.assert_array_equal(info["error"], e)
        outside = bool(np.any((e <= -low) | (e >= up)))
        assert info["cost"] == (1.0 if outside else 0.0)
        assert info["violation"] is outside
        np.testing.assert_allclose(info["margin"], margin(e, low, up))
        np.testing.assert_allclose(info["z"], clipped_transformed_error(e, low, up))
        costs.add(info["cost"])
    assert costs == {0.0, 1.0}  # the rollout starts inside and leaves the band


def test_constraint_check_uses_true_state_not_measurement():
    """Sensor noise changes the observation but not the reported error, margin or cost (true state, eq. (3))."""
    env = _make(noise=SensorNoise(eta_std=(0.5, 0.5, 0.5)))
    obs, info = env.reset(seed=0)
    assert not np.array_equal(info["measurement"]["eta"], info["state"]["eta"])
    np.testing.assert_array_equal(info["error"], info["state"]["eta"] - info["reference"]["eta_d"])
    # The observation's heading error is the measured one.
    e3_meas = info["measurement"]["eta"][2] - info["reference"]["eta_d"][2]
    assert obs[20] == np.float32(e3_meas)
    np.testing.assert_array_equal(obs[6:9], info["measurement"]["nu"].astype(np.float32))


def test_observation_layout():
    """Observation elements are those of OBS_LAYOUT: normalised errors, z, ν, body-frame η̇_d, bounds, errors."""
    env = _make()
    obs, info = env.reset(seed=0)
    e = info["error"]
    low, up = info["bounds"]["low"], info["bounds"]["up"]
    psi = info["state"]["eta"][2]
    c, s = np.cos(psi), np.sin(psi)
    d = info["reference"]["deta_d"]
    expected = np.concatenate([
        np.where(e >= 0, e / up, e / low), clipped_transformed_error(e, low, up), info["state"]["nu"],
        [c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]], low, up, [c * e[0] + s * e[1], -s * e[0] + c * e[1], e[2]],
    ])  # fmt: skip
    np.testing.assert_allclose(obs, expected.astype(np.float32), rtol=1e-6, atol=1e-6)


def test_observation_always_finite_and_in_space():
    """Observations stay finite float32 inside observation_space, even with noise, violations and extreme actions."""
    env = _make(terminate_on_violation=False, **RANDOM_KW)
    obs, _ = env.reset(seed=4)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    acts = np.concatenate([_actions(150, seed=9), np.tile([[1.0, -1.0]], (150, 1)).astype(np.float32)])
    for a in acts:
        obs, r, term, trunc, info = env.step(a)
        assert obs.dtype == np.float32 and np.all(np.isfinite(obs)) and np.isfinite(r)
        assert env.observation_space.contains(obs)
    assert info["violation"]  # far outside the band by now: the clipping was exercised


def test_action_is_scaled_and_clipped_to_tau():
    """τ = sat(a ∘ scale): info['tau'] is a·scale, actions beyond ±1 are clipped, and the limit saturates."""
    env = _make(actuator=Actuator(scale=(10.0, 4.0), limit=(6.0, 5.0)), terminate_on_violation=False)
    env.reset(seed=0)
    np.testing.assert_allclose(env.step(np.array([0.5, -0.25], np.float32))[4]["tau"], [5.0, -1.0])
    np.testing.assert_allclose(env.step(np.array([3.0, -7.0], np.float32))[4]["tau"], [6.0, -4.0])
    np.testing.assert_allclose(env.unwrapped.controller_input().tau, [[6.0, -4.0]])


def test_time_advances_by_dt_without_drift():
    """info['t'] is k·dt after k steps (no accumulated rounding)."""
    env = _make(dt=0.1, terminate_on_violation=False)
    _, info = env.reset(seed=0)
    assert info["t"] == 0.0
    for _ in range(300):
        info = env.step(np.zeros(2, np.float32))[4]
    assert info["t"] == 300 * 0.1


def test_controller_input_is_the_measurement():
    """controller_input() gives the measured t, η, ν with a leading axis of 1, never the true state."""
    env = _make(noise=NOISE)
    _, info = env.reset(seed=0)
    ci = env.unwrapped.controller_input()
    assert ci.t.shape == (1,) and ci.eta.shape == (1, 3) and ci.nu.shape == (1, 3) and ci.tau.shape == (1, 2)
    np.testing.assert_array_equal(ci.eta[0], info["measurement"]["eta"])
    np.testing.assert_array_equal(ci.nu[0], info["measurement"]["nu"])
    assert not np.array_equal(ci.eta[0], info["state"]["eta"])


# -- episode end --------------------------------------------------------------------------------------


def test_step_before_reset_raises():
    """step() before reset() raises ResetNeeded, for the raw env and the registered one."""
    with pytest.raises(ResetNeeded):
        UnderactuatedUSVEnv().step(np.zeros(2, np.float32))
    with pytest.raises(ResetNeeded):
        _make().step(np.zeros(2, np.float32))


def test_violation_terminates_by_default_and_step_after_end_raises():
    """By default the first constraint violation terminates (cost 1); stepping again needs a reset."""
    env = UnderactuatedUSVEnv()
    env.reset(seed=0)
    for _ in range(1000):
        obs, r, term, trunc, info = env.step(np.zeros(2, np.float32))
        assert term == info["violation"] and not trunc
        if term:
            break
    assert term and info["cost"] == 1.0 and info["fault"] is None
    with pytest.raises(ResetNeeded):
        env.step(np.zeros(2, np.float32))
    env.reset()
    env.step(np.zeros(2, np.float32))


def test_terminate_on_violation_false_keeps_going():
    """With terminate_on_violation=False the episode continues after a violation, each step reporting cost 1."""
    env = _make(terminate_on_violation=False)
    env.reset(seed=0)
    costs = []
    for _ in range(300):
        _, r, term, trunc, info = env.step(np.zeros(2, np.float32))
        assert not term and not trunc
        costs.append(info["cost"])
    first = costs.index(1.0)
    assert first < 250 and costs[-1] == 1.0 and sum(costs[first:]) > 10


def test_divergence_ends_episode_with_fault():
    """A body velocity above max_speed ends the episode with info['fault'] set and a finite observation."""
    env = _make(max_speed=0.1)
    env.reset(seed=0)
    obs, r, term, trunc, info = env.step(np.zeros(2, np.float32))
    assert term and info["fault"] == core.FAULTS[2] and np.all(np.isfinite(obs)) and np.isfinite(r)
    with pytest.raises(ResetNeeded):
        env.step(np.zeros(2, np.float32))


def test_real_blow_up_ends_episode_with_non_finite_fault():
    """An unstable integration (dt = 1 s, one RK4 step, full thrust) is caught: fault set, obs finite, state finite."""
    env = _make(dt=1.0, substeps=1, max_speed=1e300, terminate_on_violation=False)
    env.reset(seed=0)
    for _ in range(20):
        obs, r, term, trunc, info = env.step(np.ones(2, np.float32))
        assert np.all(np.isfinite(obs)) and np.isfinite(r)
        if term:
            break
    assert term and info["fault"] == core.FAULTS[1]
    assert np.all(np.isfinite(info["state"]["eta"])) and np.all(np.isfinite(info["state"]["nu"]))
    # The default max_speed catches the same blow-up earlier, as a divergence.
    env = _make(dt=1.0, substeps=1, terminate_on_violation=False)
    env.reset(seed=0)
    assert env.step(np.ones(2, np.float32))[4]["fault"] == core.FAULTS[2]


def test_overflowing_plant_ends_episode_with_fault():
    """A finite but absurd load (1e308 N) overflows the plant to inf/NaN: fault set, last state kept, obs finite."""
    env = _make(disturbance=ConstantDisturbance(force=(1e308, -1e308, 1e308)))
    obs0, info0 = env.reset(seed=0)
    obs, r, term, trunc, info = env.step(np.zeros(2, np.float32))
    assert term and info["fault"] == core.FAULTS[1]
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs) and np.isfinite(r)
    np.testing.assert_array_equal(info["state"]["nu"], info0["state"]["nu"])
    np.testing.assert_array_equal(info["state"]["eta"], info0["state"]["eta"])


def test_make_sets_max_episode_steps_from_horizon():
    """usv_gym.make registers max_episode_steps = round(horizon/dt) and truncates exactly there."""
    env = usv_gym.make("paper", horizon=1.0, dt=0.05, terminate_on_violation=False)
    assert env.spec.max_episode_steps == 20
    env.reset(seed=0)
    for k in range(1, 21):
        _, _, term, trunc, info = env.step(np.zeros(2, np.float32))
        assert not term and trunc == (k == 20)
    assert info["t"] == pytest.approx(1.0)
    assert usv_gym.make("cybership-lab").spec.max_episode_steps == 4000
    assert usv_gym.make(usv_gym.get_scenario("paper", horizon=3.0)).spec.max_episode_steps == 150


@pytest.mark.parametrize("kw, steps", [({}, 4000), ({"dt": 0.01}, 8000), ({"dt": 0.04}, 2000), ({"horizon": 3.0}, 150)])
def test_gym_make_runs_the_scenarios_whole_horizon(kw, steps):
    """gym.make with a changed dt or horizon truncates at round(horizon/dt) steps, i.e. at the
    scenario's horizon in seconds (no registered step count cuts a finer-period episode)."""
    env = gym.make(ENV_ID, terminate_on_violation=False, disturbance=usv_gym.NoDisturbance(), **kw)
    env.reset(seed=0)
    env.unwrapped.engine.k[0] = steps - 2  # jump close to the end: the count is what decides
    assert env.step(np.zeros(2, np.float32))[3] is False
    _, _, term, trunc, info = env.step(np.zeros(2, np.float32))
    assert trunc is True and term is False
    horizon = usv_gym.get_scenario("paper", **kw).horizon
    assert steps * env.unwrapped.scenario.dt == pytest.approx(horizon)


def test_gym_make_dt_001_episode_lasts_80_s():
    """With dt = 0.01 an episode of the paper scenario is not cut at 4000 steps (40 s)."""
    env = gym.make(ENV_ID, dt=0.01, horizon=41.0, terminate_on_violation=False, disturbance=usv_gym.NoDisturbance())
    env.reset(seed=0)
    for k in range(1, 4101):
        _, _, term, trunc, info = env.step(np.zeros(2, np.float32))
        assert not term and trunc == (k == 4100)
    assert info["t"] == pytest.approx(41.0)


def test_reset_options_scenario():
    """reset(options={'scenario': name}) runs that scenario for one episode; a plain reset returns to the base."""
    env = _make()
    _, info = env.reset(seed=0, options={"scenario": "station-keeping"})
    assert env.unwrapped.scenario.name == "station-keeping"
    np.testing.assert_array_equal(info["state"]["eta"], [0.5, -0.5, 0.3])
    env.reset()
    assert env.unwrapped.scenario.name == "paper"


def test_coasting_on_a_line_loses_surge_only():
    """On a line at reference speed with τ = τ_w = 0, drag D(ν) makes e_1 fall; v = r = 0 keeps e_2 = e_3 = 0 (11)."""
    ref = StraightLine(speed=0.5)
    env = _make(reference=ref, eta0=(0.0, 0.0, 0.0), nu0=(0.5, 0.0, 0.0), disturbance=NoDisturbance(),
                terminate_on_violation=False)  # fmt: skip
    obs, info = env.reset(seed=0)
    np.testing.assert_array_equal(info["error"], 0.0)
    np.testing.assert_array_equal(obs[[0, 1, 2, 3, 4, 5, 18, 19, 20]], 0.0)
    infos = [env.step(np.zeros(2, np.float32))[4] for _ in range(100)]
    e1 = np.array([i["error"][0] for i in infos])
    assert np.all(np.diff(e1) < 0)  # the drag of D(ν) slows the ship below the reference speed
    np.testing.assert_allclose([i["error"][1:] for i in infos], 0.0, atol=1e-12)  # no sway/yaw without input
    assert infos[-1]["reward_tracking"] < 0 and infos[-1]["reward_effort"] == 0.0


# -- rendering -----------------------------------------------------------------------------------------


def test_render_rgb_array():
    """render_mode='rgb_array' returns an H×W×3 uint8 frame that shows something (not a blank canvas)."""
    env = _make(render_mode="rgb_array")
    env.reset(seed=0)
    frame0 = env.render()
    for a in _actions(3):
        env.step(a)
    frame = env.render()
    env.close()
    for f in (frame0, frame):
        assert isinstance(f, np.ndarray) and f.ndim == 3 and f.shape[2] == 3 and f.dtype == np.uint8
        assert f.shape[0] > 100 and f.shape[1] > 100 and f.std() > 1.0
    assert frame.shape == frame0.shape and not np.array_equal(frame, frame0)


def test_render_without_mode_warns_and_returns_none():
    """render() without a render_mode returns None with a warning, never a frame."""
    env = UnderactuatedUSVEnv()
    env.reset(seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert env.render() is None
    assert any(re.search("render_mode", str(w.message)) for w in caught)

"""The cheap baselines: no force at all, and a reference controller's action scaled by a constant."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import usv_gym
from baselines import CONTROLLERS, MBC, MBCScaled, ScaledController, ZeroAction


def test_zero_action_applies_no_force_and_the_hull_drifts_with_the_load():
    """τ = 0 every step: the applied force the env reports stays zero, and with the paper's load
    the hull still moves (the disturbance alone acts on it)."""
    env = usv_gym.make("paper", terminate_on_violation=False)
    obs, _ = env.reset(seed=3)
    ctrl = ZeroAction(env)
    nu0 = env.unwrapped.controller_input().nu.copy()
    for _ in range(50):
        action, _ = ctrl.predict(obs)
        assert action.shape == (2,) and action.dtype == np.float32 and not action.any()
        obs, *_ = env.step(action)
        assert not env.unwrapped.controller_input().tau.any()
    assert not np.allclose(env.unwrapped.controller_input().nu, nu0)


def test_scaled_controller_is_factor_times_the_base_along_the_same_states():
    """Stepped side by side from the same seed, where both see the same measurement (the first
    step), the scaled action is exactly ``factor`` times MBC's; after that the base controller of
    the scaled one reads the scaled force it applied, so its own state follows the scaled loop."""
    factor = 0.6
    a, b = (usv_gym.make("paper", terminate_on_violation=False) for _ in range(2))
    oa, _ = a.reset(seed=5)
    ob, _ = b.reset(seed=5)
    mbc, scaled = MBC(a), ScaledController(b, "mbc", factor)
    ua, _ = mbc.predict(oa)
    ub, _ = scaled.predict(ob)
    np.testing.assert_array_equal(ub, np.float32(factor) * ua)
    for _ in range(20):  # the scaled loop: each action is factor x its own base's
        ob, *_ = b.step(ub)
        ub, _ = scaled.predict(ob)
        base = scaled.base.diagnostics["tau"] / np.asarray(b.unwrapped.scenario.actuator.scale)
        np.testing.assert_allclose(ub[None] if ub.ndim == 1 else ub, np.float32(factor) * np.clip(base, -1, 1),
                                   rtol=1e-6, atol=1e-7)  # fmt: skip
        assert np.all(np.abs(ub) <= factor + 1e-7)


def test_scaled_controller_on_a_vector_env_equals_single_envs():
    n = 3
    venv = gym.make_vec(usv_gym.ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", scenario="paper-noisy")
    obs, _ = venv.reset(seed=11)
    ctrl = MBCScaled(venv)
    singles = [usv_gym.make("paper-noisy") for _ in range(n)]
    sobs = [e.reset(seed=11 + i)[0] for i, e in enumerate(singles)]
    sctrl = [MBCScaled(e) for e in singles]
    for _ in range(10):
        act, _ = ctrl.predict(obs)
        sact = np.stack([c.predict(o)[0] for c, o in zip(sctrl, sobs, strict=True)])
        np.testing.assert_array_equal(act, sact)
        obs, *_ = venv.step(act)
        sobs = [e.step(u)[0] for e, u in zip(singles, sact, strict=True)]


@pytest.mark.parametrize("factor", [0.0, -0.5, 1.5, float("nan"), True, "0.8"])
def test_scaled_controller_refuses_a_bad_factor(factor):
    with pytest.raises(ValueError, match="ScaledController.factor"):
        ScaledController(usv_gym.make("paper"), "mbc", factor)


def test_scaled_controller_refuses_an_unknown_base():
    with pytest.raises(ValueError, match="ScaledController.base = 'pid'"):
        ScaledController(usv_gym.make("paper"), "pid")


def test_zero_action_refuses_a_non_env_and_a_wrong_observation():
    with pytest.raises(ValueError, match="needs an UnderactuatedUSV-v0 env"):
        ZeroAction(object())
    env = usv_gym.make("paper")
    env.reset(seed=0)
    with pytest.raises(ValueError):
        ZeroAction(env).predict(np.full(21, np.nan, np.float32))


def test_registered_by_name():
    assert CONTROLLERS["zero"] is ZeroAction and CONTROLLERS["mbc-scaled"] is MBCScaled
    assert MBCScaled(usv_gym.make("paper")).factor == 0.8

"""The barrier's edge and non-finite numbers: (10), (19)-(20) are undefined on and past a bound, so a
measured error there is saturated just inside the band and flagged; NaN never propagates."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import usv_gym
from baselines import ANNC, MBC
from baselines.policy import NO_ENV
from tests.baselines.helpers import ENV_ID
from usv_gym.core import ControllerInput, time_functions
from usv_gym.scenarios import get_scenario

SCEN = get_scenario("paper")
CONTROLLERS = pytest.mark.parametrize("cls", [MBC, ANNC], ids=["MBC", "ANNC"])


def _ci(e, t=5.0):
    """A measurement at ``t`` with tracking error ``e`` (N, 3) and the reference's body velocity."""
    e = np.atleast_2d(np.asarray(e, dtype=float))
    n = e.shape[0]
    tt = np.full(n, t)
    ref, _ = time_functions([SCEN] * n, tt, uniform=True)
    eta = ref.eta + e
    c, s = np.cos(eta[:, 2]), np.sin(eta[:, 2])
    nu = np.column_stack([c * ref.deta[:, 0] + s * ref.deta[:, 1], -s * ref.deta[:, 0] + c * ref.deta[:, 1],
                          ref.deta[:, 2]])  # fmt: skip
    return ControllerInput(tt, eta, nu, np.zeros((n, 2)))


def _bounds(t=5.0):
    _, b = time_functions([SCEN], np.array([t]))
    return b.low[0], b.up[0]


def _inside(fractions, t=5.0):
    """Errors at the given signed fractions of the band at ``t`` (+: of e_up, −: of e_low)."""
    low, up = _bounds(t)
    f = np.asarray(fractions, dtype=float)
    return np.where(f >= 0, f * up, f * low)


@CONTROLLERS
@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("side", [1, -1], ids=["upper", "lower"])
@pytest.mark.parametrize("factor", [1.0, 1.5, 10.0])
def test_error_on_or_past_the_bound_is_saturated_and_flagged(cls, axis, side, factor):
    """e_i = factor · e_up_i (or −factor · e_low_i), factor ≥ 1: step() does not raise, τ is finite and
    diagnostics['edge_saturated'] flags exactly axis i (z of (10) would be ±∞ or NaN there)."""
    low, up = _bounds()
    e = np.zeros(3)
    e[axis] = factor * (up[axis] if side > 0 else -low[axis])
    ctrl = cls(NO_ENV)
    tau = ctrl.step(_ci(e), [SCEN])
    assert tau.shape == (1, 2) and np.all(np.isfinite(tau))
    expected = np.zeros(3, dtype=bool)
    expected[axis] = True
    np.testing.assert_array_equal(ctrl.diagnostics["edge_saturated"][0], expected)
    assert not ctrl.diagnostics["non_finite"][0]


@CONTROLLERS
def test_error_just_inside_the_edge_is_not_flagged(cls):
    """Control case: at 0.99 of every bound (inside (1 − edge) = 0.999) nothing is flagged and τ is finite."""
    low, up = _bounds()
    for e in (0.99 * up, -0.99 * low):
        ctrl = cls(NO_ENV)
        tau = ctrl.step(_ci(e), [SCEN])
        assert np.all(np.isfinite(tau))
        assert not ctrl.diagnostics["edge_saturated"].any()


@CONTROLLERS
@pytest.mark.parametrize("axis", [0, 1])
def test_position_error_past_the_edge_is_clipped_to_the_edge(cls, axis):
    """Past the bound the position error is replaced by (1 − edge)·e_up, so τ for e = 1.5 e_up and
    e = 10 e_up equals τ for e = e_up exactly (ψ unchanged): the command saturates, it does not blow up."""
    low, up = _bounds()
    taus = []
    for factor in (1.0, 1.5, 10.0):
        e = np.zeros(3)
        e[axis] = factor * up[axis]
        taus.append(cls(NO_ENV).step(_ci(e), [SCEN]))
    np.testing.assert_array_equal(taus[0], taus[1])
    np.testing.assert_array_equal(taus[0], taus[2])


@CONTROLLERS
def test_saturated_vehicle_does_not_affect_the_rest_of_the_batch(cls):
    """In a batch of 3, vehicle 1 past its bound is flagged alone and vehicles 0, 2 get exactly the τ a
    single-vehicle controller gives them."""
    low, up = _bounds()
    es = np.array([_inside([0.3, -0.4, -0.2]), [2.0 * up[0], 0.0, 0.0], _inside([-0.5, 0.6, 0.3])])
    ctrl = cls(NO_ENV)
    tau = ctrl.step(_ci(es), [SCEN] * 3)
    flags = ctrl.diagnostics["edge_saturated"]
    np.testing.assert_array_equal(flags, [[False] * 3, [True, False, False], [False] * 3])
    for i in (0, 2):
        np.testing.assert_array_equal(tau[i], cls(NO_ENV).step(_ci(es[i]), [SCEN])[0])


@CONTROLLERS
def test_nan_in_controller_state_does_not_propagate(cls):
    """A NaN in the controller state (β, observer, weights) is caught after the RK4 advance: the vehicle's
    state is re-initialised, τ is finite and diagnostics['non_finite'] says so; the next step is clean."""
    ctrl = cls(NO_ENV)
    e = _inside([0.3, -0.4, -0.2])
    ctrl.step(_ci(e, t=5.0), [SCEN])
    assert not ctrl.diagnostics["edge_saturated"].any()
    ctrl.state[0, 1] = np.nan
    tau = ctrl.step(_ci(e, t=5.02), [SCEN])
    assert np.all(np.isfinite(tau)) and np.all(np.isfinite(ctrl.state))
    assert ctrl.diagnostics["non_finite"][0]
    np.testing.assert_array_equal(ctrl.state, ctrl.initial_state(1))
    tau = ctrl.step(_ci(e, t=5.04), [SCEN])
    assert np.all(np.isfinite(tau)) and not ctrl.diagnostics["non_finite"][0]


@CONTROLLERS
def test_nan_in_one_vehicle_leaves_the_other_untouched(cls):
    """Batch of 2 with NaN injected in vehicle 0's state: vehicle 0 is flagged and restarted, and vehicle 1's
    τ and flags equal, bit for bit, those of a controller that never saw the NaN, over several steps."""
    es = np.array([_inside([0.3, -0.4, -0.2]), _inside([-0.5, 0.6, 0.3])])
    batch, alone = cls(NO_ENV), cls(NO_ENV)
    tb, ta = np.zeros((2, 2)), np.zeros((1, 2))
    for k in range(5):
        t = 5.0 + 0.02 * k
        if k == 2:
            batch.state[0, :] = np.nan
        cb, ca = _ci(es, t=t), _ci(es[1], t=t)
        cb.tau[:], ca.tau[:] = tb, ta  # the previous commands were applied
        tb = batch.step(cb, [SCEN] * 2)
        ta = alone.step(ca, [SCEN])
        np.testing.assert_array_equal(tb[1], ta[0])
        np.testing.assert_array_equal(batch.state[1], alone.state[0])
        assert np.all(np.isfinite(tb))
        assert batch.diagnostics["non_finite"][1] == alone.diagnostics["non_finite"][0]
        if k == 2:
            assert batch.diagnostics["non_finite"][0]
            np.testing.assert_array_equal(batch.state[0], batch.initial_state(1)[0])


@CONTROLLERS
def test_nan_measurement_gives_zero_finite_command(cls):
    """A NaN in the measured η gives τ = 0 (finite) flagged non_finite; the controller recovers at the
    next finite measurement (its state is restarted rather than poisoned)."""
    ctrl = cls(NO_ENV)
    e = _inside([0.3, -0.4, -0.2])
    ctrl.step(_ci(e, t=5.0), [SCEN])
    bad = _ci(e, t=5.02)
    bad.eta[0, 0] = np.nan
    tau = ctrl.step(bad, [SCEN])
    np.testing.assert_array_equal(tau, 0.0)
    assert ctrl.diagnostics["non_finite"][0]
    tau = ctrl.step(_ci(e, t=5.04), [SCEN])
    assert np.all(np.isfinite(tau)) and np.all(np.isfinite(ctrl.state))
    tau = ctrl.step(_ci(e, t=5.06), [SCEN])
    assert np.all(np.isfinite(tau)) and not ctrl.diagnostics["non_finite"][0]


@CONTROLLERS
def test_heavy_sensor_noise_never_breaks_the_controller(cls):
    """With σ_η = 1 m/1 m/1 rad and σ_ν = 0.5 measurement noise the measured error often lies past a
    bound: predict() keeps returning finite actions in [−1, 1] and the edge flag fires."""
    noise = usv_gym.SensorNoise(eta_std=(1.0, 1.0, 1.0), nu_std=(0.5, 0.5, 0.5))
    env = gym.make(ENV_ID, noise=noise, terminate_on_violation=False, max_episode_steps=300)
    obs, _ = env.reset(seed=3)
    ctrl = cls(env)
    flagged = 0
    for _ in range(300):
        action, _ = ctrl.predict(obs)
        assert action.shape == (2,) and np.all(np.isfinite(action)) and np.all(np.abs(action) <= 1.0)
        flagged += int(ctrl.diagnostics["edge_saturated"].any())
        obs, _, term, trunc, _ = env.step(action)
        if term or trunc:
            break
    assert flagged > 0

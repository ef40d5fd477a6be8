"""The NMPC's load observer (baselines.mpc.observer): the true constant load is its fixed point, the
estimate's error contracts by about (1 - h/T_obs) per period, it restarts with the episode, and the
NMPC decides on exactly its estimate."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.mpc.observer import LoadObserver
from usv_gym import get_scenario
from usv_gym.core import ControllerInput
from usv_gym.disturbances import DisturbanceState
from usv_gym.dynamics import rk4_period

LOAD = np.array([0.3, -0.2, 0.05])  # N, N, N·m: a constant body-frame load, about a tenth of the actuators'


def _run(steps, d0=None, time_constant=0.5, tau=(1.0, 0.1)):
    """The believed model as the plant under LOAD with exact measurements; the observer's estimates."""
    s = get_scenario("paper")
    dist = DisturbanceState.zeros(1)
    dist.G[0], dist.c[0] = np.eye(3), LOAD
    obs = LoadObserver(1, time_constant)
    eta, nu, t = np.zeros((1, 3)), np.array([[0.2, 0.0, 0.0]]), 0.0
    tau = np.array([tau], float)
    est = []
    for k in range(steps):
        obs.update(0, ControllerInput(np.array([t]), eta, nu, tau if k else np.zeros((1, 2))), s)
        if k == 0 and d0 is not None:
            obs.d_hat[0] = d0
        est.append(obs.d_hat[0].copy())
        eta, nu = rk4_period(eta, nu, tau, np.array([t]), s.dt, s.substeps, s.controller_model.packed()[None], dist)
        t += s.dt
    return np.array(est), s.dt


def test_the_true_load_is_a_fixed_point():
    # with the believed model as the plant and the estimate at the load, every prediction is the
    # measurement (to rounding), so the estimate does not move
    est, _ = _run(50, d0=LOAD)
    np.testing.assert_allclose(est, np.tile(LOAD, (50, 1)), rtol=0, atol=1e-13)


def test_the_error_contracts_by_one_minus_h_over_t_per_period_and_converges():
    # ν - ν̂ = M⁻¹ (d - d̂) h + O(h²), so d̂ ← d̂ + M (ν - ν̂) / T moves the error by (1 - h/T)
    for T in (0.25, 0.5, 2.0):
        est, h = _run(int(round(12 * T / 0.02)) + 2, time_constant=T)
        err = np.linalg.norm(est - LOAD, axis=1)
        ratio = err[2:12] / err[1:11]
        np.testing.assert_allclose(ratio, 1 - h / T, rtol=0.02)
        assert err[-1] < 1e-4 * np.linalg.norm(LOAD)  # 12 time constants: e^-12 ≈ 6e-6


def test_the_first_measurement_after_a_reset_only_records():
    s = get_scenario("paper")
    obs = LoadObserver(2, 0.5)
    ci = ControllerInput(np.zeros(2), np.zeros((2, 3)), np.ones((2, 3)), np.ones((2, 2)))
    obs.update(0, ci, s)
    obs.update(1, ci, s)
    ci2 = ControllerInput(np.full(2, s.dt), np.zeros((2, 3)), np.zeros((2, 3)), np.ones((2, 2)))
    obs.update(0, ci2, s)
    obs.update(1, ci2, s)
    assert np.all(obs.d_hat != 0)
    obs.reset(np.array([True, False]))
    assert np.all(obs.d_hat[0] == 0) and np.all(obs.d_hat[1] != 0) and obs.prev[0] is None
    before = obs.d_hat[0].copy()
    obs.update(0, ci2, s)  # the first after its reset: nothing to compare with yet
    np.testing.assert_array_equal(obs.d_hat[0], before)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_a_bad_time_constant_is_refused_naming_it(bad):
    with pytest.raises(ValueError, match="time_constant"):
        LoadObserver(1, bad)

"""The benchmark's limit kernel integrates the same plant as the engine (its own form of the
paper's load, the engine's eq. (1)), so the throughput it sets is for the same work."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.throughput import limit_kernel
from usv_gym.disturbances import DisturbanceState, PaperDisturbance, fill_state
from usv_gym.dynamics import rk4_period
from usv_gym.scenarios import get_scenario


@pytest.mark.parametrize(("scale", "substeps"), [(1.0, 4), (2.5, 1)])
def test_limit_kernel_equals_engine_plant(scale, substeps):
    """200 periods of 3 vehicles under (scale/2) M [1.5 + sin t, 1.5 + cos t, 1.5 + sin t]:
    the hand-written load and the engine's per-kind form agree to 1e-12."""
    scen = get_scenario("paper", disturbance=PaperDisturbance(scale=scale))
    n, h = 3, scen.dt
    dist = DisturbanceState.zeros(n)
    for i in range(n):
        fill_state(scen.disturbance, dist, i, np.random.default_rng(i), scen.vessel, h)
    P = np.tile(scen.vessel.packed(), (n, 1))
    rng = np.random.default_rng(0)
    eta = rng.normal(size=(n, 3))
    nu = rng.normal(size=(n, 3)) * 0.5
    tau = rng.normal(size=(n, 2)) * 30.0
    e_ref, v_ref = eta.copy(), nu.copy()
    e_lim, v_lim = eta.copy(), nu.copy()
    for k in range(200):
        t0 = np.full(n, k * h)
        e_ref, v_ref = rk4_period(e_ref, v_ref, tau, t0, h, substeps, P, dist)
        limit_kernel(e_lim, v_lim, tau, t0, h, substeps, P, scale)
    assert np.abs(v_ref - nu).max() > 0.1  # the vehicles moved
    np.testing.assert_allclose(e_lim, e_ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(v_lim, v_ref, rtol=1e-12, atol=1e-12)

"""The closed-form α̇ of (22)-(24) (∂α/∂η · J(ψ)ν + ∂α/∂t) against central differences of α
along simulated closed-loop trajectories, on the line (t < t_c = 10 s) and on the ellipse (t > t_c)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.baselines.conftest import FINE_DT, SNAPSHOTS
from tests.baselines.helpers import step_two
from usv_gym.dynamics import rk4_period


def _vc(scenario, t, eta, nu, k1):
    return step_two(scenario, t, eta, nu, np.zeros(np.atleast_1d(t).shape), k1, 6.0, 4.0).vc


@pytest.mark.parametrize("t_mid", [0.3, 5.0, 9.5, 12.0, 20.0])
def test_dalpha_matches_central_difference_along_fine_mbc_loop(fine_mbc, t_mid):
    """With MBC in the loop at a 1 ms period, (α(t+h) − α(t−h)) / 2h of consecutive true samples equals
    the closed-form α̇(t) to 1e-4 relative, on the line (t = 0.3, 5, 9.5 s) and the ellipse (12, 20 s)."""
    r = fine_mbc
    k = r.index(t_mid)
    assert abs(r.t[k] - t_mid) < FINE_DT
    k1 = r.ctrl.params.k1
    vc = _vc(r.scenario, r.t[k - 1 : k + 2], r.eta[k - 1 : k + 2], r.nu[k - 1 : k + 2], k1)
    assert not vc.saturated.any()
    fd = (vc.alpha[2] - vc.alpha[0]) / (r.t[k + 1] - r.t[k - 1])
    closed = vc.dalpha[1]
    assert np.all(np.abs(fd - closed) <= 1e-4 * np.abs(closed).max() + 1e-7), (fd, closed)


def test_dalpha_is_not_the_partial_time_derivative(fine_mbc):
    """Control check of the test above: dropping the η-dependence (∂α/∂t only, η frozen) misses α̇ by far,
    so the finite difference really measures the total derivative along the plant."""
    r = fine_mbc
    k = r.index(5.0)
    k1 = r.ctrl.params.k1
    frozen = np.repeat(r.eta[k : k + 1], 3, axis=0)
    vc_frozen = _vc(r.scenario, r.t[k - 1 : k + 2], frozen, np.repeat(r.nu[k : k + 1], 3, axis=0), k1)
    partial = (vc_frozen.alpha[2] - vc_frozen.alpha[0]) / (r.t[k + 1] - r.t[k - 1])
    closed = vc_frozen.dalpha[1]
    assert np.abs(partial - closed).max() > 1e-2 * np.abs(closed).max()


@pytest.mark.parametrize("k", [k for k in SNAPSHOTS if k > 0])
def test_dalpha_matches_central_difference_along_the_plant(paper_rollout, k):
    """From a sample of the default-period rollout, integrate the true plant (usv_gym.dynamics.rk4_period,
    the env's own integrator, τ held) over 2 × 1 ms: the central difference of α equals α̇ at the middle
    to 1e-4 relative, for the state the controller actually produces (MBC and ANNC, t = 3 … 60 s)."""
    r = paper_rollout
    s = r.snaps[k]
    h = 1e-3
    t0 = np.array([s.t])
    # The integrator reproduces the env's next sample (same τ, same disturbance), so this is the env's plant.
    eta_n, nu_n = rk4_period(s.eta[None], s.nu[None], s.tau[None], t0, 0.02, r.scenario.substeps, s.P, s.dist)
    np.testing.assert_allclose(eta_n[0], r.rec["eta"][k + 1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(nu_n[0], r.rec["nu"][k + 1], rtol=0, atol=1e-12)
    eta1, nu1 = rk4_period(s.eta[None], s.nu[None], s.tau[None], t0, h, 1, s.P, s.dist)
    eta2, nu2 = rk4_period(eta1, nu1, s.tau[None], t0 + h, h, 1, s.P, s.dist)
    ts = np.array([s.t, s.t + h, s.t + 2 * h])
    vc = _vc(r.scenario, ts, np.vstack([s.eta[None], eta1, eta2]), np.vstack([s.nu[None], nu1, nu2]),
             r.ctrl.params.k1)  # fmt: skip
    fd = (vc.alpha[2] - vc.alpha[0]) / (2 * h)
    closed = vc.dalpha[1]
    assert np.all(np.abs(fd - closed) <= 1e-4 * np.abs(closed).max() + 1e-7), (fd, closed)

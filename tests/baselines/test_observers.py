"""Disturbance observers: their error dynamics (34)/(36) for MBC and (52)/(54) with the adaptation
law (58) for ANNC along the closed-loop trajectory, and what the estimates converge to.

Estimates are recomputed from the recorded controller state and the sample: τ̂_wu = ξ_1 + k_d1 z_21
(33), τ̂_wvr = ξ_2 + K_d2 z_3 (35); the true τ̄_w = M⁻¹τ_w as defined after (11)."""

from __future__ import annotations

import numpy as np
import pytest

import usv_gym
from baselines import ANNC, MBC
from baselines.rbf import rbf_features
from tests.baselines.conftest import fine
from tests.baselines.helpers import mbc_estimates, run, step_two, tau_bar
from usv_gym.dynamics import expanded_terms

#: A constant load (N, N, N·m) with a sway/yaw part large enough that the paper's MBC stays inside the
#: bounds for the whole episode (with small loads it does not: see test_paper_guarantees).
CONSTANT = usv_gym.ConstantDisturbance(force=(10.0, 10.0, 5.0))


def _fd(a, t, k):
    return (a[k + 1] - a[k - 1]) / (t[k + 1] - t[k - 1])


# -- error dynamics along the 1 ms closed loop -------------------------------------------------------


CASES_MBC = [("paper", t) for t in (0.3, 3.0, 5.0, 15.0, 20.0)] + [("custom", t) for t in (0.3, 2.0, 4.5)]
CASES_ANNC = [("paper", t) for t in (0.6, 3.0, 5.0, 15.0, 20.0)] + [("custom", t) for t in (0.6, 2.0, 4.5)]


@pytest.mark.parametrize("which,t_mid", CASES_MBC)
def test_mbc_observer_error_dynamics_34_36(which, t_mid):
    """d/dt τ̂_w = z_2 − K_d (τ̂_w − τ̄_w) for MBC, i.e. (34)/(36) τ̃̇ = z − K_d τ̃ − τ̄̇ (the true
    τ̄̇), with central differences of the recomputed estimate along the 1 ms loop (2 % relative:
    the controller integrates with the sample frozen over each period); §5's and distinct custom gains."""
    r = fine(MBC, which)
    p = r.ctrl.params
    k = r.index(t_mid)
    sl = slice(k - 1, k + 2)
    s2 = step_two(r.scenario, r.t[sl], r.eta[sl], r.nu[sl], r.x[sl, 0], p.k1, p.eps1, p.eps2, p.edge)
    kd = np.array([p.kd1, *p.kd2])
    est = r.x[sl, 1:4] + kd * s2.z2
    pred = s2.z2[1] - kd * (est[1] - tau_bar(r.scenario.vessel, r.tau_w[k]))
    fd = _fd(est, r.t[sl], 1)
    assert np.all(np.abs(fd - pred) <= 2e-2 * np.abs(pred).max()), (fd, pred)


@pytest.mark.parametrize("which,t_mid", CASES_ANNC)
def test_annc_observer_and_adaptation_dynamics_52_54_58(which, t_mid):
    """For ANNC along the 1 ms loop: d/dt d̂_w = K_w z_2 − K_d K_w d̂_w + K_d (ŴᵀS − f + τ̄_w), which is
    (52)/(54) with f = W*ᵀS + ϵ and d_w = K_w⁻¹(τ̄_w − ϵ); and Ŵ̇_i = −Γ_i (S_i z_2i + σ_i Ŵ_i) (58) with
    Ŵ_1 ← z_21, Ŵ_2 ← z_22, Ŵ_3 ← z_23 and S_3 = S_2 (the pairing of (58)).  2 % relative; Ŵ is compared with the
    forward difference over the period it was integrated with this sample's S and z."""
    r = fine(ANNC, which)
    p = r.ctrl.params
    ctrl = r.ctrl
    k = r.index(t_mid)
    sl = slice(k - 1, k + 2)
    s2 = step_two(r.scenario, r.t[sl], r.eta[sl], r.nu[sl], r.x[sl, 0], p.k1, p.eps1, p.eps2, p.edge)
    z = s2.z2[1]
    kd = np.array([p.kd3, *p.kd4])
    kw = np.array([p.kwu, *p.kwvr])
    d_hat = r.x[sl, 1:4] + kd * s2.z2
    x = r.x[k]
    nu = r.nu[k : k + 1]
    S1 = rbf_features(nu[:, :1], ctrl.c1, p.u_width, factor=p.width_factor)[0]
    S2 = rbf_features(nu[:, 1:3], ctrl.c2, p.vr_width, factor=p.width_factor)[0]
    n1, n2 = len(S1), len(S2)
    W = [x[4 : 4 + n1], x[4 + n1 : 4 + n1 + n2], x[4 + n1 + n2 :]]
    nn = np.array([W[0] @ S1, W[1] @ S2, W[2] @ S2])
    ex = expanded_terms(nu, r.scenario.vessel)
    f = np.array([ex.f_u[0], ex.f_v[0], ex.f_r[0]])
    pred = kw * z - kd * kw * d_hat[1] + kd * (nn - f + tau_bar(r.scenario.vessel, r.tau_w[k]))
    fd = _fd(d_hat, r.t[sl], 1)
    assert np.all(np.abs(fd - pred) <= 2e-2 * np.abs(pred).max()), (fd, pred)
    g, sg = p.gamma, p.sigma
    blocks = [slice(4, 4 + n1), slice(4 + n1, 4 + n1 + n2), slice(4 + n1 + n2, 4 + n1 + 2 * n2)]
    for i, (blk, S) in enumerate(zip(blocks, (S1, S2, S2))):
        wdot_pred = -g[i] * (S * z[i] + sg[i] * x[blk])
        wdot_fd = (r.x[k + 1, blk] - r.x[k, blk]) / (r.t[k + 1] - r.t[k])
        assert np.all(np.abs(wdot_fd - wdot_pred) <= 2e-2 * np.abs(wdot_pred).max() + 1e-9), i


# -- convergence of the estimates ----------------------------------------------------------------


@pytest.fixture(scope="module")
def constant_run():
    """MBC, true model, constant load CONSTANT, 40 s."""
    return run(MBC, 2000, disturbance=CONSTANT)


@pytest.fixture(scope="module")
def calm_run():
    """MBC, true model, no disturbance, up to 20 s (it stops at the first violation)."""
    return run(MBC, 1000, disturbance=usv_gym.NoDisturbance())


def _errors(r, true_tau_w):
    t, est = mbc_estimates(r)
    return t, est - tau_bar(r.scenario.vessel, np.asarray(true_tau_w, dtype=float))


def test_observer_starts_far_from_the_truth(calm_run, constant_run):
    """ξ_2(0) = [9, 2] (§5) makes the initial estimates τ̂_wvr(0) = ξ_2(0) + K_d2 z_3(0) wrong by several
    N/kg, so the convergence tests below measure real transients."""
    for r, tw in ((calm_run, (0, 0, 0)), (constant_run, CONSTANT.force)):
        _, err = _errors(r, tw)
        assert np.abs(err[0, 1:]).max() > 3.0
        assert abs(err[0, 0]) > 1.0


def test_surge_observer_converges_without_disturbance(calm_run):
    """τ_w = 0, true model: the surge estimate τ̂_wu = ξ_1 + k_d1 z_21 (33) falls from |1.3| to below 0.01
    within 6 s and stays there (t in [6, 12] s, before the heading drift of the calm case, see below)."""
    t, err = _errors(calm_run, (0.0, 0.0, 0.0))
    w = (t >= 6.0) & (t <= 12.0)
    assert w.sum() > 250
    assert np.abs(err[w, 0]).max() < 1e-2


def test_surge_observer_converges_to_constant_disturbance(constant_run):
    """Constant load, true model: τ̂_wu → τ̄_wu = τ_wu/m_11 (after (11)) to within 0.01 for t in [20, 40] s."""
    r = constant_run
    assert not r.rec["violation"].any()
    t, err = _errors(r, CONSTANT.force)
    w = t >= 20.0
    assert w.sum() > 900
    assert np.abs(err[w, 0]).max() < 1e-2


@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="DOUBT (design, not code): the sway/yaw estimates do not converge to τ̄_wvr. Their error obeys "
    "(36) exactly (test above), so it settles at ≈ K_d2⁻¹ z_3 with z_3 held away from 0 by the "
    "transverse-function terms z_1i p_i h(β) of (25) that the controller never cancels; observed "
    "|τ̃_wv| ≈ 0.07, |τ̃_wr| up to ≈ 1.2 for t > 20 s, whatever the constant load. Theorem 1(iii) only "
    "promises a neighbourhood 'adjustable by ε_1, ε_2'; ε_2 merely reparametrises β and smaller ε_1 "
    "violates the bounds.",
)
def test_sway_yaw_observer_converges_to_constant_disturbance(constant_run):
    """Constant load: τ̂_wvr = ξ_2 + K_d2 z_3 (35) → τ̄_wvr = [(m33τ_wv − m23τ_wr)/m̄33, (m22τ_wr − m23τ_wv)/m̄33]
    to within 0.05 for t in [20, 40] s."""
    t, err = _errors(constant_run, CONSTANT.force)
    w = t >= 20.0
    assert np.abs(err[w, 1:]).max() < 5e-2


@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="DOUBT (design, not code): with τ_w = 0 on the paper scenario the MBC does not reach 20 s: the "
    "heading settles near ψ ≈ −π (e_3 ≈ −3.13, 0.07 rad from the −3.2 rad bound of (63)), z_23 and the "
    "yaw estimate drift, β escapes through the (1 + β²) gain of (39) and e_3 crosses −e_low3 at t ≈ 16.3 s.",
)
def test_sway_yaw_observer_converges_without_disturbance(calm_run):
    """τ_w = 0: all three estimates of (33), (35) are within 0.05 of 0 for t in [16, 20] s."""
    t, err = _errors(calm_run, (0.0, 0.0, 0.0))
    assert t[-1] >= 19.9
    w = t >= 16.0
    assert np.abs(err[w]).max() < 5e-2

"""The control laws produce exactly the paper's closed-loop error systems: (40)-(41) for MBC and
(59)-(60) for ANNC, evaluated at recorded samples with the *true* plant (1) in matrix form, with §5's
gains ("paper") and with non-default, pairwise distinct gains and another RBF layout ("custom").

At a sample the controller returns ``τ`` and ``β̇``; plugging them into ``ν̇ = M⁻¹(−Cν − Dν + τ + τ_w)``
gives ``ż_2 = ν̇ − α̇ − ∂h/∂β β̇`` (13), which must equal the right-hand sides of the paper.  Every
quantity here is recomputed from public functions, not read from the controller's internals."""

from __future__ import annotations

import numpy as np
import pytest

from baselines import ANNC, MBC
from baselines.rbf import rbf_features
from tests.baselines.conftest import CUSTOM_SNAPSHOTS, SNAPSHOTS, custom, paper
from tests.baselines.helpers import run, step_two, tau_bar
from usv_gym.dynamics import expanded_terms, vessel_acceleration
from usv_gym.params import PAPER_TABLE1


def _zdot(r, s, p):
    """``z_2`` (13), ``ż_2`` along the true plant, ``z_1 p``, ψ and τ̄_w at snapshot ``s``."""
    scen = r.scenario
    s2 = step_two(scen, s.t, s.eta, s.nu, s.x[0], p.k1, p.eps1, p.eps2, p.edge)
    assert not s2.vc.saturated.any()
    tau_w = s.dist.force(np.array([s.t]), np.array([s.t]))
    nudot = vessel_acceleration(s.nu[None], s.tau_cmd[None], tau_w, scen.vessel)[0]
    da = s2.vc.dalpha[0]
    zdot = np.array([
        nudot[0] - da[0],
        nudot[1] - da[1] - s2.tr.dh1[0] * s.beta_dot,
        nudot[2] - da[2] - s2.tr.dh2[0] * s.beta_dot,
    ])  # fmt: skip
    zp = (s2.vc.z1 * s2.vc.p)[0]
    return s2, zdot, zp, s.eta[2], tau_bar(scen.vessel, tau_w)[0]


def _close(lhs, rhs, terms):
    scale = 1.0 + max(float(np.max(np.abs(t))) for t in terms)
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-9 * scale)


CASES = [("paper", k) for k in SNAPSHOTS] + [("custom", k) for k in CUSTOM_SNAPSHOTS]


def _rollout(cls, which):
    return paper(cls) if which == "paper" else custom(cls)


@pytest.mark.parametrize("which,k", CASES)
def test_mbc_closed_loop_is_40_41(which, k):
    """MBC (37)-(39) + observers (33), (35) in the true plant give ż_21 = −k_31 z_21 − τ̃_wu − z_11p_1cψ −
    z_12p_2sψ (40) and ż_3 = −K_2 z_3 − τ̃_wvr + [z_11p_1sψ − z_12p_2cψ, −z_13p_3] (41), τ̃ = τ̂ − τ̄_w."""
    r = _rollout(MBC, which)
    s = r.snaps[k]
    p = r.ctrl.params
    s2, zdot, zp, psi, tb = _zdot(r, s, p)
    z = s2.z2[0]
    est = s.x[1:4] + np.array([p.kd1, *p.kd2]) * z  # τ̂_wu (33), τ̂_wvr (35)
    err = est - tb
    c, sn = np.cos(psi), np.sin(psi)
    cross = np.array([-zp[0] * c - zp[1] * sn, zp[0] * sn - zp[1] * c, -zp[2]])
    gains = np.array([p.k31, *p.k2])
    rhs = -gains * z - err + cross
    _close(zdot, rhs, [gains * z, err, cross, zdot])


@pytest.mark.parametrize("which,k", CASES)
def test_annc_closed_loop_is_59_60(which, k):
    """ANNC (55)-(57) + observers (51), (53) in the true plant give (59)-(60):
    ż_21 = −k_41 z_21 + W̃_1ᵀS_1 − k_wu d̃_wu − z_11p_1cψ − z_12p_2sψ and the z_3 analogue with K_5,
    K_wvr and [W̃_2ᵀS_2, W̃_3ᵀS_3]; with f = W*ᵀS + ϵ and d_w = K_w⁻¹(τ̄_w − ϵ) of (48)-(50) this is
    W̃ᵀS − K_w d̃ = ŴᵀS − f − K_w d̂ + τ̄_w, which needs no W*."""
    r = _rollout(ANNC, which)
    s = r.snaps[k]
    p = r.ctrl.params
    ctrl = r.ctrl
    s2, zdot, zp, psi, tb = _zdot(r, s, p)
    z = s2.z2[0]
    d_hat = s.x[1:4] + np.array([p.kd3, *p.kd4]) * z  # d̂_wu (51), d̂_wvr (53)
    S1 = rbf_features(s.nu[None, :1], ctrl.c1, p.u_width, factor=p.width_factor)[0]
    S2 = rbf_features(s.nu[None, 1:3], ctrl.c2, p.vr_width, factor=p.width_factor)[0]
    n1, n2 = len(S1), len(S2)
    w1, w2, w3 = s.x[4 : 4 + n1], s.x[4 + n1 : 4 + n1 + n2], s.x[4 + n1 + n2 :]
    nn = np.array([w1 @ S1, w2 @ S2, w3 @ S2])
    ex = expanded_terms(s.nu[None], r.scenario.vessel)
    f = np.array([ex.f_u[0], ex.f_v[0], ex.f_r[0]])  # the true damping of (12)
    kw = np.array([p.kwu, *p.kwvr])
    c, sn = np.cos(psi), np.sin(psi)
    cross = np.array([-zp[0] * c - zp[1] * sn, zp[0] * sn - zp[1] * c, -zp[2]])
    gains = np.array([p.k41, *p.k5])
    rhs = -gains * z + (nn - f) - kw * d_hat + tb + cross
    _close(zdot, rhs, [gains * z, nn, f, kw * d_hat, tb, cross, zdot])


def test_mbc_compensates_with_the_believed_damping():
    """With a damping mismatch (Scenario.nominal = vessel.scaled_damping(1.3)) MBC's f_u, f_v, f_r of (12)
    come from the believed model: (40)-(41) hold with the extra term f̂ − f (believed minus true damping)."""

    nominal = PAPER_TABLE1.scaled_damping(1.3)
    r = run(MBC, 120, nominal=nominal, snapshots=(60, 119))
    assert r.scenario.controller_model is nominal
    p = r.ctrl.params
    for s in r.snaps.values():
        s2, zdot, zp, psi, tb = _zdot(r, s, p)
        z = s2.z2[0]
        err = s.x[1:4] + np.array([p.kd1, *p.kd2]) * z - tb
        c, sn = np.cos(psi), np.sin(psi)
        cross = np.array([-zp[0] * c - zp[1] * sn, zp[0] * sn - zp[1] * c, -zp[2]])
        believed, true = expanded_terms(s.nu[None], nominal), expanded_terms(s.nu[None], r.scenario.vessel)
        mismatch = np.array([believed.f_u[0] - true.f_u[0], believed.f_v[0] - true.f_v[0],
                             believed.f_r[0] - true.f_r[0]])  # fmt: skip
        assert np.abs(mismatch).max() > 1e-3
        gains = np.array([p.k31, *p.k2])
        rhs = -gains * z - err + cross + mismatch
        _close(zdot, rhs, [gains * z, err, cross, zdot, mismatch])

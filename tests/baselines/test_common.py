"""Step 1 and the transverse functions, as pure mathematics: α̇ of (22)-(24) in closed form, h(β) of
(30), ∂h/∂β and det Q of (31), Q (28) and Q⁻¹ (32)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from baselines.common import q_inverse, q_matrix, transverse, virtual_control
from usv_gym.core import time_functions
from usv_gym.dynamics import rotation
from usv_gym.params import PAPER_TABLE1, SKJETNE_2004
from usv_gym.scenarios import get_scenario

P = PAPER_TABLE1
K1 = np.array([0.1, 0.4, 0.8])


def _random_states(rng, scenario, t, fraction=0.9):
    """η = η_d + e with e uniformly inside ``fraction`` of the band at ``t``, and random ν."""
    ref, b = time_functions([scenario], t)
    e = rng.uniform(-fraction * b.low, fraction * b.up)
    eta = ref.eta + e
    n = len(t)
    nu = np.column_stack([rng.uniform(-3.5, 3.5, n), rng.uniform(-1.5, 1.5, n), rng.uniform(-1.5, 1.5, n)])
    return eta, nu


def _alpha(scenario, eta, nu, t, k1=K1):
    ref, b = time_functions([scenario], t)
    return virtual_control(eta, nu, ref, b, k1)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_dalpha_is_the_directional_derivative_along_eta_dot(seed):
    """α̇ of virtual_control equals d/dδ α(η + J(ψ)ν δ, t + δ) at δ = 0 (total derivative of (22)-(24)): random
    states inside the band, on the line (t < t_c) and the ellipse (t > t_c) of §5."""
    rng = np.random.default_rng(seed)
    scen = get_scenario("paper")
    n = 400
    t = np.concatenate([rng.uniform(0.05, 9.9, n // 2), rng.uniform(10.1, 70.0, n // 2)])
    eta, nu = _random_states(rng, scen, t)
    k1 = rng.uniform(0.05, 2.0, 3)
    d = 1e-6
    deta = np.einsum("nij,nj->ni", rotation(eta[:, 2]), nu)  # η̇ = J(ψ) ν, eq. (1)
    plus = _alpha(scen, eta + d * deta, nu, t + d, k1).alpha
    minus = _alpha(scen, eta - d * deta, nu, t - d, k1).alpha
    fd = (plus - minus) / (2 * d)
    closed = _alpha(scen, eta, nu, t, k1).dalpha
    scale = np.abs(closed).max(axis=1, keepdims=True) + 1e-3
    assert np.all(np.abs(fd - closed) <= 1e-5 * scale)


def test_alpha_matches_22_to_24_written_out():
    """α_1 = cψ Ψ_1 + sψ Ψ_2, α_2 = −sψ Ψ_1 + cψ Ψ_2, α_3 = p_3⁻¹(−k_13 z_13 − l_3) + ψ̇_d with
    Ψ_i = p_i⁻¹(−k_1i z_1i − l_i) + η̇_di (22)-(24), from the barrier z, p, l of (10), (19), (20)."""
    rng = np.random.default_rng(5)
    scen = get_scenario("paper")
    t = rng.uniform(0.0, 60.0, 50)
    eta, nu = _random_states(rng, scen, t)
    ref, b = time_functions([scen], t)
    e = eta - ref.eta
    a, c = b.low + e, b.up - e
    z = 0.5 * np.log((b.low + e) / ((b.low / b.up) * (b.up - e)))  # (10), with e_low in the numerator
    p = 0.5 * (1 / a + 1 / c)  # (19)
    gdot_g = b.dlow / b.low - b.dup / b.up
    l = 0.5 * (b.dlow / a - b.dup / c - gdot_g)  # (20)
    Psi = (-K1 * z - l) / p + ref.deta
    cs, sn = np.cos(eta[:, 2]), np.sin(eta[:, 2])
    expected = np.column_stack([cs * Psi[:, 0] + sn * Psi[:, 1], -sn * Psi[:, 0] + cs * Psi[:, 1], Psi[:, 2]])
    vc = _alpha(scen, eta, nu, t)
    np.testing.assert_allclose(vc.alpha, expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(vc.z1, z, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(vc.p, p, rtol=1e-12)
    np.testing.assert_allclose(vc.l, l, rtol=1e-12, atol=1e-14)
    assert not vc.saturated.any()


# -- transverse functions and Q ------------------------------------------------------------------

betas = st.floats(min_value=-1e9, max_value=1e9, allow_nan=False, allow_infinity=False)
epss = st.floats(min_value=0.05, max_value=20.0)


@settings(max_examples=200, deadline=None)
@given(beta=betas, eps1=epss, eps2=epss)
@example(beta=0.0, eps1=6.0, eps2=4.0)
@example(beta=1e50, eps1=6.0, eps2=4.0)
@example(beta=-1e50, eps1=6.0, eps2=4.0)
@example(beta=1e-300, eps1=6.0, eps2=4.0)
def test_q_times_q_inverse_is_identity_and_det_is_31(beta, eps1, eps2):
    """Q (28) times the closed form Q⁻¹ (32) is I for any β (incl. |β| = 1e50), and
    det Q = ε_1 ε_2 / (m̄_33 (1 + β²)) > 0 (31).

    Q Q⁻¹ is what the loop uses (Q [τ_r, β̇]ᵀ = Q Q⁻¹ z̄ = z̄ in (41)); it is I to 1e-9 absolutely.
    Q⁻¹ Q is I up to the conditioning ‖Q⁻¹‖‖Q‖ ε (Q⁻¹ grows like β²)."""
    b = np.array([beta])
    tr = transverse(b, P, eps1, eps2)
    Q = q_matrix(tr, P)
    Qi = q_inverse(b, tr, P, eps1, eps2)
    np.testing.assert_allclose(Q[0] @ Qi[0], np.eye(2), atol=1e-9)
    cond = np.abs(Qi[0]).max() * np.abs(Q[0]).max()
    assert np.abs(Qi[0] @ Q[0] - np.eye(2)).max() <= 1e-12 * max(cond, 1.0)
    det = Q[0, 0, 0] * Q[0, 1, 1] - Q[0, 0, 1] * Q[0, 1, 0]
    expected = eps1 * eps2 / (P.mbar33 * (1.0 + beta * beta))
    assert det > 0
    assert det == pytest.approx(expected, rel=1e-9)


def test_q_matrix_entries_are_28():
    """Q = [[−m_23/m̄_33, −∂h_1/∂β], [m_22/m̄_33, −∂h_2/∂β]] (28), batched over β and over vessels."""
    beta = np.array([-3.0, -0.2, 0.0, 0.7, 12.0])
    for p in (PAPER_TABLE1, SKJETNE_2004):
        tr = transverse(beta, p, 6.0, 4.0)
        Q = q_matrix(tr, p)
        np.testing.assert_allclose(Q[:, 0, 0], -p.m23 / p.mbar33)
        np.testing.assert_allclose(Q[:, 1, 0], p.m22 / p.mbar33)
        np.testing.assert_allclose(Q[:, 0, 1], -tr.dh1)
        np.testing.assert_allclose(Q[:, 1, 1], -tr.dh2)


@settings(max_examples=150, deadline=None)
@given(beta=st.floats(min_value=-1e4, max_value=1e4), eps1=epss, eps2=st.floats(min_value=0.05, max_value=8.0))
@example(beta=0.0, eps1=6.0, eps2=4.0)
@example(beta=0.68, eps1=6.0, eps2=4.0)
def test_dh_dbeta_matches_finite_differences(beta, eps1, eps2):
    """∂h_1/∂β, ∂h_2/∂β of (31) equal central differences of h_1, h_2 of (30), and h̄_0 = ε_2 arctan β."""
    d = 1e-5 * max(1.0, abs(beta))
    tr = transverse(np.array([beta - d, beta, beta + d]), P, eps1, eps2)
    fd1 = (tr.h1[2] - tr.h1[0]) / (2 * d)
    fd2 = (tr.h2[2] - tr.h2[0]) / (2 * d)
    scale1 = eps1 * eps2 / (P.m22 * (1 + beta * beta))  # the largest ∂h_1/∂β can be at this β
    scale2 = eps1 * eps2 / (P.m23 * (1 + beta * beta))
    assert abs(tr.dh1[1] - fd1) <= 1e-6 * scale1 + 1e-12
    assert abs(tr.dh2[1] - fd2) <= 1e-6 * scale2 + 1e-12
    assert tr.h0[1] == pytest.approx(eps2 * math.atan(beta), rel=1e-14, abs=1e-300)


def test_transverse_functions_are_30():
    """h_1 = ε_1/(2m_22)(h̄_0 + sin h̄_0 cos h̄_0), h_2 = ε_1/(2m_23)(h̄_0 − sin h̄_0 cos h̄_0) (30); h(0) = 0."""
    beta = np.linspace(-5, 5, 41)
    tr = transverse(beta, P, 6.0, 4.0)
    h0 = 4.0 * np.arctan(beta)
    np.testing.assert_allclose(tr.h1, 6.0 / (2 * P.m22) * (h0 + np.sin(h0) * np.cos(h0)), rtol=1e-13)
    np.testing.assert_allclose(tr.h2, 6.0 / (2 * P.m23) * (h0 - np.sin(h0) * np.cos(h0)), rtol=1e-13, atol=1e-15)
    assert tr.h1[20] == 0.0 and tr.h2[20] == 0.0


@pytest.mark.parametrize("eps1,eps2", [(6.0, 4.0), (1.0, 1.0), (10.0, 0.3)])
def test_transverse_functions_are_bounded(eps1, eps2):
    """h_1, h_2 (30) are bounded for all β (|h_i| ≤ ε_1(ε_2π/2 + ½)/(2 m)), tend to the limits at
    h̄_0 = ±ε_2π/2 as |β| → ∞, and their derivatives (31) vanish there; everything stays finite."""
    beta = np.concatenate([-np.logspace(150, -3, 400), [0.0], np.logspace(-3, 150, 400)])
    tr = transverse(beta, P, eps1, eps2)
    for arr in tr:
        assert np.all(np.isfinite(arr))
    top = eps2 * math.pi / 2
    assert np.all(np.abs(tr.h1) <= eps1 / (2 * P.m22) * (top + 0.5) + 1e-12)
    assert np.all(np.abs(tr.h2) <= eps1 / (2 * P.m23) * (top + 0.5) + 1e-12)
    lim1 = eps1 / (2 * P.m22) * (top + math.sin(top) * math.cos(top))
    lim2 = eps1 / (2 * P.m23) * (top - math.sin(top) * math.cos(top))
    assert tr.h1[-1] == pytest.approx(lim1, rel=1e-12) and tr.h1[0] == pytest.approx(-lim1, rel=1e-12)
    assert tr.h2[-1] == pytest.approx(lim2, rel=1e-12) and tr.h2[0] == pytest.approx(-lim2, rel=1e-12)
    assert abs(tr.dh1[-1]) < 1e-200 and abs(tr.dh2[-1]) < 1e-200

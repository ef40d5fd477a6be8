"""Physics of the CyberShip II model: eq. (1), its expansion (11)-(12), Table 1 and the RK4 plant."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from usv_gym.disturbances import DisturbanceState, PaperDisturbance, fill_state
from usv_gym.dynamics import (
    coriolis_matrix,
    damping_matrix,
    expanded_terms,
    kinetic_energy,
    mass_matrix,
    rk4_period,
    rotation,
    vessel_acceleration,
)
from usv_gym.params import N_PACKED, PAPER_TABLE1, SKJETNE_2004, VESSELS, VesselParams

#: A variant with a nonzero sway-yaw added mass, so that every m23 path of the code is exercised.
COUPLED = dataclasses.replace(PAPER_TABLE1, Y_rdot=-0.3, N_vdot=-0.3)
PARAM_SETS = pytest.mark.parametrize("p", [PAPER_TABLE1, SKJETNE_2004, COUPLED], ids=["paper", "skjetne", "coupled"])


def _random_nu(rng: np.random.Generator, n: int, scale: float = 2.0) -> np.ndarray:
    return rng.uniform(-scale, scale, (n, 3))


def _paper_disturbance(p: VesselParams, n: int = 1) -> DisturbanceState:
    st_ = DisturbanceState.zeros(n)
    for i in range(n):
        fill_state(PaperDisturbance(), st_, i, np.random.default_rng(0), p, 0.02)
    return st_


def _matrix_form_rhs(p: VesselParams, tau: np.ndarray, dist: DisturbanceState):
    """``[η̇, ν̇]`` of eq. (1) in matrix form, for scipy (one vehicle, time-only disturbance)."""

    def rhs(t, x):
        eta, nu = x[:3], x[3:][None, :]
        tau_w = dist.force(np.array([t]), np.array([t]))
        nudot = vessel_acceleration(nu, tau[None, :], tau_w, p)[0]
        return np.concatenate([rotation(np.array([eta[2]]))[0] @ nu[0], nudot])

    return rhs


# -- Table 1 and eq. (1) -----------------------------------------------------------------------


def test_table1_derived_inertia():
    """Table 1 gives m11 = 25.8, m22 = 33.8, m23 = m32 = 1.0948, m33 = 2.76 in eq. (1)."""
    p = PAPER_TABLE1
    assert p.m11 == pytest.approx(25.8, abs=1e-12)
    assert p.m22 == pytest.approx(33.8, abs=1e-12)
    assert p.m23 == pytest.approx(1.0948, abs=1e-12)
    assert p.m33 == pytest.approx(2.76, abs=1e-12)
    assert p.mbar33 == pytest.approx(33.8 * 2.76 - 1.0948**2, abs=1e-12)
    M = mass_matrix(p)
    np.testing.assert_allclose(M, [[25.8, 0, 0], [0, 33.8, 1.0948], [0, 1.0948, 2.76]], atol=1e-12)


def test_packed_layout_matches_fields():
    """The packed vector the kernel reads holds m11..m33 of (1) then the d_ij coefficients, in order."""
    p = COUPLED
    P = p.packed()
    assert P.shape == (N_PACKED,) and P.dtype == np.float64
    names = ["X_u", "X_uu", "X_uuu", "Y_v", "Y_vv", "Y_rv", "Y_r", "Y_vr", "Y_rr",
             "N_v", "N_vv", "N_rv", "N_r", "N_vr", "N_rr"]  # fmt: skip
    np.testing.assert_array_equal(P, [p.m11, p.m22, p.m23, p.m33] + [getattr(p, n) for n in names])


@PARAM_SETS
def test_mass_matrix_symmetric_positive_definite(p):
    """M = Mᵀ > 0 as eq. (1) requires, for each parameter set."""
    M = mass_matrix(p)
    np.testing.assert_array_equal(M, M.T)
    assert np.all(np.linalg.eigvalsh(M) > 0)
    np.linalg.cholesky(M)


@PARAM_SETS
def test_coriolis_skew_symmetric_and_workless(p):
    """C(ν) of eq. (1) is skew-symmetric, so νᵀC(ν)ν = 0 for every ν (Coriolis forces do no work)."""
    nu = _random_nu(np.random.default_rng(1), 200, 5.0)
    C = coriolis_matrix(nu, p)
    np.testing.assert_allclose(C, -C.transpose(0, 2, 1), atol=0)
    work = np.einsum("ni,nij,nj->n", nu, C, nu)
    np.testing.assert_allclose(work, 0.0, atol=1e-11)


def test_rotation_is_orthonormal():
    """J(ψ) of eq. (1) is a rotation: JᵀJ = I, det J = 1, and it rotates body surge onto heading ψ."""
    psi = np.linspace(-7, 7, 50)
    J = rotation(psi)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", J, J), np.broadcast_to(np.eye(3), J.shape), atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(J), 1.0, atol=1e-14)
    np.testing.assert_allclose(J[:, :2, 0], np.stack([np.cos(psi), np.sin(psi)], 1), atol=1e-15)


def test_damping_symmetric_part_paper_definite_skjetne_indefinite():
    """At low speed sym(D(ν)) of eq. (1) is positive definite for Table 1, indefinite for Skjetne 2004."""
    g = np.linspace(-0.5, 0.5, 11)
    nu = np.stack([a.ravel() for a in np.meshgrid(g, g, g, indexing="ij")], 1)
    for p, definite in ((PAPER_TABLE1, True), (SKJETNE_2004, False)):
        D = damping_matrix(nu, p)
        eig = np.linalg.eigvalsh(0.5 * (D + D.transpose(0, 2, 1)))
        if definite:
            assert eig.min() > 0.5
        else:
            assert eig.min() < -1.0  # e.g. at rest: d23 = 7.25 against d32 = -0.0313
    D0 = damping_matrix(np.zeros((1, 3)), SKJETNE_2004)[0]
    assert np.linalg.eigvalsh(0.5 * (D0 + D0.T)).min() < 0
    assert set(VESSELS) == {"paper", "skjetne2004"} and VESSELS["paper"] is PAPER_TABLE1


def test_skjetne_set_can_gain_energy_without_input():
    """With Skjetne 2004 there are states where d(½νᵀMν)/dt = -νᵀD(ν)ν > 0 with τ = τ_w = 0 (eq. (1))."""
    nu = np.array([[0.0, 0.1, -0.1]])
    nudot = vessel_acceleration(nu, np.zeros((1, 2)), np.zeros((1, 3)), SKJETNE_2004)
    power = float(nu[0] @ mass_matrix(SKJETNE_2004) @ nudot[0])
    assert power > 0
    D = damping_matrix(nu, SKJETNE_2004)[0]
    assert power == pytest.approx(-nu[0] @ D @ nu[0], rel=1e-12)


# -- the expanded form (11)-(12) ------------------------------------------------------------------


def _expanded_acceleration(nu, tau, tau_w, p):
    """ν̇ written out as (11) with φ and f from (12) and the τ̄_w of (11)."""
    x = expanded_terms(nu, p)
    mb = p.mbar33
    twu = tau_w[:, 0] / p.m11
    twv = (p.m33 * tau_w[:, 1] - p.m23 * tau_w[:, 2]) / mb
    twr = (p.m22 * tau_w[:, 2] - p.m23 * tau_w[:, 1]) / mb
    return np.stack(
        [
            x.phi_u - x.f_u + tau[:, 0] / p.m11 + twu,
            x.phi_v - x.f_v - p.m23 / mb * tau[:, 1] + twv,
            x.phi_r - x.f_r + p.m22 / mb * tau[:, 1] + twr,
        ],
        1,
    )


@PARAM_SETS
def test_expanded_form_equals_matrix_form(p):
    """The expansion (11)-(12) equals M⁻¹(-Cν - Dν + τ + τ_w) of eq. (1) on random states."""
    rng = np.random.default_rng(2)
    nu = _random_nu(rng, 500, 3.0)
    tau = rng.uniform(-50, 50, (500, 2))
    tau_w = rng.uniform(-30, 30, (500, 3))
    np.testing.assert_allclose(
        _expanded_acceleration(nu, tau, tau_w, p), vessel_acceleration(nu, tau, tau_w, p), rtol=1e-10, atol=1e-10
    )


@settings(max_examples=60, deadline=None)
@given(
    nu=st.lists(st.floats(-4, 4), min_size=3, max_size=3),
    tau=st.lists(st.floats(-100, 100), min_size=2, max_size=2),
)
def test_expanded_form_equals_matrix_form_property(nu, tau):
    """For any ν, τ the expansion (11)-(12) and the matrix form (1) agree (including the |·| kinks)."""
    nu_a, tau_a, tw = np.array([nu]), np.array([tau]), np.array([[1.0, -2.0, 0.5]])
    np.testing.assert_allclose(
        _expanded_acceleration(nu_a, tau_a, tw, PAPER_TABLE1),
        vessel_acceleration(nu_a, tau_a, tw, PAPER_TABLE1),
        rtol=1e-10,
        atol=1e-10,
    )


def test_sway_force_is_not_actuated():
    """τ = [τ_u, 0, τ_r]ᵀ in (1): τ_u moves only u̇; τ_r enters v̇ as -m23/m̄33 and ṙ as m22/m̄33 (11)."""
    p = COUPLED
    nu = np.array([[0.7, -0.2, 0.1]])
    z = np.zeros((1, 3))
    base = vessel_acceleration(nu, np.zeros((1, 2)), z, p)
    du = vessel_acceleration(nu, np.array([[1.0, 0.0]]), z, p) - base
    dr = vessel_acceleration(nu, np.array([[0.0, 1.0]]), z, p) - base
    np.testing.assert_allclose(du[0], [1 / p.m11, 0, 0], atol=1e-14)
    np.testing.assert_allclose(dr[0], [0, -p.m23 / p.mbar33, p.m22 / p.mbar33], atol=1e-14)


# -- energy ---------------------------------------------------------------------------------------


def test_kinetic_energy_decays_without_input():
    """With τ = τ_w = 0, ½νᵀMν decays monotonically for Table 1: dE/dt = -νᵀDν < 0 since νᵀCν = 0 (eq. 1)."""
    p = PAPER_TABLE1
    rng = np.random.default_rng(3)
    n = 64
    nu = rng.uniform(-1.5, 1.5, (n, 3))  # the box where sym(D) is positive definite (see test above)
    eta = rng.uniform(-5, 5, (n, 3))
    P = np.repeat(p.packed()[None], n, 0)
    dist = DisturbanceState.zeros(n)
    tau = np.zeros((n, 2))
    energy = [kinetic_energy(nu, p)]
    h = 0.05
    for k in range(400):  # 20 s
        eta, nu = rk4_period(eta, nu, tau, np.full(n, k * h), h, 2, P, dist)
        energy.append(kinetic_energy(nu, p))
    energy = np.array(energy)
    assert np.all(np.diff(energy, axis=0) <= 1e-12 * energy[:-1])
    assert np.all(energy[-1] < 0.5 * energy[0])
    np.testing.assert_allclose(kinetic_energy(np.array([[1.0, 0.0, 0.0]]), p), [0.5 * 25.8])


# -- the compiled RK4 kernel ------------------------------------------------------------------------


@PARAM_SETS
def test_kernel_derivative_matches_matrix_form(p):
    """One tiny RK4 step of the compiled kernel moves (η, ν) by h·(J(ψ)ν, ν̇) of eq. (1), ν̇ from the matrix form."""
    rng = np.random.default_rng(4)
    n = 50
    eta = rng.uniform(-3, 3, (n, 3))
    nu = _random_nu(rng, n, 2.0)
    tau = rng.uniform(-40, 40, (n, 2))
    t0 = rng.uniform(0, 50, n)
    dist = _paper_disturbance(p, n)
    P = np.repeat(p.packed()[None], n, 0)

    def quotient(h):
        eta1, nu1 = rk4_period(eta, nu, tau, t0, h, 1, P, dist)
        return (eta1 - eta) / h, (nu1 - nu) / h

    # Richardson: 2 D(h/2) - D(h) = x'(t0) + O(h^2) for the difference quotient D.
    h = 1e-5
    (de1, dn1), (de2, dn2) = quotient(h), quotient(h / 2)
    nudot = vessel_acceleration(nu, tau, dist.force(t0, t0), p)
    etadot = np.einsum("nij,nj->ni", rotation(eta[:, 2]), nu)
    np.testing.assert_allclose(2 * dn2 - dn1, nudot, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(2 * de2 - de1, etadot, rtol=1e-7, atol=1e-7)


def test_rk4_period_does_not_modify_inputs_and_batches_independently():
    """rk4_period returns copies, and vehicle i's result does not depend on the others in the batch."""
    p = PAPER_TABLE1
    rng = np.random.default_rng(5)
    eta, nu, tau = rng.normal(size=(3, 3)), rng.normal(size=(3, 3)), rng.normal(size=(3, 2))
    eta0, nu0 = eta.copy(), nu.copy()
    dist = _paper_disturbance(p, 3)
    P = np.repeat(p.packed()[None], 3, 0)
    e_all, v_all = rk4_period(eta, nu, tau, np.zeros(3), 0.1, 4, P, dist)
    np.testing.assert_array_equal(eta, eta0)
    np.testing.assert_array_equal(nu, nu0)
    d1 = _paper_disturbance(p, 1)
    e1, v1 = rk4_period(eta[1:2], nu[1:2], tau[1:2], np.zeros(1), 0.1, 4, P[1:2], d1)
    np.testing.assert_array_equal(e_all[1:2], e1)
    np.testing.assert_array_equal(v_all[1:2], v1)


#: A state and input that keep u, v, r > 0 over [0, 1] s under the paper disturbance (no |·| kinks).
_CONV_ETA = np.array([[0.0, 0.0, 0.3]])
_CONV_NU = np.array([[1.2, 0.5, 0.3]])
_CONV_TAU = np.array([[20.0, 5.0]])


def test_rk4_matches_scipy_on_matrix_form():
    """The kernel's RK4 over 1 s equals scipy's DOP853 on the matrix form (1) with the §5 disturbance."""
    p = PAPER_TABLE1
    dist = _paper_disturbance(p)
    x0 = np.concatenate([_CONV_ETA[0], _CONV_NU[0]])
    sol = solve_ivp(_matrix_form_rhs(p, _CONV_TAU[0], dist), (0.0, 1.0), x0, method="DOP853", rtol=1e-12, atol=1e-12)
    ref = sol.y[:, -1]
    eta, nu = rk4_period(_CONV_ETA, _CONV_NU, _CONV_TAU, np.zeros(1), 1.0, 200, p.packed()[None], dist)
    np.testing.assert_allclose(np.concatenate([eta[0], nu[0]]), ref, rtol=0, atol=1e-9)


def test_rk4_fourth_order_convergence():
    """Halving the RK4 step divides the error by ≈16: observed order in [3.5, 4.5] with the §5 load on.

    A load frozen over a substep would give order 1, so this also shows τ_w(t) is evaluated in every stage.
    """
    p = PAPER_TABLE1
    dist = _paper_disturbance(p)
    P = p.packed()[None]
    # The trajectory stays away from u, v, r = 0 (|·| in D(ν) is not smooth there).
    e, v = _CONV_ETA.copy(), _CONV_NU.copy()
    for k in range(200):
        e, v = rk4_period(e, v, _CONV_TAU, np.array([k * 0.005]), 0.005, 1, P, dist)
        assert np.all(v > 0.2)
    x0 = np.concatenate([_CONV_ETA[0], _CONV_NU[0]])
    ref = solve_ivp(_matrix_form_rhs(p, _CONV_TAU[0], dist), (0.0, 1.0), x0, method="DOP853", rtol=1e-13, atol=1e-13)
    ref = ref.y[:, -1]
    errs = []
    for n in (4, 8, 16, 32):
        eta, nu = rk4_period(_CONV_ETA, _CONV_NU, _CONV_TAU, np.zeros(1), 1.0, n, P, dist)
        errs.append(np.max(np.abs(np.concatenate([eta[0], nu[0]]) - ref)))
    order = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((order >= 3.5) & (order <= 4.5)), (errs, order)

"""ANNC's period advance through the reduced state (``baselines.kernels.annc_advance``): over a
period the RBF features are frozen, so the adaptation law (58) is linear in the weights with
coefficients common to every node, ``Ŵ_i(t) = A_i(t) Ŵ_i(t_0) + B_i(t) S_i``; RK4 is linear, so
the reduced RK4 must give the numbers of RK4 on the full state (``annc_deriv``, node by node) to
rounding, on real closed-loop samples of both the paper's and the lab's scenario."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import usv_gym  # noqa: F401
from baselines import ANNC
from baselines import kernels as BK


def _full_rk4(x, T, M, q, n1, n2, tu, tr, h, substeps):
    """RK4 on the full ANNC state, node by node (the reference form)."""
    x = x.copy()
    nx = x.shape[0]
    k = [np.empty(nx) for _ in range(4)]
    lw, sc, Qi = np.empty(13), np.empty(7), np.empty((2, 2))
    dt = h / substeps
    for _ in range(substeps):
        BK.annc_deriv(x, T, M, q, n1, n2, tu, tr, k[0], lw, sc, Qi)
        BK.annc_deriv(x + 0.5 * dt * k[0], T, M, q, n1, n2, tu, tr, k[1], lw, sc, Qi)
        BK.annc_deriv(x + 0.5 * dt * k[1], T, M, q, n1, n2, tu, tr, k[2], lw, sc, Qi)
        BK.annc_deriv(x + dt * k[2], T, M, q, n1, n2, tu, tr, k[3], lw, sc, Qi)
        x += dt / 6.0 * (k[0] + 2.0 * k[1] + 2.0 * k[2] + k[3])
    return x


def _samples(scenario: str, steps: int):
    """(x, T, M) of vehicle 0 at every controller sample of a closed loop."""
    env = gym.make("UnderactuatedUSV-v0", scenario=scenario, terminate_on_violation=False)
    ctrl = ANNC(env)
    obs, _ = env.reset(seed=1_000_000_000)
    out = []
    for _ in range(steps):
        a, _ = ctrl.predict(obs)
        nx = ctrl.x0.shape[0]
        Z = ctrl.Z[0]
        out.append((Z[BK.Z_STATE : BK.Z_STATE + nx].copy(), Z[BK.Z_STATE + nx :].copy(),
                    ctrl.C[0, BK.C_M : BK.C_M_END].copy()))  # fmt: skip
        obs, *_ = env.step(a)
    return ctrl, out


@pytest.mark.parametrize("scenario", ["paper", "cybership-lab"])
def test_reduced_advance_is_the_full_rk4(scenario):
    ctrl, samples = _samples(scenario, 60)
    n1, n2 = ctrl.c1.shape[0], ctrl.c2.shape[0]
    rng = np.random.default_rng(3)
    scale = ctrl.C[0, BK.C_SCALE : BK.C_SCALE + 2]
    checked = 0
    for x, T, M in samples[5::6]:
        if not np.isfinite(T).all():  # a sample outside the band (the barrier is undefined there)
            continue
        # the weights after a few periods are small; random ones make the weight terms count
        x = x.copy()
        x[4:] += rng.normal(0.0, 0.05, x.shape[0] - 4)
        for substeps in (1, 4):
            tu, tr = scale * rng.uniform(-1.0, 1.0, 2)  # any force inside the actuator's range
            h = 0.1
            want = _full_rk4(x, T, M, ctrl.q, n1, n2, tu, tr, h, substeps)
            got = x.copy()
            BK.annc_advance(got, T, M, ctrl.q, n1, n2, tu, tr, h, substeps)
            if not np.isfinite(want).all():  # the full form overflows (ANNC is unstable on the lab ship)
                assert not np.isfinite(got).all()  # and so does the reduced one
                continue
            np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-12 * (1.0 + np.abs(want).max()))
            assert not np.allclose(got, x)  # it advanced
            checked += 1
    assert checked >= (20 if scenario == "paper" else 6)  # every paper sample; the lab ship overflows often


def test_reduced_rates_are_the_full_rates_projected():
    """``annc_deriv_reduced`` at ``A_i = 1, B_i = 0`` gives the full ``annc_deriv``'s ``ẋ`` for
    ``β, ξ`` and ``Ŵ_iᵀS_i``'s rate as ``Ṗ_i`` (``Ḃ_i Q_i + Ȧ_i P_i``); the stage in registers
    used by the advance gives the same rates at any ``y``."""
    ctrl, samples = _samples("paper", 30)
    n1, n2 = ctrl.c1.shape[0], ctrl.c2.shape[0]
    rng = np.random.default_rng(5)
    lw, sc, Qi = np.empty(13), np.empty(7), np.empty((2, 2))
    for x, T, M in samples[4::5]:
        x = x.copy()
        x[4:] += rng.normal(0.0, 0.05, x.shape[0] - 4)
        tu, tr = 40.0 * rng.uniform(-1.0, 1.0, 2)
        S1, S2 = T[BK.N_TERMS : BK.N_TERMS + n1], T[BK.N_TERMS + n1 : BK.N_TERMS + n1 + n2]
        w1, w2, w3 = x[4 : 4 + n1], x[4 + n1 : 4 + n1 + n2], x[4 + n1 + n2 :]
        P = np.array([w1 @ S1, w2 @ S2, w3 @ S2])
        Q = np.array([S1 @ S1, S2 @ S2, S2 @ S2])
        dx = np.empty_like(x)
        BK.annc_deriv(x, T, M, ctrl.q, n1, n2, tu, tr, dx, lw, sc, Qi)
        y = np.r_[x[:4], 1.0, 0.0, 1.0, 0.0, 1.0, 0.0]
        dy = np.empty(BK.ANNC_REDUCED)
        BK.annc_deriv_reduced(y, T, M, ctrl.q, P, Q, tu, tr, dy, lw, sc, Qi)
        np.testing.assert_allclose(dy[:4], dx[:4], rtol=1e-12, atol=1e-12)
        dP = [dx[4 : 4 + n1] @ S1, dx[4 + n1 : 4 + n1 + n2] @ S2, dx[4 + n1 + n2 :] @ S2]
        np.testing.assert_allclose(dy[[4, 6, 8]] * P + dy[[5, 7, 9]] * Q, dP, rtol=1e-10, atol=1e-12)
        y = y + rng.normal(0.0, 0.1, y.shape)  # any reduced state: the register stage agrees
        BK.annc_deriv_reduced(y, T, M, ctrl.q, P, Q, tu, tr, dy, lw, sc, Qi)
        k = BK._annc_period_factors(T, M, ctrl.q, tu, tr)
        got = BK._annc_stage(tuple(y), ctrl.q, k, P[0], P[1], P[2], Q[0], Q[1])
        np.testing.assert_allclose(np.array(got), dy, rtol=1e-12, atol=1e-12 * (1.0 + np.abs(dy).max()))


def test_two_vehicles_advanced_together_are_each_advanced_alone():
    """``annc_advance_pair`` gives each vehicle exactly the numbers of ``annc_advance`` (the
    pairing only interleaves two independent chains of operations)."""
    ctrl, samples = _samples("paper", 24)
    n1, n2 = ctrl.c1.shape[0], ctrl.c2.shape[0]
    rng = np.random.default_rng(11)
    (x, Tx, Mx), (z, Tz, Mz) = samples[7], samples[19]
    x, z = x + np.r_[0.0, 0.0, 0.0, 0.0, rng.normal(0.0, 0.05, x.shape[0] - 4)], z.copy()
    taux, tauz = np.array([120.0, -8.0]), np.array([-40.0, 3.0])
    want_x, want_z = x.copy(), z.copy()
    BK.annc_advance(want_x, Tx, Mx, ctrl.q, n1, n2, taux[0], taux[1], 0.1, 4)
    BK.annc_advance(want_z, Tz, Mz, ctrl.q, n1, n2, tauz[0], tauz[1], 0.08, 4)
    BK.annc_advance_pair(x, z, Tx, Tz, Mx, Mz, ctrl.q, n1, n2, taux, tauz, 0.1, 0.08, 4)
    np.testing.assert_array_equal(x, want_x)
    np.testing.assert_array_equal(z, want_z)

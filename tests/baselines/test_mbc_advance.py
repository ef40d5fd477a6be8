"""The MBC state's sampled-data RK4 in registers is the RK4 of its rates (39), (33), (35), float for float."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import usv_gym
from baselines import kernels as BK
from baselines.closed_loop import ClosedLoop


def _rk4_of_rates(x, T, M, q, tau_u, tau_r, h, substeps):
    """The plain RK4 of ``mbc_rates`` (the reference form: every factor recomputed in every stage)."""
    dt = h / substeps
    x0, x1, x2, x3 = x
    for _ in range(substeps):
        a = BK.mbc_rates(x0, x1, x2, x3, T, M, q, tau_u, tau_r)
        b = BK.mbc_rates(x0 + 0.5 * dt * a[0], x1 + 0.5 * dt * a[1], x2 + 0.5 * dt * a[2], x3 + 0.5 * dt * a[3],
                         T, M, q, tau_u, tau_r)  # fmt: skip
        c = BK.mbc_rates(x0 + 0.5 * dt * b[0], x1 + 0.5 * dt * b[1], x2 + 0.5 * dt * b[2], x3 + 0.5 * dt * b[3],
                         T, M, q, tau_u, tau_r)  # fmt: skip
        d = BK.mbc_rates(x0 + dt * c[0], x1 + dt * c[1], x2 + dt * c[2], x3 + dt * c[3], T, M, q, tau_u, tau_r)
        x0 += dt / 6.0 * (a[0] + 2.0 * b[0] + 2.0 * c[0] + d[0])
        x1 += dt / 6.0 * (a[1] + 2.0 * b[1] + 2.0 * c[1] + d[1])
        x2 += dt / 6.0 * (a[2] + 2.0 * b[2] + 2.0 * c[2] + d[2])
        x3 += dt / 6.0 * (a[3] + 2.0 * b[3] + 2.0 * c[3] + d[3])
    return np.array([x0, x1, x2, x3])


def test_mbc_advance_and_pair_equal_rk4_of_rates():
    """mbc_advance (period factors hoisted) and mbc_advance_pair (two vehicles interleaved) give
    bit for bit the RK4 of mbc_rates, on samples of a real closed loop perturbed at random."""
    venv = gym.make_vec(usv_gym.ENV_ID, num_envs=4, vectorization_mode="vector_entry_point")
    loop = ClosedLoop(venv, "mbc")
    loop.reset(seed=3)
    for _ in range(30):
        loop.step()
    c = loop.controller
    rng = np.random.default_rng(0)
    for _ in range(40):
        i, j = rng.integers(0, 4, 2)
        xs = [c.state[k] + rng.normal(0.0, 0.5, 4) for k in (i, j)]
        Ts = [c.terms[k] * (1.0 + rng.normal(0.0, 0.1, c.terms.shape[1])) for k in (i, j)]
        taus = [rng.normal(0.0, 5.0, 2) for _ in range(2)]
        hs = [0.02, rng.uniform(0.005, 0.05)]
        substeps = int(rng.integers(1, 5))
        want = [_rk4_of_rates(xs[k], Ts[k], c.M[(i, j)[k]], c.q, *taus[k], hs[k], substeps) for k in (0, 1)]
        got = xs[0].copy()
        BK.mbc_advance(got, Ts[0], c.M[i], c.q, taus[0][0], taus[0][1], hs[0], substeps)
        np.testing.assert_array_equal(got, want[0])
        gx, gy = xs[0].copy(), xs[1].copy()
        BK.mbc_advance_pair(gx, gy, Ts[0], Ts[1], c.M[i], c.M[j], c.q, taus[0], taus[1], hs[0], hs[1], substeps)
        np.testing.assert_array_equal(gx, want[0])
        np.testing.assert_array_equal(gy, want[1])

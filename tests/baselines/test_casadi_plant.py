"""The CasADi form of the plant equals the compiled plant (eq. (1), the disturbance forms, RK4)."""

from __future__ import annotations

import numpy as np
import pytest

ca = pytest.importorskip("casadi")

from baselines.mpc import plant as cp  # noqa: E402
from usv_gym.disturbances import (  # noqa: E402
    ConstantDisturbance,
    DisturbanceState,
    GaussMarkovDisturbance,
    NoDisturbance,
    PaperDisturbance,
    WaveDisturbance,
    disturbance_force,
    disturbance_kinds,
    fill_state,
)
from usv_gym.dynamics import plant_kernel, vessel_rates  # noqa: E402
from usv_gym.params import PAPER_TABLE1, SKJETNE_2004  # noqa: E402

DISTURBANCES = [
    NoDisturbance(),
    PaperDisturbance(),
    PaperDisturbance(scale=4.0),
    ConstantDisturbance(force=(1.0, -2.0, 0.3)),
    GaussMarkovDisturbance(mean=(0.2, 0.1, 0.0)),
    WaveDisturbance(n_components=8),
]


def _random_state(rng: np.random.Generator) -> np.ndarray:
    return np.concatenate([rng.uniform(-20, 20, 2), rng.uniform(-4, 4, 1), rng.uniform(-2, 2, 3)])


def _dist_state(d, rng, n_draws: int = 0) -> DisturbanceState:
    st = DisturbanceState.zeros(1)
    fill_state(d, st, 0, rng, PAPER_TABLE1, 0.02)
    return st


@pytest.mark.parametrize("vessel", [PAPER_TABLE1, SKJETNE_2004], ids=["paper", "skjetne2004"])
def test_state_derivative_equals_compiled(vessel):
    """Eq. (1) as CasADi equals the compiled right-hand side at random states, inputs, loads."""
    rng = np.random.default_rng(0)
    P = vessel.packed()
    for _ in range(200):
        x = _random_state(rng)
        tau = rng.uniform(-300, 300, 2)
        tw = rng.uniform(-50, 50, 3)
        out = np.array(vessel_rates(x[2], x[3], x[4], x[5], tau[0], tau[1], tw[0], tw[1], tw[2], P))
        sym = np.asarray(ca.DM(cp.state_derivative(ca.DM(x), ca.DM(tau), ca.DM(tw), P))).ravel()
        np.testing.assert_allclose(sym, out, rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize("dist", DISTURBANCES, ids=lambda d: f"{d.name}-{d.scale:g}")
def test_disturbance_equals_compiled(dist):
    """The packed parametric load τ_w(t) equals usv_gym's compiled evaluation at random times."""
    rng = np.random.default_rng(1)
    st = _dist_state(dist, rng)
    D = cp.pack_disturbance(st, 0)
    assert D.shape == (cp.N_DIST,)
    for _ in range(50):
        t = float(rng.uniform(0, 100))
        s = float(rng.uniform(0, 2))
        out = np.empty(3)
        disturbance_force(out, 0, t, s, st.G, st.c, st.amp, st.omega, st.phase, st.gm_T, st.gm_b, st.gm_w)
        sym = np.asarray(ca.DM(cp.disturbance(t, s, D))).ravel()
        np.testing.assert_allclose(sym, out, rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize("dist", DISTURBANCES, ids=lambda d: f"{d.name}-{d.scale:g}")
@pytest.mark.parametrize("substeps", [1, 4])
def test_period_equals_compiled_plant(dist, substeps):
    """One control period (RK4, τ held, τ_w in every stage) equals the compiled plant kernel, both
    with the symbolic disturbance and with the disturbance sampled at the stage times."""
    rng = np.random.default_rng(2)
    st = _dist_state(dist, rng)
    h = 0.1
    F = cp.period_function(h, substeps, sampled=False)
    Fs = cp.period_function(h, substeps, sampled=True)
    D = cp.pack_disturbance(st, 0)
    offsets = cp.stage_offsets(h, substeps)
    for _ in range(20):
        x = _random_state(rng)
        tau = rng.uniform(-200, 200, 2)
        t0 = float(rng.uniform(0, 50))
        eta, nu = x[None, :3].copy(), x[None, 3:].copy()
        dk, slots = disturbance_kinds(st)
        plant_kernel(eta, nu, tau[None], np.array([t0]), h, substeps, PAPER_TABLE1.packed()[None], dk, slots,
                     st.G, st.c, st.amp, st.omega, st.phase, st.gm_T, st.gm_b, st.gm_w)  # fmt: skip
        ref = np.concatenate([eta[0], nu[0]])
        sym = np.asarray(F(x, tau, t0, PAPER_TABLE1.packed(), D)).ravel()
        np.testing.assert_allclose(sym, ref, rtol=1e-12, atol=1e-12)
        TW = np.stack([st.force(np.array([t0 + o]), np.array([t0]))[0] for o in offsets], axis=1)
        sampled = np.asarray(Fs(x, tau, PAPER_TABLE1.packed(), TW)).ravel()
        np.testing.assert_allclose(sampled, ref, rtol=1e-12, atol=1e-12)


def test_whole_episode_matches_env():
    """Chained periods of the CasADi plant follow the env's true state over 2 s of the paper
    scenario under a varying input (the Gauss-Markov-free case, so no random draws)."""
    import gymnasium as gym

    import usv_gym  # noqa: F401

    env = gym.make("UnderactuatedUSV-v0", scenario="paper", disturbance=WaveDisturbance(), terminate_on_violation=False)
    env.reset(seed=3)
    eng = env.unwrapped.engine
    sc = env.unwrapped.scenario
    F = cp.period_function(sc.dt, sc.substeps, sampled=False)
    D = cp.pack_disturbance(eng.dist, 0)
    x = np.concatenate([eng.eta[0], eng.nu[0]])
    rng = np.random.default_rng(4)
    for k in range(100):
        a = rng.uniform(-0.2, 0.2, 2)
        tau = a * np.asarray(sc.actuator.scale)
        x = np.asarray(F(x, tau, k * sc.dt, sc.vessel.packed(), D)).ravel()
        env.step(a)
        np.testing.assert_allclose(x, np.concatenate([eng.eta[0], eng.nu[0]]), rtol=1e-11, atol=1e-11)

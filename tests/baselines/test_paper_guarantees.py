"""Theorems 1 and 2 on the paper scenario of §5 (80 s, the registered horizon): the errors never leave
the bounds (63) and reach the steady-state band; and where the guarantee does not hold."""

from __future__ import annotations

import numpy as np
import pytest

import usv_gym
from baselines import ANNC, MBC, ANNCParams, MBCParams
from baselines.common import virtual_control
from tests.baselines.conftest import PAPER_STEPS, paper
from tests.baselines.helpers import run
from usv_gym.core import time_functions
from usv_gym.scenarios import get_scenario


def test_prescribed_bounds_never_violated(paper_rollout):
    """Theorem 1(ii)/2(ii): −e_low_i(t) < e_i(t) < e_up_i(t) for all t (63): no violation flag and a
    positive margin at every one of the 4000 samples, and the episode runs to its horizon."""
    r = paper_rollout
    assert len(r.rec["t"]) == PAPER_STEPS and not r.terminated
    assert not r.rec["violation"].any()
    assert r.rec["margin"].min() > 0.0
    assert r.rec["t_next"][-1] == pytest.approx(80.0)


def test_steady_state_errors_inside_the_final_band(paper_rollout):
    """(63) with t → ∞: for t > 30 s, |e_1| < 0.1 m, |e_2| < 0.1 m and −3.2 < e_3 < 0.05 rad."""
    r = paper_rollout
    late = r.rec["t_next"] > 30.0
    e = r.rec["error"][late]
    assert late.sum() >= 2499
    assert np.abs(e[:, 0]).max() < 0.1
    assert np.abs(e[:, 1]).max() < 0.1
    assert e[:, 2].min() > -3.2 and e[:, 2].max() < 0.05


def test_commands_are_finite_unclipped_and_never_at_the_edge(paper_rollout):
    """On the paper scenario τ from (37)-(38)/(55)-(56) is always finite, never reaches the action box
    (PAPER_ACTION_SCALE: the paper assumes unlimited actuators) and the barrier is never saturated."""
    r = paper_rollout
    assert np.all(np.isfinite(r.rec["tau_cmd"]))
    assert not r.rec["non_finite"].any()
    assert not r.rec["clipped"].any()
    assert not r.rec["edge"].any()
    assert np.all(np.abs(r.rec["tau_cmd"]) < np.asarray(usv_gym.scenarios.PAPER_ACTION_SCALE))


@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="DOUBT (design, not code): without the §5 disturbance both controllers leave the bounds "
    "(MBC at t ≈ 16.3 s, ANNC at t ≈ 18.7 s): the heading goes to ψ ≈ −π, where e_3 sits 0.06-0.07 rad from "
    "the −3.2 rad bound, the uncancelled term z_13 p_3 h_2(β) of (25) grows with p_3, and β (absent from "
    "V of (42)/(61)) escapes through the (1 + β²) gain of (39)/(57). Theorem 1's proof bounds p_i by a "
    "constant p̄_i, which is exactly what fails near a bound.",
)
@pytest.mark.parametrize("cls", [MBC, ANNC], ids=["MBC", "ANNC"])
def test_bounds_hold_without_disturbance(cls):
    """Theorems 1/2 hold for any disturbance meeting Assumption 1, including τ_w = 0: the paper scenario
    with NoDisturbance stays inside (63) for 40 s."""
    r = run(cls, 2000, disturbance=usv_gym.NoDisturbance())
    assert not r.rec["violation"].any() and not r.terminated


@pytest.mark.parametrize("cls,params", [(MBC, MBCParams(eps2=2.0)), (ANNC, ANNCParams(eps2=2.0))], ids=["MBC", "ANNC"])
def test_eps2_only_reparametrises_beta(cls, params):
    """By (30)-(31) and (39)/(57), h̄_0 = ε_2 arctan β obeys dh̄_0/dt = −(m_22 z̄_22 + m_23 z̄_31)/ε_1 and
    h, Q⁻¹'s first row depend on h̄_0 alone, so ε_2 changes nothing while |h̄_0| < ε_2π/2: ε_2 = 4 and 2 give
    the same 40 s paper trajectory (up to the RK4 error of integrating different β coordinates), although
    |h̄_0| exceeds π/2 (so ε_2 = 1 could not follow it).  Hence 'adjustable by ε_2' in Theorem 1(iii) is void."""
    a, b = paper(cls).rec, run(cls, 2000, params=params).rec
    n = len(b["error"])
    assert n == 2000
    h0a, h0b = 4.0 * np.arctan(a["x"][:n, 0]), 2.0 * np.arctan(b["x"][:, 0])
    assert np.abs(h0a).max() > np.pi / 2
    assert np.abs(h0a - h0b).max() < 1e-4
    assert np.abs(a["error"][:n] - b["error"]).max() < 1e-5


def test_barrier_yaw_command_vanishes_at_the_bound():
    """Mechanism behind the failures above: the virtual control of (24), α_3 − ψ̇_d = p_3⁻¹(−k_13 z_13 − l_3),
    tends to 0 as e_3 → −e_low3 (z ~ ½ ln a, p ~ 1/2a with a = e_low + e, so it behaves like −k_13 a ln a),
    while z_13 → −∞: near a bound the barrier commands no restoring rate against a perturbation such as
    h_2(β) in z_23 = r − α_3 − h_2 (13), and the bound is kept only if V of (42) stays bounded."""
    scen = get_scenario("paper")
    t = np.array([40.0])  # bounds at their limits: l_3 ≈ 0
    ref, b = time_functions([scen], t)
    cmds, zs = [], []
    for gap in (1e-1, 1e-2, 1e-3, 1e-4, 1e-5):
        eta = ref.eta.copy()
        eta[0, 2] += -(1.0 - gap) * b.low[0, 2]
        vc = virtual_control(eta, np.zeros((1, 3)), ref, b, np.array([0.1, 0.4, 0.8]), edge=1e-9)
        assert not vc.saturated.any()
        cmds.append(abs(vc.alpha[0, 2] - ref.deta[0, 2]))
        zs.append(vc.z1[0, 2])
    assert all(a > b for a, b in zip(cmds[1:], cmds[2:]))  # decreasing towards the bound
    assert cmds[-1] < 1e-3 * max(cmds)
    assert all(a > b for a, b in zip(zs, zs[1:])) and zs[-1] < -5.0


@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="DOUBT (design, not code): outside §5's own scenario the guarantee fails quickly. On a feasible "
    "0.5 m/s straight line, starting 5 cm off with zero observer states and a pure surge load, the heading "
    "error drifts through e_up3(t) (MBC at t ≈ 7.7 s, ANNC at t ≈ 10.1 s); with §5's ξ(0) it spins out "
    "within 0.4 s. The transverse terms h(β) of (13) perturb ż_1 = −k_1 z_1 + p(z_2 + h) and the barrier "
    "command vanishes at the bound (test above).",
)
@pytest.mark.parametrize(
    "cls,params",
    [(MBC, MBCParams(xi2_0=(0.0, 0.0))), (ANNC, ANNCParams(xi3_0=0.0, xi4_0=(0.0, 0.0)))],
    ids=["MBC", "ANNC"],
)
def test_bounds_hold_on_a_feasible_straight_line(cls, params):
    """Theorem 1/2(ii) for a smooth feasible reference: StraightLine(0.5 m/s, heading 0.3), η(0) = η_d(0) +
    [0.05, 0.02, 0], ν(0) = [0.5, 0, 0], constant surge load 2 N: inside the bounds (63) for 20 s."""
    r = run(cls, 1000, params=params, reference=usv_gym.StraightLine(speed=0.5, heading=0.3),
            eta0=(0.05, 0.02, 0.3), nu0=(0.5, 0.0, 0.0),
            disturbance=usv_gym.ConstantDisturbance(force=(2.0, 0.0, 0.0)))  # fmt: skip
    assert not r.rec["violation"].any() and not r.terminated

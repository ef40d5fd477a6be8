"""Training mixes (agents.envs.mixes) and the presaturated residual composition (agents.envs.residual)."""

from __future__ import annotations

import numpy as np
import pytest

from agents.envs import make_base_env
from agents.envs.mixes import MIXES, draw_lab, draw_lab_ship, draw_paper_wide, draw_paper_wide_full
from agents.envs.residual import ResidualCore
from agents.training.config import parse_entry
from usv_gym.disturbances import GaussMarkovDisturbance, WaveDisturbance
from usv_gym.references import FigureEight, FixedPoint
from usv_gym.scenarios import get_scenario


@pytest.mark.parametrize("name", sorted(MIXES))
def test_draws_are_valid_and_reproducible(name):
    # 200 draws construct (Scenario validates Assumption 2 and every field); one seed, one draw
    draw = MIXES[name]
    rng = np.random.default_rng(0)
    scens = [draw(rng) for _ in range(200)]
    assert all(np.all(np.isfinite(s.eta0)) for s in scens)
    a, b = draw(np.random.default_rng(7)), draw(np.random.default_rng(7))
    assert a == b
    # the generalisation suite's reference shapes are never drawn
    assert not any(isinstance(s.reference, (FigureEight, FixedPoint)) for s in scens)


def test_lab_factors_cover_what_the_benchmark_asks():
    # the advertised factors occur at about their rates over 400 draws: limits, current, waves,
    # noise, model error in both directions; limits stay in the drawn ranges
    rng = np.random.default_rng(1)
    scens = [draw_lab(rng) for _ in range(400)]
    lab = get_scenario("cybership-lab")
    limited = [s for s in scens if s.actuator != lab.actuator]
    assert 0.4 < len(limited) / 400 < 0.6
    assert all(1.5 <= s.actuator.limit[0] <= 3.0 and 0.6 <= s.actuator.limit[1] <= 2.0 for s in limited)
    assert 0.5 < np.mean([isinstance(s.disturbance, GaussMarkovDisturbance) for s in scens]) < 0.7
    assert 0.15 < np.mean([isinstance(s.disturbance, WaveDisturbance) for s in scens]) < 0.35
    assert 0.4 < np.mean([s.noise.enabled for s in scens]) < 0.6
    ratios = [s.nominal.X_u / s.vessel.X_u for s in scens if s.nominal is not None]
    assert min(ratios) < 0.8 and max(ratios) > 1.2


def test_lab_ship_is_the_lab_mix_on_the_lab_hardware():
    # the same generator calls as lab: reference, load, noise and initial state equal draw for
    # draw; the actuator and the controllers' model are always the lab's, and the model error is
    # moved to the true hull, at the very factor lab gives the believed model
    lab = get_scenario("cybership-lab")
    moved = 0
    for k in range(300):
        a, b = draw_lab(np.random.default_rng(k)), draw_lab_ship(np.random.default_rng(k))
        assert (a.reference, a.disturbance, a.noise, a.eta0, a.nu0) == (b.reference, b.disturbance, b.noise,
                                                                        b.eta0, b.nu0)  # fmt: skip
        assert b.actuator == lab.actuator and b.controller_model == lab.vessel
        if a.nominal is None:
            assert b.vessel == lab.vessel
        else:
            moved += 1
            assert a.vessel == lab.vessel
            np.testing.assert_allclose([b.vessel.X_u / lab.vessel.X_u, b.vessel.N_r / lab.vessel.N_r],
                                       [a.nominal.X_u / lab.vessel.X_u] * 2, rtol=1e-12)  # fmt: skip
    assert 100 < moved < 200


def test_paper_wide_full_is_paper_wide_on_the_paper_actuator():
    # the same generator calls as paper-wide: every factor but the actuator equal draw for draw;
    # the actuator is always the paper's, where paper-wide lowers the limits in about 40 % of draws
    paper = get_scenario("paper")
    lowered = 0
    for k in range(300):
        a, b = draw_paper_wide(np.random.default_rng(k)), draw_paper_wide_full(np.random.default_rng(k))
        assert (a.reference, a.disturbance, a.noise, a.nominal, a.eta0, a.nu0) == (
            b.reference, b.disturbance, b.noise, b.nominal, b.eta0, b.nu0)  # fmt: skip
        assert b.actuator == paper.actuator
        lowered += a.actuator != paper.actuator
    assert 90 < lowered < 150
    assert MIXES["paper-wide-full"] is draw_paper_wide_full


def test_the_observation_does_not_show_the_lab_mix_actuator():
    # why lab-ship exists: a seed gives the same first observation in both mixes (the draws use
    # the same generator calls), while in lab the action that gives a force depends on a limit
    # drawn per episode; in lab-ship an action is always the same force
    lab_env = make_base_env("cybership-lab", mix="lab", max_episode_steps=10)
    ship_env = make_base_env("cybership-lab", mix="lab-ship", max_episode_steps=10)
    scales = set()
    for seed in range(12):
        o1, _ = lab_env.reset(seed=seed)
        o2, _ = ship_env.reset(seed=seed)
        np.testing.assert_array_equal(o1, o2)
        scales.add(lab_env.unwrapped.scenario.actuator.scale)
        assert ship_env.unwrapped.scenario.actuator == get_scenario("cybership-lab").actuator
    assert len(scales) > 3


def test_paper_wide_saturation_is_above_the_infeasible_paper_limits():
    # the paper's 100 N / 50 N·m is infeasible; the mix only draws limits of at least 150 / 75
    rng = np.random.default_rng(2)
    lims = [s.actuator.limit for s in (draw_paper_wide(rng) for _ in range(300)) if s.actuator.limit is not None]
    assert 0.3 < len(lims) / 300 < 0.5
    assert min(x for x, _ in lims) >= 150 and min(y for _, y in lims) >= 75


def test_env_draws_from_its_own_generator():
    # the mix draws with the env's np_random: the same reset seed gives the same scenario
    env = make_base_env("cybership-lab", mix="lab", max_episode_steps=10)
    env.reset(seed=5)
    s1 = env.unwrapped.scenario
    env.reset(seed=6)
    env.reset(seed=5)
    assert env.unwrapped.scenario == s1
    with pytest.raises(ValueError, match="mix must be"):
        make_base_env("paper", mix="nonsense")


def test_config_accepts_the_mixes_and_presaturate():
    # env_kwargs.mix takes a mix name and presaturate a bool; the residual kwargs carry it
    cfg = parse_entry("ppo", "UnderactuatedUSV-ResidualMBC-v0", {
        "n_timesteps": 10, "env_kwargs": {"scenario": "cybership-lab", "mix": "lab", "presaturate": True,
                                          "scale_fraction": 1.0}})  # fmt: skip
    assert cfg.env_kwargs.residual_kwargs() == {"scale": None, "saturation": None, "scale_fraction": 1.0,
                                                "presaturate": True}  # fmt: skip
    with pytest.raises(ValueError, match="presaturate"):
        parse_entry("ppo", "UnderactuatedUSV-ResidualMBC-v0", {"n_timesteps": 10, "env_kwargs": {"presaturate": 1}})


def test_presaturated_residual_keeps_authority_when_the_base_saturates():
    # MBC asking for 1e5 N (its barrier after a violation): the plain composition is pinned at the
    # cap whatever the residual; presaturated with scale_fraction 1 the residual reaches -cap..cap
    lab = get_scenario("cybership-lab")
    cap = np.array(lab.actuator.cap)
    tau_ref = np.array([[1e5, -1e5]])
    plain = ResidualCore(scale_fraction=1.0)
    pre = ResidualCore(scale_fraction=1.0, presaturate=True)
    for a in (-1.0, 0.0, 1.0):
        act = np.array([[a, -a]])
        assert np.array_equal(plain.compose(tau_ref, act, [lab])[0], [[cap[0], -cap[1]]])
    np.testing.assert_allclose(pre.compose(tau_ref, np.array([[-1.0, 1.0]]), [lab])[0], [[0.0, 0.0]])
    np.testing.assert_allclose(pre.compose(tau_ref, np.array([[-0.5, 0.25]]), [lab])[0],
                               [[0.5 * cap[0], -0.75 * cap[1]]])  # fmt: skip
    # a zero residual is the base controller's own saturated force, float for float
    for t in (np.array([[0.3, -0.2]]), tau_ref):
        assert np.array_equal(pre.compose(t, np.zeros((1, 2)), [lab])[0], plain.compose(t, np.zeros((1, 2)), [lab])[0])
    # the residual scale is a fraction of the cap, not of the actuator scale
    paper_sat = get_scenario("paper-saturated")
    np.testing.assert_allclose(ResidualCore(scale_fraction=0.5, presaturate=True).residual_scale([paper_sat]),
                               [0.5 * np.array(paper_sat.actuator.cap)])  # fmt: skip
    with pytest.raises(ValueError, match="presaturate"):
        ResidualCore(presaturate="yes")


def test_presaturated_agent_round_trips_through_the_agent_format(tmp_path):
    # an agent trained with the presaturated composition is saved with it and loads back into the
    # same composition (agents.format replays its reference actions on load)
    from agents.policies import load_agent
    from agents.training.train import main

    from .conftest import MBC_ID, TINY_PPO

    cfg = tmp_path / "ppo.yml"
    on = "terminate_on_violation: true, presaturate: true}"
    cfg.write_text(TINY_PPO.replace("terminate_on_violation: true}", on))
    assert "presaturate: true" in cfg.read_text()
    out = tmp_path / "a"
    assert main(["--algo", "ppo", "--env", MBC_ID, "--seed", "9", "--out", str(out), "--config", str(cfg),
                 "--no-progress"]) == 0  # fmt: skip
    from agents.envs import make_vec

    model, env = load_agent(out, make_vec(1, scenario="paper"))
    assert env.venv.core.presaturate is True

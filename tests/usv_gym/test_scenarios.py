"""Scenarios: the §5 setup as data, named variants, actuators, sensors and the random sampler."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from usv_gym.bounds import PAPER_BOUNDS, margin
from usv_gym.disturbances import GaussMarkovDisturbance, NoDisturbance, PaperDisturbance
from usv_gym.params import PAPER_TABLE1
from usv_gym.references import Circle, FigureEight, FixedPoint, PaperLineEllipse, StraightLine
from usv_gym.scenarios import (
    PAPER_ACTION_SCALE,
    SCENARIOS,
    Actuator,
    Scenario,
    ScenarioSampler,
    SensorNoise,
    get_scenario,
)


def _initial_error(s: Scenario) -> np.ndarray:
    return np.asarray(s.eta0) - s.reference.evaluate(np.zeros(1)).eta[0]


def test_paper_scenario_is_section_5():
    """The 'paper' scenario is §5: Table 1, η(0) = [0, 3, -2], ν(0) = [0.5, 2, -0.5], t_c = 10, (63), 0.5M load."""
    s = get_scenario("paper")
    assert s.vessel == PAPER_TABLE1 and s.nominal is None and s.controller_model is PAPER_TABLE1
    assert s.eta0 == (0.0, 3.0, -2.0) and s.nu0 == (0.5, 2.0, -0.5)
    assert s.reference == PaperLineEllipse(t_c=10.0, speed=3.0, a=30.0, b=20.0, omega=0.1)
    assert s.bounds == PAPER_BOUNDS
    assert s.disturbance == PaperDisturbance(scale=1.0)
    assert not s.noise.enabled and s.actuator.limit is None and s.actuator.scale == PAPER_ACTION_SCALE
    assert s.dt == 0.02 and s.horizon == 80.0 and s.horizon_steps == 4000


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_named_scenarios_satisfy_assumption_2(name):
    """Every named scenario starts strictly inside its bounds, -e_low(0) < e(0) < e_up(0) (Assumption 2)."""
    s = get_scenario(name)
    assert isinstance(s, Scenario)
    b = s.bounds.evaluate(np.zeros(1))
    assert np.all(margin(_initial_error(s)[None], b.low, b.up) > 0)
    assert s.horizon_steps == round(s.horizon / s.dt) >= 1


def test_get_scenario_overrides_and_identity():
    """get_scenario applies overrides to a validated copy and leaves the named original unchanged."""
    base = get_scenario("paper")
    s = get_scenario("paper", dt=0.05, horizon=10.0, disturbance=NoDisturbance())
    assert s.dt == 0.05 and s.horizon_steps == 200 and isinstance(s.disturbance, NoDisturbance)
    assert get_scenario("paper") == base and base.dt == 0.02
    assert get_scenario(s) is s
    assert get_scenario(s, substeps=2).substeps == 2
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.dt = 1.0  # type: ignore[misc]


def test_controller_model_is_nominal_when_given():
    """controller_model is the nominal (mismatched) model when one is set, else the true plant."""
    nominal = PAPER_TABLE1.scaled_damping(0.5)
    s = get_scenario("paper", nominal=nominal)
    assert s.controller_model is nominal and s.vessel is PAPER_TABLE1
    assert nominal.X_u == pytest.approx(0.5 * PAPER_TABLE1.X_u)
    assert nominal.N_rr == pytest.approx(0.5 * PAPER_TABLE1.N_rr)
    assert nominal.m11 == PAPER_TABLE1.m11 and nominal.X_udot == PAPER_TABLE1.X_udot  # inertia untouched


def test_actuator_scaling_and_saturation():
    """τ = sat(a ∘ scale): a = ±1 gives ±scale, and the limit caps |τ_u|, |τ_r| when set."""
    act = Actuator(scale=(10.0, 4.0))
    np.testing.assert_allclose(act.apply(np.array([[1.0, -0.5], [-1.0, 0.25]])), [[10.0, -2.0], [-10.0, 1.0]])
    lim = Actuator(scale=(10.0, 4.0), limit=(3.0, 5.0))
    np.testing.assert_allclose(lim.apply(np.array([[1.0, -1.0], [0.2, 0.5]])), [[3.0, -4.0], [2.0, 2.0]])
    np.testing.assert_allclose(lim.saturate(np.array([[100.0, -100.0], [-1.0, 1.0]])), [[3.0, -4.0], [-1.0, 1.0]])
    np.testing.assert_allclose(act.saturate(np.array([[100.0, -100.0]])), [[10.0, -4.0]])


def test_sensor_noise_enabled_flag():
    """SensorNoise is enabled iff any std is positive."""
    assert not SensorNoise().enabled
    assert SensorNoise(eta_std=(0.0, 0.0, 0.01)).enabled and SensorNoise(nu_std=(0.1, 0.0, 0.0)).enabled


# -- sampler ---------------------------------------------------------------------------------------


def _draws(sampler: ScenarioSampler, seed: int, n: int) -> list[Scenario]:
    rng = np.random.default_rng(seed)
    return [sampler.sample(rng) for _ in range(n)]


def test_sampler_is_deterministic_in_the_generator():
    """The sampler's draws come only from the generator: equal seeds give equal sequences, other seeds differ."""
    sampler = ScenarioSampler()
    a, b, c = _draws(sampler, 3, 12), _draws(sampler, 3, 12), _draws(sampler, 4, 12)
    assert a == b
    assert a != c
    assert len({repr(s) for s in a}) == len(a)  # every draw is a different scenario


def test_sampler_draws_respect_its_ranges():
    """Each draw starts within initial_fraction of the initial band, with damping mismatch and load scale in range."""
    sampler = ScenarioSampler(initial_fraction=0.3, disturbance_scale=(0.2, 0.9), damping_mismatch=(0.7, 1.1))
    kinds, dists = set(), set()
    for s in _draws(sampler, 0, 60):
        e0 = _initial_error(s)
        assert np.all(e0 >= -0.3 * np.asarray(s.bounds.low0) - 1e-12)
        assert np.all(e0 <= 0.3 * np.asarray(s.bounds.up0) + 1e-12)
        assert s.vessel == PAPER_TABLE1
        if s.nominal is not None:
            assert 0.7 <= s.nominal.X_u / PAPER_TABLE1.X_u <= 1.1
            assert s.nominal.Y_vv / PAPER_TABLE1.Y_vv == pytest.approx(s.nominal.X_u / PAPER_TABLE1.X_u)
        if not isinstance(s.disturbance, NoDisturbance):
            assert 0.2 <= s.disturbance.scale <= 0.9
        kinds.add(type(s.reference))
        dists.add(type(s.disturbance).name)
    assert kinds == {PaperLineEllipse, StraightLine, Circle, FigureEight}
    assert dists == {"paper", "gauss-markov", "wave", "none"}


def test_sampler_respects_choices():
    """A sampler restricted to one reference and one disturbance only draws those."""
    sampler = ScenarioSampler(references=("fixed-point",), disturbance_types=("gauss-markov",))
    for s in _draws(sampler, 1, 10):
        assert isinstance(s.reference, FixedPoint) and isinstance(s.disturbance, GaussMarkovDisturbance)


def test_sampler_lab_base_keeps_lab_scale():
    """Draws from the lab base keep its actuator limits and small bounds (the 1:70 model's scale)."""
    lab = get_scenario("cybership-lab")
    for s in _draws(ScenarioSampler(base="cybership-lab"), 2, 10):
        assert s.actuator == lab.actuator and s.bounds == lab.bounds


@pytest.mark.parametrize("base", ["paper", "cybership-lab", "station-keeping"])
def test_sampler_works_from_every_base(base):
    """Every base and reference kind gives valid draws; a drawn §5 reference keeps a·ω = V (C¹ at t_c)."""
    refs = ("paper", "line", "circle", "figure-eight", "fixed-point")
    for s in _draws(ScenarioSampler(base=base, references=refs), 0, 40):
        assert isinstance(s, Scenario) and s.name == f"{base}-random"
        if isinstance(s.reference, PaperLineEllipse):
            assert s.reference.a * s.reference.omega == pytest.approx(s.reference.speed)

"""Bad input fails loudly: a ValueError naming the field (or the action) and the value, never a silent NaN."""

from __future__ import annotations

import dataclasses
import functools
import math
import re

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import usv_gym  # noqa: F401 - registers the env
from usv_gym.bounds import PerformanceBounds
from usv_gym.core import RewardWeights
from usv_gym.disturbances import ConstantDisturbance, GaussMarkovDisturbance, PaperDisturbance, WaveDisturbance
from usv_gym.env import UnderactuatedUSVEnv, validate_action
from usv_gym.params import PAPER_TABLE1, VesselParams
from usv_gym.references import Circle, FigureEight, FixedPoint, PaperLineEllipse, StraightLine
from usv_gym.scenarios import Actuator, Scenario, ScenarioSampler, SensorNoise, get_scenario

NAN, INF = float("nan"), float("inf")


@functools.cache
def _env() -> UnderactuatedUSVEnv:
    env = UnderactuatedUSVEnv(terminate_on_violation=False)
    env.reset(seed=0)
    return env


# -- actions --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "action",
    [
        [NAN, 0.0], [0.0, INF], [-INF, 0.0], np.array([NAN, NAN], np.float32),
        [0.0, 0.0, 0.0], [[0.0, 0.0]], [[0.0], [0.0]], 0.0, [], np.zeros((2, 2)),
        ["a", "b"], None, {"tau": 1}, object(),
    ],
    ids=lambda a: type(a).__name__,
)  # fmt: skip
def test_bad_actions_raise_naming_the_action(action):
    """NaN/inf or wrong-shape actions raise ValueError naming the action, for the raw env and gym.make's wrappers."""
    env = _env()
    t0 = env.engine.t.copy()
    with pytest.raises(ValueError, match="action"):
        env.step(action)
    np.testing.assert_array_equal(env.engine.t, t0)  # the rejected step changed nothing
    wrapped = gym.make("UnderactuatedUSV-v0")
    wrapped.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        wrapped.step(action)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    a=hnp.arrays(
        np.float64,
        hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4).filter(lambda s: s != (2,)),
        elements=st.floats(-2, 2),
    )
)
def test_any_wrong_shape_is_rejected(a):
    """Every action shape other than (2,) raises ValueError naming the shape, whatever the values."""
    with pytest.raises(ValueError, match=re.escape("shape (2,)")):
        validate_action(a)


@settings(max_examples=60, deadline=None)
@given(
    bad=st.sampled_from([NAN, INF, -INF]),
    other=st.floats(allow_nan=True, allow_infinity=True),
    where=st.integers(0, 1),
)
def test_any_non_finite_action_is_rejected(bad, other, where):
    """A (2,) action with any NaN or ±inf entry raises ValueError saying it must be finite."""
    a = [other, other]
    a[where] = bad
    with pytest.raises(ValueError, match="action must be finite"):
        validate_action(np.array(a))


@settings(max_examples=60, deadline=None)
@given(a=hnp.arrays(np.float64, (2,), elements=st.floats(-1e300, 1e300)))
def test_any_finite_action_is_clipped_to_the_box(a):
    """A finite action of any size is clipped to [-1, 1]², so |τ| ≤ scale and the step stays finite."""
    clipped = validate_action(a)
    np.testing.assert_array_equal(clipped, np.clip(a, -1, 1))
    env = _env()
    obs, r, term, trunc, info = env.step(a)
    assert np.all(np.abs(info["tau"]) <= np.asarray(env.scenario.actuator.scale))
    assert np.all(np.isfinite(obs)) and np.isfinite(r)
    if term:
        env.reset(seed=0)


# -- vessel parameters ----------------------------------------------------------------------------

VESSEL_FIELDS = [f.name for f in dataclasses.fields(VesselParams)]


@pytest.mark.parametrize("name", VESSEL_FIELDS)
@pytest.mark.parametrize("value", [NAN, INF, -INF])
def test_vessel_params_reject_non_finite(name, value):
    """A NaN/inf in any VesselParams field (Table 1) raises ValueError naming the field and the value."""
    with pytest.raises(ValueError, match=rf"VesselParams\.{name} must be a finite number, got {value!r}"):
        dataclasses.replace(PAPER_TABLE1, **{name: value})


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"m": 0.0}, r"VesselParams\.m must be > 0"),
        ({"I_z": -1.0}, r"VesselParams\.I_z must be > 0"),
        ({"L": 0.0}, r"VesselParams\.L must be > 0"),
        ({"X_udot": 30.0}, "derived m11"),
        ({"Y_vdot": 40.0}, "derived m22"),
        ({"N_rdot": 2.0}, "derived m33"),
        ({"Y_rdot": -9.0, "N_vdot": -9.0}, "derived mbar33"),
        ({"N_vdot": -0.1}, r"N_vdot \(-0\.1\) must equal Y_rdot"),
        ({"m": "23.8"}, r"VesselParams\.m must be a finite number, got '23\.8'"),
    ],
)
def test_vessel_params_reject_unphysical(changes, match):
    """Non-positive mass/inertia, a non-positive derived m11..m̄33, or an asymmetric M of eq. (1) raise ValueError."""
    with pytest.raises(ValueError, match=match):
        dataclasses.replace(PAPER_TABLE1, **changes)


def test_scaled_damping_rejects_bad_factor():
    """scaled_damping needs a finite positive factor."""
    for f in (0.0, -1.0, NAN, INF):
        with pytest.raises(ValueError, match="factor"):
            PAPER_TABLE1.scaled_damping(f)


# -- performance bounds ---------------------------------------------------------------------------

BOUND_FIELDS = ["up0", "up_inf", "low0", "low_inf", "rate_up", "rate_low"]


@pytest.mark.parametrize("name", BOUND_FIELDS)
@pytest.mark.parametrize("index", [0, 1, 2])
def test_bounds_reject_nan_entries(name, index):
    """A NaN in any entry of any PerformanceBounds field raises ValueError naming the field."""
    value = list(getattr(PerformanceBounds(), name))
    value[index] = NAN
    with pytest.raises(ValueError, match=rf"PerformanceBounds\.{name} must be finite"):
        PerformanceBounds(**{name: tuple(value)})


@pytest.mark.parametrize("name", ["up0", "up_inf", "low0", "low_inf"])
@pytest.mark.parametrize("bad", [0.0, -1.0])
def test_bounds_reject_non_positive_magnitudes(name, bad):
    """Bound magnitudes e_up, e_low of (4) must be > 0: zero or negative entries raise naming the field and value."""
    value = list(getattr(PerformanceBounds(), name))
    value[1] = bad
    with pytest.raises(ValueError, match=rf"PerformanceBounds\.{name} must be > 0 element-wise, got .*{bad}"):
        PerformanceBounds(**{name: tuple(value)})


@pytest.mark.parametrize("name", ["rate_up", "rate_low"])
def test_bounds_reject_negative_rates(name):
    """Decay rates κ of (4) must be ≥ 0 (a negative rate would make the bound grow without limit)."""
    with pytest.raises(ValueError, match=rf"PerformanceBounds\.{name} must be >= 0"):
        PerformanceBounds(**{name: (0.5, -0.1, 0.5)})


@pytest.mark.parametrize("value", [(1.0, 1.0), (1.0, 1.0, 1.0, 1.0), "abc", 1.0])
def test_bounds_reject_wrong_length(value):
    """Each bound field needs exactly three entries (e_1, e_2, e_3)."""
    with pytest.raises(ValueError, match=r"PerformanceBounds\.up0 must have 3 elements"):
        PerformanceBounds(up0=value)


@settings(max_examples=60, deadline=None)
@given(st.floats(max_value=0.0) | st.just(NAN) | st.just(-INF) | st.just(INF))
def test_bounds_reject_any_non_positive_or_non_finite(bad):
    """Property: any non-positive or non-finite magnitude entry is rejected, naming the field."""
    with pytest.raises(ValueError, match=r"PerformanceBounds\.low_inf"):
        PerformanceBounds(low_inf=(0.1, bad, 3.2))


# -- scenarios ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("eta0", "axis"),
    [((0.0, 6.0, 0.0), "e_2"), ((0.0, -1.0, -2.0), "e_2"), ((1.0, 3.0, -2.0), "e_1"), ((0.0, 3.0, 3.0), "e_3"),
     ((0.0, 3.0, -6.0), "e_3")],
)  # fmt: skip
def test_initial_error_outside_bounds_rejected(eta0, axis):
    """An initial error not strictly inside (-e_low(0), e_up(0)) violates Assumption 2 and raises naming the axis."""
    with pytest.raises(ValueError, match=rf"initial error {axis}\(0\) = .* Assumption 2"):
        get_scenario("paper", eta0=eta0)
    with pytest.raises(ValueError, match=rf"{axis}\(0\)"):
        gym.make("UnderactuatedUSV-v0", eta0=eta0)


@pytest.mark.parametrize("value", [0, 0.0, -1, -0.02, NAN, INF, True, "0.02", None])
def test_bad_dt_rejected(value):
    """The control period dt must be a finite number > 0 (not a bool or string)."""
    with pytest.raises(ValueError, match=r"Scenario\.dt must be"):
        get_scenario("paper", dt=value)


@pytest.mark.parametrize("value", [0, -1, 1.5, True, False, 4.0, "4", None])
def test_bad_substeps_rejected(value):
    """The RK4 substep count must be an int ≥ 1 (not 0, negative, fractional, float or bool)."""
    with pytest.raises(ValueError, match=rf"Scenario\.substeps must be an int >= 1, got {re.escape(repr(value))}"):
        get_scenario("paper", substeps=value)


@pytest.mark.parametrize("value", [0.0, -5.0, NAN, 0.01])
def test_bad_horizon_rejected(value):
    """The horizon must be positive, finite and at least one period."""
    with pytest.raises(ValueError, match="horizon"):
        get_scenario("paper", horizon=value)


@pytest.mark.parametrize(
    ("field", "value"),
    [("eta0", (0.0, NAN, 0.0)), ("eta0", (0.0, 3.0)), ("nu0", (INF, 0.0, 0.0)), ("nu0", "abc")],
)
def test_bad_initial_state_rejected(field, value):
    """The initial η(0), ν(0) must be three finite numbers."""
    with pytest.raises(ValueError, match=rf"Scenario\.{field}"):
        get_scenario("paper", **{field: value})


@pytest.mark.parametrize("field", ["vessel", "nominal", "reference", "bounds", "disturbance", "noise", "actuator"])
def test_wrong_component_types_rejected(field):
    """Scenario components must have their declared types; a string in their place raises naming the field."""
    with pytest.raises(ValueError, match=rf"Scenario\.{field} must be"):
        get_scenario("paper", **{field: "paper"})


def test_unknown_scenario_name_and_field():
    """Unknown scenario names and unknown fields raise ValueError naming them (also through gym.make)."""
    with pytest.raises(ValueError, match="unknown scenario 'atlantic'"):
        get_scenario("atlantic")
    with pytest.raises(ValueError, match="unknown scenario 'atlantic'"):
        gym.make("UnderactuatedUSV-v0", scenario="atlantic")
    with pytest.raises(ValueError, match=r"no field\(s\) \['bogus'\]"):
        get_scenario("paper", bogus=1)
    with pytest.raises(ValueError, match="bogus"):
        gym.make("UnderactuatedUSV-v0", bogus=1)
    with pytest.raises(ValueError, match="bogus"):
        Scenario().replace(bogus=1)


# -- actuator, sensors ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"scale": (0.0, 1.0)}, r"Actuator\.scale must be > 0"),
        ({"scale": (1.0, -1.0)}, r"Actuator\.scale must be > 0"),
        ({"scale": (NAN, 1.0)}, r"Actuator\.scale must be finite"),
        ({"scale": (1.0, 2.0, 3.0)}, r"Actuator\.scale must have 2 elements"),
        ({"scale": "ab"}, r"Actuator\.scale must have 2 elements"),
        ({"limit": (0.0, 1.0)}, r"Actuator\.limit must be > 0"),
        ({"limit": (1.0,)}, r"Actuator\.limit must have 2 elements"),
        ({"limit": (INF, 1.0)}, r"Actuator\.limit must be finite"),
    ],
)
def test_bad_actuator_rejected(kwargs, match):
    """Actuator scale and limit must be two finite positive numbers (N, N·m)."""
    with pytest.raises(ValueError, match=match):
        Actuator(**kwargs)


@pytest.mark.parametrize("field", ["eta_std", "nu_std"])
@pytest.mark.parametrize(
    ("value", "what"), [((-0.1, 0, 0), ">= 0"), ((0, NAN, 0), "finite"), ((0.1, 0.1), "3 elements")]
)
def test_bad_sensor_noise_rejected(field, value, what):
    """Sensor noise std must be three finite non-negative numbers."""
    with pytest.raises(ValueError, match=rf"SensorNoise\.{field} must (be|have) {what}"):
        SensorNoise(**{field: value})


# -- disturbances and references --------------------------------------------------------------------


@pytest.mark.parametrize(
    ("factory", "match"),
    [
        (lambda: PaperDisturbance(scale=-1.0), r"PaperDisturbance\.scale must be >= 0"),
        (lambda: PaperDisturbance(scale=NAN), r"PaperDisturbance\.scale must be finite"),
        (lambda: PaperDisturbance(scale=True), r"PaperDisturbance\.scale must be a number"),
        (lambda: ConstantDisturbance(force=(1.0, NAN, 0.0)), r"ConstantDisturbance\.force"),
        (lambda: GaussMarkovDisturbance(std=(-0.1, 0.1, 0.1)), r"GaussMarkovDisturbance\.std"),
        (lambda: GaussMarkovDisturbance(time_constant=(0.0, 1.0, 1.0)), r"GaussMarkovDisturbance\.time_constant"),
        (lambda: GaussMarkovDisturbance(max_rate=(1.0, 0.0, 1.0)), r"GaussMarkovDisturbance\.max_rate"),
        (lambda: GaussMarkovDisturbance(mean=(INF, 0.0, 0.0)), r"GaussMarkovDisturbance\.mean"),
        (lambda: WaveDisturbance(rms=(0.1, -0.1, 0.1)), r"WaveDisturbance\.rms"),
        (lambda: WaveDisturbance(omega_range=(2.0, 1.0)), r"WaveDisturbance\.omega_range must be increasing"),
        (lambda: WaveDisturbance(omega_range=(0.0, 1.0)), r"WaveDisturbance\.omega_range"),
        (lambda: WaveDisturbance(n_components=0), r"WaveDisturbance\.n_components"),
        (lambda: WaveDisturbance(n_components=9), r"WaveDisturbance\.n_components"),
        (lambda: WaveDisturbance(n_components=1.5), r"WaveDisturbance\.n_components"),
        (lambda: WaveDisturbance(n_components=True), r"WaveDisturbance\.n_components"),
    ],
)
def test_bad_disturbance_rejected(factory, match):
    """Disturbance parameters are validated at construction, naming the class and field."""
    with pytest.raises(ValueError, match=match):
        factory()


@pytest.mark.parametrize(
    ("factory", "match"),
    [
        (lambda: PaperLineEllipse(t_c=-1.0), r"PaperLineEllipse\.t_c"),
        (lambda: PaperLineEllipse(speed=NAN), r"PaperLineEllipse\.speed"),
        (lambda: PaperLineEllipse(omega=INF), r"PaperLineEllipse\.omega"),
        (lambda: StraightLine(origin=(0.0, 0.0, 0.0)), r"StraightLine\.origin"),
        (lambda: StraightLine(heading=NAN), r"StraightLine\.heading"),
        (lambda: Circle(radius=0.0), r"Circle\.radius"),
        (lambda: Circle(omega=NAN), r"Circle\.omega"),
        (lambda: FigureEight(a=-1.0), r"FigureEight\.a"),
        (lambda: FigureEight(omega=0.0), r"FigureEight\.omega"),
        (lambda: FixedPoint(psi=INF), r"FixedPoint\.psi"),
    ],
)
def test_bad_reference_rejected(factory, match):
    """Reference parameters are validated at construction, naming the class and field."""
    with pytest.raises(ValueError, match=match):
        factory()


# -- env constructor, reward, sampler ---------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"sampler": "yes"}, "sampler must be"),
        ({"terminate_on_violation": 1}, "terminate_on_violation must be a bool"),
        ({"reward_weights": {"tracking": 1.0}}, "reward_weights must be"),
        ({"render_mode": "ansi"}, "render_mode must be"),
        ({"max_speed": 0.0}, r"Engine\.max_speed must be > 0"),
        ({"max_speed": NAN}, r"Engine\.max_speed must be finite"),
    ],
)
def test_bad_env_arguments_rejected(kwargs, match):
    """Env constructor arguments are validated, naming the argument."""
    with pytest.raises(ValueError, match=match):
        UnderactuatedUSVEnv(**kwargs)


@pytest.mark.parametrize("field", ["tracking", "effort", "violation"])
def test_bad_reward_weights_rejected(field):
    """Reward weights must be finite and ≥ 0."""
    for bad in (-1.0, NAN):
        with pytest.raises(ValueError, match=rf"RewardWeights\.{field}"):
            RewardWeights(**{field: bad})


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"base": "atlantic"}, "base"),
        ({"references": ()}, "references"),
        ({"references": ("spiral",)}, "references"),
        ({"disturbance_types": ("storm",)}, "disturbance_types"),
        ({"initial_fraction": 0.0}, "initial_fraction"),
        ({"initial_fraction": 1.0}, "initial_fraction"),
        ({"initial_fraction": NAN}, "initial_fraction"),
        ({"disturbance_scale": (1.0, 0.5)}, "disturbance_scale"),
        ({"disturbance_scale": (-1.0, 0.5)}, "disturbance_scale"),
        ({"damping_mismatch": (0.0, 1.0)}, "damping_mismatch"),
        ({"damping_mismatch": (1.2, 0.8)}, "damping_mismatch"),
    ],
)
def test_bad_sampler_rejected(kwargs, field):
    """ScenarioSampler fields are validated at construction, naming the field."""
    with pytest.raises(ValueError, match=rf"ScenarioSampler\.{field}"):
        ScenarioSampler(**kwargs)


@settings(max_examples=40, deadline=None)
@given(
    dt=st.floats(allow_nan=True, allow_infinity=True).filter(lambda x: not (math.isfinite(x) and x > 0)),
)
def test_any_invalid_dt_rejected(dt):
    """Property: every non-positive or non-finite dt is rejected at construction, naming dt."""
    with pytest.raises(ValueError, match=r"Scenario\.dt"):
        Scenario(dt=dt)


@settings(max_examples=40, deadline=None)
@given(substeps=st.integers(max_value=0) | st.floats(allow_nan=True) | st.booleans())
def test_any_invalid_substeps_rejected(substeps):
    """Property: every substep count that is not an int ≥ 1 is rejected at construction, naming substeps."""
    with pytest.raises(ValueError, match=r"Scenario\.substeps"):
        Scenario(substeps=substeps)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("where", [0, 7, 20])
def test_single_observation_check_refuses_any_non_finite_element(bad, where):
    """The single env's observation check (a compiled loop) refuses a NaN or ±inf anywhere, also
    among huge finite values, accepts those huge values alone, and never warns."""
    import warnings

    from usv_gym.validation import check_observation

    big = np.full(21, 3e38, np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_array_equal(check_observation(big, 1, 21), big[None])
        obs = big.copy()
        obs[where] = bad
        with pytest.raises(ValueError, match="observation must be finite"):
            check_observation(obs, 1, 21)
        strided = np.zeros(42, np.float32)[::2]  # not contiguous: the same answer
        strided[where] = bad
        with pytest.raises(ValueError, match="observation must be finite"):
            check_observation(strided, 1, 21)

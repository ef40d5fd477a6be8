"""Your own policy, controller and scenario: evaluate() and the benchmark take them from Python
and from the command line, the residual wrapper takes a controller following the protocol, and a
scenario file is validated like every Scenario."""

from __future__ import annotations

import json
import textwrap

import gymnasium as gym
import numpy as np
import pytest

import usv_gym
from agents.envs.custom import load_scenario, scenario_from_yaml
from agents.envs.residual import ResidualWrapper
from agents.evaluation.evaluate import PolicySpec, evaluate
from baselines import MBC

from .user_code import HeadingHold, circle_scenario

USER = "tests.agents.user_code"


def _hand_rollout(scenario, seed: int, steps: int | None = None):
    """The single-env loop evaluate() must agree with: HeadingHold on one bare env."""
    env = usv_gym.make(scenario, terminate_on_violation=False)
    ctrl = HeadingHold(env)
    obs, info = env.reset(seed=seed)
    cost, n, ret = 0.0, 0, 0.0
    while True:
        obs, r, term, trunc, info = env.step(ctrl.predict(obs)[0])
        cost, n, ret = cost + info["cost"], n + 1, ret + r
        if term or trunc or (steps is not None and n == steps):
            return cost, n, ret


@pytest.mark.parametrize("policy", [f"{USER}:make_policy", "factory", "spec"])
def test_evaluate_takes_a_user_policy_and_scenario_and_matches_a_hand_written_loop(policy):
    """evaluate(policy, scenario, seeds=...) with a user factory (import string, callable or
    PolicySpec) on a user Scenario gives, per seed, the cost, length and return of a plain loop."""
    from tests.agents.user_code import make_policy

    scen = circle_scenario()
    pol = {"factory": make_policy, "spec": PolicySpec("mine", "custom", factory=make_policy)}.get(policy, policy)
    rows = evaluate(pol, scen, seeds=[4, 5])
    assert [r["seed"] for r in rows] == [4, 5] and {r["scenario"] for r in rows} == {"user-circle"}
    for r in rows:
        cost, n, ret = _hand_rollout(scen, r["seed"])
        assert r["steps"] == n == scen.horizon_steps
        assert r["episode_cost"] == cost and r["env_return"] == pytest.approx(ret, rel=1e-12)


def test_evaluate_takes_an_sb3_model_as_it_is():
    """Any object with SB3's predict works: an untrained SB3 PPO on the bare env acts deterministically."""
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", gym.make(usv_gym.ENV_ID), seed=0, device="cpu", n_steps=64)
    rows = evaluate(model, "paper", seeds=[0, 1], max_steps=20)
    again = evaluate(model, "paper", seeds=[0, 1], max_steps=20)
    assert [r["steps"] for r in rows] == [20, 20] and rows[0]["policy"] == "PPO"
    assert [r["env_return"] for r in rows] == [r["env_return"] for r in again]


def test_bad_policies_are_refused_with_the_reason():
    """A policy without predict, an unknown import and a bad spec raise ValueError naming them."""
    with pytest.raises(ValueError, match="no predict"):
        evaluate(lambda venv: object(), "paper", seeds=[0], max_steps=2)
    with pytest.raises(ValueError, match="cannot import 'no_such_module'"):
        evaluate("no_such_module:f", "paper", seeds=[0], max_steps=2)
    with pytest.raises(ValueError, match="has no attribute 'nope'"):
        evaluate(f"{USER}:nope", "paper", seeds=[0], max_steps=2)
    with pytest.raises(ValueError, match="PolicySpec.factory is required"):
        PolicySpec("x", "custom")
    with pytest.raises(ValueError, match="PolicySpec.kind"):
        PolicySpec("x", "magic", factory=1)


def test_residual_wrapper_takes_a_user_controller_and_zero_residual_reproduces_it():
    """ResidualWrapper around a user controller (class, import string or object): with a zero
    residual the rollout is the controller's own, float for float."""
    for controller in (HeadingHold, f"{USER}:HeadingHold"):
        env = ResidualWrapper(usv_gym.make(circle_scenario()), controller)
        obs, _ = env.reset(seed=2)
        alone = usv_gym.make(circle_scenario())
        ctrl = HeadingHold(alone)
        aobs, _ = alone.reset(seed=2)
        for _ in range(50):
            obs, *_, info = env.step(np.zeros(2, np.float32))
            aobs, *_, ainfo = alone.step(ctrl.predict(aobs)[0])
            np.testing.assert_array_equal(info["state"]["eta"], ainfo["state"]["eta"])
        assert obs.shape == (23,)


def test_residual_wrapper_refuses_a_controller_without_the_protocol_or_with_bad_output():
    """An object without step() is refused at construction; a step() returning NaN fails with the controller's name."""
    with pytest.raises(ValueError, match="protocol"):
        ResidualWrapper(usv_gym.make("paper"), object())

    class Broken(HeadingHold):
        name = "broken"

        def step(self, ci, scenarios, episode_start=None):
            return np.full((1, 2), np.nan)

    env = ResidualWrapper(usv_gym.make("paper"), Broken)
    with pytest.raises(ValueError, match="controller broken"):
        env.reset(seed=0)


SCENARIO_YAML = """
    name: user-circle
    base: paper-calm
    reference: {type: Circle, radius: 8.0, omega: 0.1}
    bounds: {up0: [2.0, 2.0, 3.5], up_inf: [0.5, 0.5, 0.5], low0: [2.0, 2.0, 3.5], low_inf: [0.5, 0.5, 0.5]}
    eta0: [0.0, 0.5, 0.2]
    nu0: [0.8, 0.0, 0.1]
    horizon: 4.0
"""


def test_scenario_yaml_builds_the_same_scenario_as_python(tmp_path):
    """A scenario file gives exactly the Scenario written in Python; names and import strings resolve too."""
    path = tmp_path / "circle.yml"
    path.write_text(textwrap.dedent(SCENARIO_YAML))
    assert scenario_from_yaml(path) == circle_scenario()
    assert load_scenario(str(path)) == circle_scenario()
    assert load_scenario(f"{USER}:circle_scenario") == circle_scenario()
    assert load_scenario("paper") == usv_gym.get_scenario("paper")


@pytest.mark.parametrize(
    "line, needle",
    [
        ("horizon: -1.0", "horizon"),
        ("colour: red", "unknown key colour"),
        ("reference: {type: Spiral}", "reference.type = 'Spiral'"),
        ("reference: {type: Circle, radius: -8.0}", "radius"),
        ("reference: {type: Circle, size: 8.0}", "unknown key reference.size"),
        ("eta0: [5.0, 0.5, 0.2]", "Assumption 2"),
        ("disturbance: {type: ConstantDisturbance, force: [1.0, nan, 0.0]}", "force"),
        ("vessel: TITANIC", "vessel = 'TITANIC'"),
        ("base: moon", "base = 'moon'"),
    ],
)
def test_scenario_yaml_errors_name_the_key_and_value(tmp_path, line, needle):
    """Each bad line of a scenario file raises ValueError naming the file and the offending key."""
    lines = [ln for ln in textwrap.dedent(SCENARIO_YAML).splitlines() if ln.split(":")[0] != line.split(":")[0]]
    path = tmp_path / "bad.yml"
    path.write_text("\n".join([*lines, line]) + "\n")
    with pytest.raises(ValueError) as exc:
        scenario_from_yaml(path)
    assert needle in str(exc.value) and "bad.yml" in str(exc.value)


def test_benchmark_cli_runs_a_user_policy_on_a_user_scenario(tmp_path):
    """`python -m agents.evaluation.benchmark --policy pkg.mod:factory --scenario file.yml` benchmarks them
    beside MBC; the rows hold the user's names and the scenario's whole horizon."""
    from agents.evaluation.benchmark import main

    path = tmp_path / "circle.yml"
    path.write_text(textwrap.dedent(SCENARIO_YAML))
    out = tmp_path / "bench"
    argv = ["--out", str(out), "--episodes", "1", "--agents", "--no-progress", "--baselines", "mbc", "annc",
            "--policy", f"{USER}:make_policy",
            "--scenario", str(path), "--scenario", f"{USER}:circle_scenario"]  # fmt: skip
    assert main(argv) == 0
    rows = json.loads((out / "episodes.json").read_text())
    assert {(r["policy"], r["scenario"]) for r in rows} == {
        (p, "user-circle") for p in ("MBC", "ANNC", "make_policy")}  # fmt: skip
    assert all(r["steps"] == circle_scenario().horizon_steps for r in rows)


def test_mbc_runs_on_a_user_scenario_through_evaluate():
    """The paper's controller evaluates on a user scenario by name of the controller."""
    rows = evaluate("mbc", circle_scenario(), seeds=[0])
    assert rows[0]["policy"] == MBC.name and rows[0]["steps"] == 200


def test_cost_error_bars_never_reach_below_zero():
    """The benchmark's cost bars: mean - lower >= 0 whatever the spread; the upper bar is the std."""
    from agents.evaluation.benchmark import cost_error_bars

    mean, std = np.array([0.0, 10.0, 500.0, np.nan]), np.array([0.0, 40.0, 100.0, np.nan])
    lo, hi = cost_error_bars(mean, std)
    assert np.all(np.nan_to_num(mean) - lo >= 0) and lo.tolist() == [0.0, 10.0, 100.0, 0.0]
    assert hi.tolist() == [0.0, 40.0, 100.0, 0.0]


def test_the_example_scenario_in_the_docs_of_agents_envs_custom_builds(tmp_path):
    """The YAML block of agents.envs.custom's docstring, written to a file as a user would copy it, is a valid
    scenario with the fields it shows (it started 8 m off its circle, outside the bounds it declared)."""
    import agents.envs.custom as custom

    doc = custom.__doc__
    assert doc is not None and "::\n\n" in doc
    block = textwrap.dedent(doc.split("::\n\n", 1)[1].split("\n\n", 1)[0])
    path = tmp_path / "circle.yml"
    path.write_text(block)
    s = scenario_from_yaml(path)
    assert s.name == "circle-8m" and type(s.reference).__name__ == "Circle" and s.reference.radius == 8.0
    assert s.horizon == 60.0 and tuple(s.eta0) == (0.5, -0.5, 0.3) and tuple(s.nu0) == (0.8, 0.0, 0.1)
    env = usv_gym.make(s)
    env.reset(seed=0)
    assert env.step(np.zeros(2, np.float32))[2] is False  # inside the bounds at the start: no violation

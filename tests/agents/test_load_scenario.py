"""``load_agent(path, scenario=...)`` builds the env the agent acts in: the same env as the hand-built
``make_eval_venv`` path, action for action; by default the scenario the agent was trained on."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from agents.evaluation.evaluate import make_eval_venv
from agents.format import TRAINED_DIR
from agents.policies import load_agent
from agents.policies.load import trained_scenario

from .conftest import rewrite_agent

AGENT = "lagppo-residual-mbc-paper"  # a residual on MBC with VecNormalize: every wrapper load_agent adds
STEPS = 40
SEED = 10**9


def _actions(policy, env, seed: int = SEED, steps: int = STEPS) -> np.ndarray:
    env.seed(seed)
    obs, start, out = env.reset(), np.ones(env.num_envs, bool), []
    for _ in range(steps):
        a, _ = policy.predict(obs, episode_start=start, deterministic=True)
        out.append(a)
        obs, _, start, _ = env.step(a)
    env.close()
    return np.asarray(out)


def test_scenario_gives_the_actions_of_the_hand_built_venv():
    """``scenario="paper"`` (and ``n_envs``) acts exactly as the old positional call on a hand-built venv."""
    old = _actions(*load_agent(TRAINED_DIR / AGENT, make_eval_venv(["paper"] * 2, max_steps=STEPS)))
    new = _actions(*load_agent(AGENT, scenario="paper", n_envs=2, max_steps=STEPS))
    assert old.shape == (STEPS, 2, 2) and np.abs(old).sum() > 0
    np.testing.assert_array_equal(new, old)


def test_the_default_scenario_is_the_one_trained_on():
    assert trained_scenario(AGENT) == "paper" and trained_scenario("lagppo-scratch-lab") == "cybership-lab"
    np.testing.assert_array_equal(
        _actions(*load_agent(AGENT, max_steps=STEPS)), _actions(*load_agent(AGENT, scenario="paper", max_steps=STEPS))
    )


def test_a_bad_scenario_is_a_value_error_naming_it():
    with pytest.raises(ValueError, match="unknown scenario 'no-such-sea'"):
        load_agent(AGENT, scenario="no-such-sea")


def test_no_recorded_scenario_asks_for_one(tmp_path):
    agent = tmp_path / "a"
    shutil.copytree(TRAINED_DIR / AGENT, agent)
    rewrite_agent(agent, meta={"config": {}})
    assert trained_scenario(agent) is None
    with pytest.raises(ValueError, match="names no scenario; pass scenario="):
        load_agent(agent)
    policy, env = load_agent(agent, scenario="paper", max_steps=5)  # and with one, it loads
    assert _actions(policy, env, steps=5).shape == (5, 1, 2)


@pytest.mark.parametrize(
    "kwargs, needle",
    [({"n_envs": 0}, "n_envs must be an integer"), ({"venv": "x", "scenario": "paper"}, "either venv or scenario=")],
)
def test_bad_arguments_are_value_errors(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        load_agent(AGENT, **kwargs)

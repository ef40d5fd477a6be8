"""The env as the NMPC sees it (agents.envs.observer): the appended elements are the NMPC's own load
estimate and the input applied, at every step of a closed loop; they restart with the episode;
an agent whose manifest names an observer is loaded behind one."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from agents.envs import make_vec
from agents.envs.observer import OBSERVER_FEATURES, ObserverVecEnv
from agents.format import AgentFileError
from agents.policies import load_agent
from usv_gym.core import OBS_DIM


def test_the_appended_elements_are_the_nmpcs_estimate_and_the_applied_input():
    # the lone NMPC in the loop on the lab ship: after its decision at observation k, its load
    # estimate is what the wrapper appended to observation k, and the input it applied over the
    # previous period is the last two elements (over the actuator's scales)
    pytest.importorskip("casadi")
    from baselines.mpc import NMPC

    venv = make_vec(1, scenario="cybership-lab", max_episode_steps=8)
    venv.seed(5)
    env = ObserverVecEnv(venv)
    assert env.observation_space.shape == (OBS_DIM + len(OBSERVER_FEATURES),)
    mpc = NMPC(venv)
    scale = np.asarray(venv.envs[0].unwrapped.scenario.actuator.scale, float)
    obs, start, last = env.reset(), np.ones(1, bool), np.zeros(2)
    for k in range(12):  # an episode of 8 steps and the start of the next
        a = mpc.predict(obs[:, :OBS_DIM], episode_start=start)[0]
        np.testing.assert_allclose(obs[0, OBS_DIM : OBS_DIM + 3], mpc.d_hat[0] / scale[[0, 0, 1]], rtol=1e-6)
        np.testing.assert_allclose(obs[0, OBS_DIM + 3 :], last / scale, rtol=1e-6, atol=1e-7)
        if k in (0, 8):
            assert not obs[0, OBS_DIM:].any()  # a new episode: no estimate, no input yet
        obs, _, done, infos = env.step(a)
        last = np.zeros(2) if done[0] else np.clip(a[0], -1, 1) * scale
        if done[0]:
            assert infos[0]["terminal_observation"].shape == env.observation_space.shape
        start = done


def test_only_an_sb3_vecenv_is_wrapped_and_a_bad_time_constant_is_refused():
    with pytest.raises(ValueError, match="SB3 VecEnv"):
        ObserverVecEnv(object())
    with pytest.raises(ValueError, match="time_constant"):
        ObserverVecEnv(make_vec(1, scenario="paper"), 0.0)


def _bare_agent(tmp_path):
    import json

    from agents.evaluation.benchmark import find_agents
    from agents.format import META_FILE, TRAINED_DIR

    bare = next(d for d in find_agents(TRAINED_DIR) if json.loads((d / META_FILE).read_text())["controller"] is None)
    agent = tmp_path / "a"
    shutil.copytree(bare, agent)
    return agent


@pytest.mark.parametrize("value, needle", [(0, "must be a number > 0"), ("0.5", "must be int or float"),
                                           (True, "must be int or float")])  # fmt: skip
def test_a_forged_observer_field_is_refused_naming_it(tmp_path, value, needle):
    from .conftest import rewrite_agent

    agent = _bare_agent(tmp_path)
    rewrite_agent(agent, manifest={"observer_time_constant": value})
    with pytest.raises(AgentFileError, match=f"'observer_time_constant' {needle}"):
        load_agent(agent, make_vec(1, scenario="paper"))


def test_an_agent_that_names_an_observer_is_loaded_behind_one(tmp_path):
    # the shipped bare-env students read 21 elements: named an observer, the env they would act in
    # has 26, and the loader refuses the mismatch instead of feeding the policy other inputs
    from .conftest import rewrite_agent

    agent = _bare_agent(tmp_path)
    rewrite_agent(agent, manifest={"observer_time_constant": 0.5})
    with pytest.raises(AgentFileError, match=r"(?s)'observation_space'.*\(21,\).*env's observation space.*\(26,\)"):
        load_agent(agent, make_vec(1, scenario="paper"))

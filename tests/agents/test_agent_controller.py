"""A trained agent as the base of a residual: the observation it rebuilds from the measurement,
the exact reproduction of the agent's rollout by a zero residual, and the agent files that carry
their base."""

from __future__ import annotations

import json
import shutil
import textwrap

import numpy as np
import pytest

from agents.envs import make_vec
from agents.evaluation.evaluate import make_eval_venv
from agents.format import MANIFEST_FILE, AgentFileError
from agents.format import resolve_agent_dir as resolve_base
from agents.policies import load_agent
from agents.policies.agent_controller import AgentController
from agents.policies.registry import make_residual_vec_env
from baselines.policy import make_reader
from usv_gym.core import observe

from .conftest import write_config

STUDENT = "agents/trained/dagger-rti-held-tight-deep-lab"  # a held (5-period) distilled NMPC student
AGENT_ID = "UnderactuatedUSV-ResidualAgent-v0"

TINY = textwrap.dedent(f"""
    {AGENT_ID}:
      n_timesteps: 256
      n_envs: 2
      checkpoint_freq: 128
      env_kwargs: {{scenario: cybership-lab, mix: lab, max_episode_steps: 100, base_agent: {STUDENT},
                    scale_fraction: 0.3}}
      normalize: {{norm_obs: true, norm_reward: true}}
      policy_kwargs: {{net_arch: [16, 16], activation_fn: tanh, log_std_init: -2.0}}
      n_steps: 64
      batch_size: 64
      n_epochs: 2
""")


def test_observe_rebuilds_the_envs_observation_float_for_float_from_the_measurement():
    # The lab mix draws noise, loads and references per episode; short episodes cross resets.
    venv = make_vec(4, scenario="cybership-lab", mix="lab", max_episode_steps=90, terminate_on_violation=False)
    venv.seed(11)
    read = make_reader(venv)
    rng = np.random.default_rng(0)
    obs = venv.reset()
    for _ in range(300):
        ci, scenarios = read()
        np.testing.assert_array_equal(observe(ci, scenarios), obs)
        obs, *_ = venv.step(rng.uniform(-1, 1, (4, 2)).astype(np.float32))
    with pytest.raises(ValueError, match="one scenario per vehicle"):
        observe(ci, scenarios[:2])


def test_a_zero_residual_around_an_agent_reproduces_the_agents_own_rollout_exactly():
    # 123-step episodes: the 5-period hold schedule must restart at each reset, as the agent's own.
    n, steps = 3, 300
    venv = make_eval_venv(["cybership-lab"] * n, max_steps=123)
    venv.seed(10**9)
    policy, env = load_agent(STUDENT, venv)
    obs, state, start = env.reset(), None, np.ones(n, bool)
    own_actions, own_errors = [], []
    for _ in range(steps):
        a, state = policy.predict(obs, state, episode_start=start, deterministic=True)
        obs, _, start, infos = env.step(a)
        own_actions.append(a)
        own_errors.append([i["error"] for i in infos])
    venv2 = make_eval_venv(["cybership-lab"] * n, max_steps=123)
    venv2.seed(10**9)
    res = make_residual_vec_env(venv2, "agent", controller_kwargs={"path": STUDENT}, scale_fraction=0.3)
    obs = res.reset()
    base_actions, errors = [obs[:, -2:]], []
    for _ in range(steps):
        obs, _, _, infos = res.step(np.zeros((n, 2), np.float32))
        base_actions.append(obs[:, -2:])
        errors.append([i["error"] for i in infos])
    np.testing.assert_array_equal(np.array(errors), np.array(own_errors))
    # each observation shows the base action of the coming period: the agent's next action
    np.testing.assert_array_equal(np.array(base_actions[:-1]), np.array(own_actions))


def test_the_base_acts_only_at_its_decision_steps_and_holds_in_between():
    venv = make_eval_venv(["cybership-lab"], max_steps=50)
    venv.seed(3)
    ctrl = AgentController(venv, STUDENT)
    assert ctrl.hold == 5
    read = make_reader(venv)
    venv.reset()
    taus = []
    rng = np.random.default_rng(1)
    for k in range(12):
        ci, scenarios = read()
        taus.append(ctrl.step(ci, scenarios, np.array([k == 0])))
        venv.step(rng.uniform(-1, 1, (1, 2)).astype(np.float32))  # other actions: other states
    taus = np.array(taus)[:, 0]
    for k in range(12):
        np.testing.assert_array_equal(taus[k], taus[5 * (k // 5)])
    assert not np.array_equal(taus[0], taus[5]) or not np.array_equal(taus[5], taus[10])


@pytest.fixture(scope="module")
def residual_agent(tmp_path_factory):
    """A residual around the shipped student, trained for 256 steps through the CLI (read-only)."""
    from agents.training.train import main

    tmp = tmp_path_factory.mktemp("residual_agent")
    cfg = write_config(tmp, TINY, "tiny.yml")
    out = tmp / "run"
    assert main(["--algo", "ppo", "--env", AGENT_ID, "--seed", "3", "--out", str(out), "--config", str(cfg),
                 "--no-progress"]) == 0  # fmt: skip
    return out


def test_a_residual_agent_carries_its_base_and_refuses_a_replaced_one(tmp_path, residual_agent):
    out = residual_agent
    man = json.loads((out / MANIFEST_FILE).read_text())
    assert man["controller"] == "agent" and man["residual_kwargs"]["controller_kwargs"]["path"] == "base"
    assert sorted(p.name for p in (out / "base").iterdir()) == sorted(
        [MANIFEST_FILE, *json.loads((resolve_base(STUDENT) / MANIFEST_FILE).read_text())["files"]]
    )
    moved = tmp_path / "elsewhere" / "agent"  # the directory works wherever it is copied
    shutil.copytree(out, moved)
    venv = make_eval_venv(["cybership-lab"] * 2, max_steps=20)
    policy, env = load_agent(moved, venv)
    assert env.observation_space.shape == (23,)
    # a base replaced by another agent (consistently re-hashed) no longer matches the residual
    base_manifest = moved / "base" / MANIFEST_FILE
    base_manifest.write_text(base_manifest.read_text().replace('"format_version"', ' "format_version"'))
    with pytest.raises(AgentFileError, match="base agent was replaced"):
        load_agent(moved, make_eval_venv(["cybership-lab"], max_steps=20))
    shutil.rmtree(moved / "base")
    with pytest.raises(AgentFileError, match="base agent is missing"):
        load_agent(moved, make_eval_venv(["cybership-lab"], max_steps=20))


def test_only_a_bare_env_agent_can_be_a_base(tiny_agent, tmp_path):
    venv = make_eval_venv(["paper"], max_steps=20)
    with pytest.raises(ValueError, match="is a residual agent"):
        AgentController(venv, tiny_agent)
    with pytest.raises(ValueError, match="no such directory"):
        AgentController(venv, tmp_path / "nothing-here")
    with pytest.raises(ValueError, match="controller_kwargs"):
        make_residual_vec_env(venv, "agent")


def test_the_config_asks_for_a_base_exactly_where_there_is_one():
    from agents.training.config import parse_entry

    entry = {"n_timesteps": 10, "env_kwargs": {"scenario": "cybership-lab"}}
    with pytest.raises(ValueError, match="missing key env_kwargs.base_agent"):
        parse_entry("ppo", AGENT_ID, entry)
    with pytest.raises(ValueError, match="env_kwargs.base_agent"):
        parse_entry("ppo", "UnderactuatedUSV-ResidualMBC-v0",
                    {"n_timesteps": 10, "env_kwargs": {"base_agent": STUDENT}})  # fmt: skip
    with pytest.raises(ValueError, match="env_kwargs.base_agent"):
        parse_entry("ppo", "UnderactuatedUSV-v0", {"n_timesteps": 10, "env_kwargs": {"base_agent": STUDENT}})
    cfg = parse_entry("ppo", AGENT_ID, {"n_timesteps": 10, "env_kwargs": {"base_agent": STUDENT}})
    assert cfg.controller == "agent"
    assert cfg.env_kwargs.residual_kwargs()["controller_kwargs"] == {"path": STUDENT}


def test_the_benchmark_and_validation_pair_a_residual_with_its_base_agent(residual_agent, capsys):
    from agents.evaluation.benchmark import _base_name
    from agents.evaluation.evaluate import trained_policy
    from agents.evaluation.validate import main

    assert _base_name(trained_policy(residual_agent)) == "dagger-rti-held-tight-deep-lab"
    assert main([str(residual_agent), "--episodes", "1", "--max-steps", "20"]) == 0
    assert "dagger-rti-held-tight-deep-lab (base)" in capsys.readouterr().out


def test_bench_times_a_residual_with_its_base_beside_the_teacher_of_that_base(residual_agent, monkeypatch):
    # the base student runs inside the env step: its steps are part of the residual's inference
    import time

    from agents.lab.teacher_timing import bench, taught_meta

    assert taught_meta(residual_agent)["expert_params"] == {"solver": "rti", "tighten": 0.15}
    assert taught_meta(STUDENT) == json.loads((resolve_base(STUDENT) / "meta.json").read_text())
    step = AgentController.step

    def slow(self, *args, **kwargs):
        time.sleep(0.004)
        return step(self, *args, **kwargs)

    monkeypatch.setattr(AgentController, "step", slow)
    res = bench(residual_agent, scenario="cybership-lab", steps=10, repeats=1, reference="mbc")
    assert res["per_step_s"]["student"]["min"] >= 0.004

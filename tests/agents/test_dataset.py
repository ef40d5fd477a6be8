"""``usv-dataset``: a policy's episodes as a Minari dataset that loads back with ``minari.load_dataset``,
whose observations and actions are those of a fresh rollout of the same policy and seeds, whose actions
replayed in the recovered env give its observations again, with the constraint infos and the seeds in
its metadata."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

import usv_gym
from agents.evaluation import dataset as ds_cli
from agents.evaluation.evaluate import evaluate
from baselines import CONTROLLERS
from usv_gym.cli import run_cli

SEED = 10**9
STEPS = 100


@pytest.fixture
def minari(tmp_path, monkeypatch):
    """Minari, writing its datasets under ``tmp_path`` (it reads MINARI_DATASETS_PATH at each call)."""
    mod = pytest.importorskip("minari")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    return mod


def _write(capsys, argv):
    code = run_cli(ds_cli.main, argv, prog="usv-dataset")
    out = capsys.readouterr()
    assert code == 0, out.err
    return out.out


def _fresh_mbc(scenario: str, seed: int, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """MBC's episode on its own bare env, without the dataset's recorder or rollout loop."""
    venv = DummyVecEnv([lambda: usv_gym.make(scenario, terminate_on_violation=False, max_episode_steps=steps)])
    ctrl = CONTROLLERS["mbc"](venv)
    venv.seed(seed)
    obs = venv.reset()
    observations, actions, start = [obs[0]], [], np.ones(1, bool)
    for _ in range(steps):
        a = ctrl.predict(obs, episode_start=start)[0]
        obs, _, start, infos = venv.step(a)
        actions.append(a[0])
        observations.append(infos[0]["terminal_observation"] if start[0] else obs[0])
    assert start[0]  # the episode ended at the cap
    venv.close()
    return np.asarray(observations), np.asarray(actions)


def test_mbc_dataset_loads_back_and_equals_a_fresh_rollout(minari, capsys):
    out = _write(capsys, ["--policy", "mbc", "--scenario", "paper-noisy", "--episodes", "2", "--seed", str(SEED),
                          "--max-steps", str(STEPS), "--out", "usv/paper-noisy/mbc-v0"])  # fmt: skip
    assert "minari.load_dataset('usv/paper-noisy/mbc-v0')" in out
    data = minari.load_dataset("usv/paper-noisy/mbc-v0")
    assert data.total_episodes == 2 and data.total_steps == 2 * STEPS
    rows = evaluate("mbc", "paper-noisy", seeds=[SEED, SEED + 1], max_steps=STEPS, t_steady=0.0)
    for k, ep in enumerate(data.iterate_episodes()):
        obs, actions = _fresh_mbc("paper-noisy", SEED + k, STEPS)
        np.testing.assert_array_equal(ep.observations, obs)
        np.testing.assert_array_equal(ep.actions, actions)
        assert ep.truncations[-1] and not ep.terminations.any()
        # the constraint record of every step, the reset's first: the evaluation's numbers
        assert ep.infos["margin"].shape == (STEPS + 1, 3) and ep.infos["violation"].dtype == bool
        assert ep.infos["cost"][1:].sum() == rows[k]["episode_cost"]
        np.testing.assert_allclose(ep.rewards.sum(), rows[k]["env_return"], rtol=1e-12)
        np.testing.assert_allclose(ep.infos["margin"][1:].min(), rows[k]["min_margin"], rtol=1e-12)
    meta = data.storage.metadata
    assert meta["usv_gym"]["seeds"] == [SEED, SEED + 1] and meta["usv_gym"]["scenario"] == "paper-noisy"
    assert meta["usv_gym"]["policy"] == "MBC" and meta["algorithm_name"] == "MBC"
    assert data.spec.env_spec.kwargs == {"scenario": "paper-noisy", "terminate_on_violation": False}
    assert data.spec.env_spec.max_episode_steps == STEPS


def test_a_shipped_agents_dataset_replays_in_the_recovered_env(minari, capsys, tmp_path):
    """A residual agent (its actions composed with MBC's), written to a directory: the recovered env,
    reset with each episode's seed and given the recorded actions, gives the recorded observations."""
    target = tmp_path / "mine" / "residual-v0"
    out = _write(capsys, ["--policy", "lagppo-residual-mbc-paper", "--scenario", "paper-noisy", "--episodes", "2",
                          "--max-steps", str(STEPS), "--out", str(target)])  # fmt: skip
    assert f"MINARI_DATASETS_PATH={target.parent} minari.load_dataset('residual-v0')" in out
    data = minari.MinariDataset(target / "data")
    assert data.storage.metadata["usv_gym"]["seeds"] == [SEED, SEED + 1]
    env = data.recover_environment()
    for k, ep in enumerate(data.iterate_episodes()):
        obs, _ = env.reset(seed=SEED + k)
        np.testing.assert_array_equal(ep.observations[0], obs)
        for t, a in enumerate(ep.actions):
            obs, reward, terminated, truncated, info = env.step(a)
            np.testing.assert_array_equal(ep.observations[t + 1], obs)
            assert reward == ep.rewards[t] and info["violation"] == ep.infos["violation"][t + 1]
        assert truncated and not terminated
    env.close()


def test_an_existing_dataset_is_refused_before_the_episodes(minari, capsys, monkeypatch):
    argv = ["--policy", "mbc", "--episodes", "1", "--max-steps", "5", "--out", "usv/x-v0"]
    _write(capsys, argv)

    def never(*args, **kwargs):
        raise AssertionError("the episodes ran")

    monkeypatch.setattr(ds_cli, "collect_episodes", never)
    assert run_cli(ds_cli.main, argv, prog="usv-dataset") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "a Minari dataset 'usv/x-v0' already exists" in err


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--out", "usv/no-version"], "'usv/no-version' is not a Minari dataset id; it must end in -v<version>"),
        (["--out", "x-v0", "--scenario", "no-such-sea"], "unknown scenario 'no-such-sea'"),
        (["--out", "x-v0", "--episodes", "0"], "--episodes must be >= 1"),
    ],
)
def test_user_errors_are_one_line(minari, capsys, argv, needle):
    assert run_cli(ds_cli.main, ["--policy", "mbc", *argv], prog="usv-dataset") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("usv-dataset: error: ") and needle in err, err


def test_a_scenario_the_env_spec_cannot_name_is_refused():
    scen = usv_gym.get_scenario("paper").replace(name="my-sea")
    with pytest.raises(ValueError, match="'my-sea' is not a registered scenario"):
        ds_cli.env_spec(scen)


def test_without_minari_it_is_one_line_naming_the_extra(capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "minari", None)  # import minari raises ImportError
    code = run_cli(ds_cli.main, ["--policy", "mbc", "--out", "x-v0"], prog="usv-dataset")
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "pip install 'usv-gym[data]'" in err and "Traceback" not in err

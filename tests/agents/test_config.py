"""Hyperparameter YAML: the shipped files load; every bad entry fails with the key and the value."""

from __future__ import annotations

import textwrap

import pytest
import torch.nn as nn

from agents.training.config import ALGOS, HYPERPARAMS_DIR, LinearSchedule, load_config, load_file, parse_entry

MBC_ID = "UnderactuatedUSV-ResidualMBC-v0"


def _entry(**extra):
    base = {"n_timesteps": 1000, "policy_kwargs": {"net_arch": [8, 8]}}
    base.update(extra)
    return base


def test_shipped_yaml_files_load_into_frozen_configs():
    """Every entry of agents/training/hyperparams/*.yml validates; configs are frozen and map to SB3 keywords."""
    n = 0
    for algo in ALGOS:
        for env_id, cfg in load_file(HYPERPARAMS_DIR / f"{algo}.yml", algo).items():
            assert cfg.algo == algo and cfg.env_id == env_id
            kw = cfg.algo_kwargs()
            assert isinstance(kw, dict) and "policy_kwargs" not in kw
            pk = cfg.policy_kwargs.to_sb3()
            assert issubclass(pk["activation_fn"], nn.Module)
            with pytest.raises(AttributeError):
                cfg.n_timesteps = 1  # frozen
            n += 1
    assert n >= 4


def test_schedules_net_arch_mappings_and_action_noise_are_parsed_without_eval():
    """'lin_<x>' becomes a LinearSchedule, net_arch mappings stay mappings, TD3 noise is built from its keys."""
    cfg = parse_entry("ppo", MBC_ID, _entry(learning_rate="lin_3e-4", clip_range="lin_0.2",
                                            policy_kwargs={"net_arch": {"pi": [16], "vf": [32, 32]}}))  # fmt: skip
    kw = cfg.algo_kwargs()
    assert isinstance(kw["learning_rate"], LinearSchedule) and kw["learning_rate"](0.5) == pytest.approx(1.5e-4)
    assert cfg.policy_kwargs.to_sb3()["net_arch"] == {"pi": [16], "vf": [32, 32]}
    td3 = parse_entry("td3", "UnderactuatedUSV-v0", _entry(noise_type="normal", noise_std=0.3)).algo_kwargs()
    assert "noise_type" not in td3 and td3["action_noise"]._sigma.tolist() == [0.3, 0.3]


@pytest.mark.parametrize(
    "algo,extra,needle",
    [
        ("sac", {"batch_size": "256"}, "batch_size = '256'"),
        ("sac", {"batch_size": 0}, "batch_size = 0"),
        ("sac", {"learning_rate": -1e-3}, "learning_rate = -0.001"),
        ("sac", {"learning_rate": "__import__('os')"}, "learning_rate = \"__import__('os')\""),
        ("sac", {"learning_rate": "lin_abc"}, "learning_rate = 'lin_abc'"),
        ("sac", {"ent_coef": "auto_-1"}, "ent_coef = 'auto_-1'"),
        ("sac", {"gamma": 1.5}, "gamma = 1.5"),
        ("sac", {"n_steps": 128}, "unknown key n_steps"),
        ("ppo", {"buffer_size": 10}, "unknown key buffer_size"),
        ("ppo", {"n_steps": 100, "batch_size": 64}, "batch_size = 64"),
        ("sac", {"use_sde": "yes"}, "use_sde = 'yes'"),
        ("sac", {"policy_kwargs": {"net_arch": [64, "64"]}}, "policy_kwargs.net_arch = [64, '64']"),
        ("sac", {"policy_kwargs": {"net_arch": {"actor": [64]}}}, "policy_kwargs.net_arch"),
        ("sac", {"policy_kwargs": {"activation_fn": "nn.ReLU"}}, "policy_kwargs.activation_fn = 'nn.ReLU'"),
        (
            "sac",
            {"policy_kwargs": {"features_extractor_class": "x"}},
            "unknown key policy_kwargs.features_extractor_class",
        ),
        ("sac", {"env_kwargs": {"scenario": "moon"}}, "env_kwargs.scenario = 'moon'"),
        ("sac", {"env_kwargs": {"scale": [100]}}, "env_kwargs.scale = [100]"),
        ("sac", {"env_kwargs": {"mix": "all"}}, "env_kwargs.mix = 'all'"),
        ("sac", {"shaping": {"margin_threshold": 2.0}}, "shaping.margin_threshold = 2.0"),
        ("sac", {"normalize": {"norm_obs": 1}}, "normalize.norm_obs = 1"),
        ("sac", {"n_timesteps": 1.5}, "n_timesteps = 1.5"),
        ("td3", {"noise_type": "pink"}, "noise_type = 'pink'"),
    ],
)
def test_bad_entries_raise_value_error_naming_key_and_value(algo, extra, needle):
    """A bad key or value raises ValueError whose message names the key and shows the value."""
    with pytest.raises(ValueError) as exc:
        parse_entry(algo, MBC_ID, _entry(**extra), source="test.yml")
    assert needle in str(exc.value) and "test.yml" in str(exc.value)


def test_residual_keys_are_refused_for_the_bare_env_and_unknown_ids_or_algos():
    """The bare env takes no residual scale; an unknown env id or algorithm is named in the error."""
    with pytest.raises(ValueError, match="unknown key env_kwargs.scale"):
        parse_entry("td3", "UnderactuatedUSV-v0", _entry(env_kwargs={"scale": [1, 1]}))
    with pytest.raises(ValueError, match="'CartPole-v1'"):
        parse_entry("sac", "CartPole-v1", _entry())
    with pytest.raises(ValueError, match="'dqn'"):
        load_config("dqn", MBC_ID)
    with pytest.raises(ValueError, match="missing key n_timesteps"):
        parse_entry("sac", MBC_ID, {"batch_size": 8})


def test_load_file_uses_safe_load(tmp_path):
    """A YAML python tag is refused (nothing is constructed from the file), as a ValueError naming the file,
    the line and the tag."""
    path = tmp_path / "sac.yml"
    path.write_text(
        textwrap.dedent(f"""
        {MBC_ID}:
          n_timesteps: !!python/object/apply:os.getcwd []
    """)
    )
    with pytest.raises(ValueError, match=r"sac.yml, line 3, column \d+: invalid YAML: .*python/object/apply:os.getcwd"):
        load_file(path, "sac")
    path.write_text("- just\n- a list\n")
    with pytest.raises(ValueError, match="must map env ids"):
        load_file(path, "sac")

"""A missing optional extra is named in one line with the command that installs it, never a bare
``ModuleNotFoundError`` from deep inside."""

from __future__ import annotations

import importlib.util
import sys

import pytest

import baselines.mpc
import usv_gym
from baselines import CONTROLLERS
from usv_gym.cli import MissingExtra


@pytest.fixture
def no_casadi(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "casadi" else real(name, *a))


def test_the_mpc_without_casadi_names_the_extra(no_casadi, capsys):
    with pytest.raises(MissingExtra, match=r"pip install 'usv-gym\[mpc\]'"):
        baselines.mpc.NMPC  # noqa: B018
    assert baselines.mpc.feasibility_cli() == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "usv-feasibility: error:" in err and "usv-gym[mpc]" in err


def test_the_nmpc_by_name_without_casadi_names_the_extra(monkeypatch):
    for name in [n for n in sys.modules if n == "casadi" or n.startswith("casadi.")]:
        monkeypatch.setitem(sys.modules, name, None)  # importing any of it now fails
    monkeypatch.setitem(sys.modules, "casadi", None)
    monkeypatch.delitem(sys.modules, "baselines.mpc.policy", raising=False)
    with pytest.raises(MissingExtra, match=r"NMPC needs the mpc extra: pip install 'usv-gym\[mpc\]'"):
        CONTROLLERS["nmpc"](usv_gym.make("paper"))


def test_the_sb3_adapter_without_stable_baselines3_names_the_extra(monkeypatch):
    for name in [n for n in sys.modules if n == "stable_baselines3" or n.startswith("stable_baselines3.")]:
        monkeypatch.setitem(sys.modules, name, None)  # importing any of it now fails
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)
    monkeypatch.delitem(sys.modules, "usv_gym.sb3_vec", raising=False)
    with pytest.raises(MissingExtra, match=r"make_sb3_vec needs Stable-Baselines3: pip install 'usv-gym\[rl\]'"):
        usv_gym.make_sb3_vec(2)


def test_a_missing_extra_is_a_one_line_cli_error(capsys):
    from usv_gym.cli import run_cli

    def main(argv):
        raise MissingExtra("this needs the mpc extra: pip install 'usv-gym[mpc]'")

    assert run_cli(main, [], prog="tool") == 2
    assert capsys.readouterr().err.count("\n") == 1

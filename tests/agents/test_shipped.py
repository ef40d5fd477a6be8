"""The shipped agents: exactly the families the sweep file marks ``ship: true``, found by name
from anywhere (the installed package's directory, not the working directory)."""

from __future__ import annotations

from pathlib import Path

import pytest

from agents.evaluation.benchmark import find_agents
from agents.evaluation.evaluate import evaluate
from agents.format import TRAINED_DIR, resolve_agent_dir
from agents.lab.sweep import load_sweep

ROOT = Path(__file__).resolve().parents[2]


def test_the_shipped_agents_are_the_families_marked_ship():
    spec = load_sweep(ROOT / "experiments" / "sweeps" / "main.yml")
    marked = sorted(f.name for f in spec.families if f.ship)
    assert len(marked) >= 5 and len(marked) < len(spec.families)  # a handful, not every family
    assert sorted(d.name for d in find_agents(TRAINED_DIR)) == marked


def test_a_shipped_agent_resolves_by_name_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    name = find_agents(TRAINED_DIR)[0].name
    assert resolve_agent_dir(name) == TRAINED_DIR / name
    assert resolve_agent_dir(f"agents/trained/{name}") == TRAINED_DIR / name
    with pytest.raises(ValueError, match="no such directory"):
        resolve_agent_dir("no-such-agent")


def test_evaluate_takes_a_shipped_agents_name(tmp_path, monkeypatch):
    """By name or by path: the same rows."""
    path = TRAINED_DIR / "ppo-residual-mbc-degraded"
    by_path = evaluate(str(path), "paper", seeds=[10**9], max_steps=40)
    monkeypatch.chdir(tmp_path)
    by_name = evaluate("ppo-residual-mbc-degraded", "paper", seeds=[10**9], max_steps=40)

    def same(rows):  # every metric but the wall time, NaN equal to NaN
        return [repr({k: v for k, v in r.items() if k != "wall_time_s"}) for r in rows]

    assert same(by_name) == same(by_path) and by_name[0]["steps"] == 40
    with pytest.raises(ValueError, match="the name of a shipped agent"):
        evaluate("no-such-agent", "paper", seeds=[10**9], max_steps=40)

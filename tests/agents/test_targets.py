"""Family-versus-base comparison (agents.lab.targets) on a hand-made case."""

from __future__ import annotations

import pytest

from agents.lab.targets import compare


def _row(fam, tseed, seed, cost, viol, e1=0.1, e2=0.0):
    return {"family": fam, "train_seed": tseed, "scenario": "s", "seed": seed, "episode_cost": cost,
            "violated": viol, "rms_e1": e1, "rms_e2": e2}  # fmt: skip


def test_pairing_by_episode_and_turned_share():
    # base: episode 0 clean, episode 1 violates (cost 100); family (2 seeds): seed A violates
    # episode 0 (turned), seed B keeps it clean with twice the position error; both halve episode 1
    rows = [_row("MBC", -1, 0, 0, False, 0.1), _row("MBC", -1, 1, 100, True),
            _row("F", 1, 0, 5, True, 0.1), _row("F", 1, 1, 50, True),
            _row("F", 2, 0, 0, False, 0.2), _row("F", 2, 1, 50, True)]  # fmt: skip
    (c,) = compare(rows)
    assert c["base_clean_episodes"] == 2  # episode 0, for each of the 2 training seeds
    assert c["turned_violating"] == pytest.approx(0.5)
    assert c["violation_rate"] == pytest.approx(0.75) and c["violation_rate_base"] == pytest.approx(0.5)
    assert c["iqm_cost_base"] == pytest.approx(50.0)  # 2 values: nothing trimmed
    assert c["iqm_cost"] == pytest.approx(27.5)  # 4 values [0, 5, 50, 50]: middle two
    assert c["cost_ratio"] == pytest.approx(0.55)
    assert c["rms_position_ratio"] == pytest.approx(0.15 / 0.1)


def test_zero_base_cost_has_no_ratio():
    rows = [_row("MBC", -1, 0, 0, False), _row("F", 1, 0, 0, False)]
    (c,) = compare(rows)
    assert c["cost_ratio"] is None and c["turned_violating"] == 0.0


def test_each_comparison_carries_its_scenarios_feasibility_verdict():
    # the verdict comes from the mapping given (the feasibility tool's), "unverified" without one
    rows = [_row("MBC", -1, 0, 0, False), _row("F", 1, 0, 0, False)]
    assert compare(rows, verdicts={"s": "feasible"})[0]["verdict"] == "feasible"
    assert compare(rows)[0]["verdict"] == "unverified"

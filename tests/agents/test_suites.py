"""The generalisation suite (agents.evaluation.suites): cases are valid scenarios outside the training mixes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.envs.mixes import draw_lab, draw_paper_wide
from agents.evaluation.suites import CASES, SUITES, get_case, suite, verdicts
from usv_gym.references import FigureEight
from usv_gym.scenarios import SCENARIOS, get_scenario


def test_every_case_builds_named_and_distinct_from_the_benchmark():
    # each case is a validated Scenario carrying its own name, none shadows a benchmark scenario
    for name in CASES:
        assert get_case(name).name == name
        assert name not in SCENARIOS
    assert get_case("nope", missing_ok=True) is None
    with pytest.raises(ValueError, match="unknown suite case"):
        get_case("nope")
    assert [s.name for s in suite("paper")][-1] == "cybership-lab"


def test_cases_lie_outside_the_training_mixes():
    # what the suite varies is never drawn in training: figure-eight references, lab speeds above
    # 0.35 m/s, damping errors beyond [0.6, 1.4] (lab) / [0.5, 1.5] (paper), noise above x 1.5
    rng = np.random.default_rng(0)
    lab = [draw_lab(rng) for _ in range(300)]
    paper = [draw_paper_wide(rng) for _ in range(300)]
    assert isinstance(get_case("lab-figure-eight").reference, FigureEight)
    assert not any(isinstance(s.reference, FigureEight) for s in lab + paper)
    assert get_case("lab-fast").reference.speed > max(getattr(s.reference, "speed", 0.0) for s in lab)
    base = get_scenario("cybership-lab")
    for name, lo, hi in (("lab-damping-low", 0.6, 1.4), ("lab-damping-high", 0.6, 1.4)):
        r = get_case(name).nominal.X_u / base.vessel.X_u
        assert not lo <= r <= hi
    max_noise = max(s.noise.eta_std[0] for s in lab)
    assert get_case("lab-high-noise").noise.eta_std[0] > max_noise


def test_initial_edge_is_inside_the_band_near_its_edge():
    # Assumption 2 still holds (Scenario validates it) and the x error is 0.9 of the upper band
    s = get_case("lab-initial-edge")
    e0 = np.asarray(s.eta0) - s.reference.evaluate(np.zeros(1)).eta[0]
    assert e0[0] == pytest.approx(0.9 * s.bounds.up0[0])


def test_verdicts_read_the_feasibility_tool_or_say_unverified(tmp_path):
    # without evidence every case is "unverified"; a feasibility.json entry sets that case's verdict
    assert set(verdicts([]).values()) == {"unverified"}
    p = tmp_path / "feasibility.json"
    p.write_text(json.dumps({"lab-fast": {"verdict": "feasible"}, "cybership-lab": {"verdict": "feasible"}}))
    v = verdicts(p)
    assert v["lab-fast"] == "feasible" and v["cybership-lab"] == "feasible" and v["lab-damping-low"] == "unverified"
    assert set(SUITES["lab"]) <= set(v)


def test_verdicts_merge_files_later_wins_and_default_reads_the_shipped_results(tmp_path):
    # several files are merged (the later one wins on a name both have); the default is exactly
    # the shipped results that exist
    from agents.evaluation.suites import FEASIBILITY_FILES

    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps({"lab-fast": {"verdict": "feasible"}, "paper-6x": {"verdict": "unclear"}}))
    b.write_text(json.dumps({"paper-6x": {"verdict": "infeasible"}}))
    b.write_text(json.dumps({"paper-6x": {"verdict": "infeasible"}, "paper-2x": {"verdict": "unclear"}}))
    v = verdicts([a, b])
    assert (v["lab-fast"], v["paper-6x"], v["lab-slow-line"]) == ("feasible", "infeasible", "unverified")
    assert v["paper-2x"] == "unclear"  # a benchmark scenario no suite names keeps its verdict
    assert verdicts() == verdicts([f for f in FEASIBILITY_FILES if f.exists()])


def test_assess_cases_refuses_unknown_cases_and_keeps_finished_ones(tmp_path):
    # a name outside the suite is refused before anything runs; a case already assessed with the
    # same seeds is kept as it is (resumable), without running the tool again
    from agents.evaluation.suites import assess_cases

    with pytest.raises(ValueError, match="paper-nope"):
        assess_cases(tmp_path, ["paper-nope"], [1])
    kept = {"scenario": "lab-fast", "verdict": "feasible", "seeds": [7], "steps_outside_oracle": [0],
            "min_margin_oracle": 0.1, "first_violation_oracle": None, "evidence": "x",
            "needs": {"force": 0.5, "moment": 0.2, "no_trim_fraction": 0.0},
            "limits": {"force": 2.0, "moment": 1.5}}  # fmt: skip
    (tmp_path / "feasibility.json").write_text(json.dumps({"lab-fast": kept}))
    done = assess_cases(tmp_path, ["lab-fast"], [7], report=lambda _: None)
    assert done == {"lab-fast": kept} and "lab-fast" in (tmp_path / "feasibility.md").read_text()

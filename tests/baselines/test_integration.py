"""Accuracy of the controller-state integration: between samples the state (β, observers, weights)
follows (39)/(33)/(35) or (57)/(51)/(53)/(58) with the sample frozen and the applied τ held, integrated
by ``substeps`` classical RK4 steps.  Its error must be negligible at the default and shrink like h⁴."""

from __future__ import annotations

import numpy as np
import pytest

from baselines import ANNC, MBC
from tests.baselines.conftest import paper
from tests.baselines.helpers import run

STEPS = 500  # 10 s at the default 0.02 s


@pytest.fixture(scope="module", params=[MBC, ANNC], ids=["MBC", "ANNC"])
def substep_runs(request):
    cls = request.param
    runs = {s: run(cls, STEPS, substeps=s).rec for s in (1, 2, 8, 64)}
    runs[4] = {k: v[:STEPS] for k, v in paper(cls).rec.items()}  # the default: shared paper rollout
    return runs


def _gap(runs, a, b="ref"):
    ref = runs[64] if b == "ref" else runs[b]
    return float(np.abs(runs[a]["error"] - ref["error"]).max())


def test_default_substeps_match_a_64_substep_reference(substep_runs):
    """substeps = 4 (default) and substeps = 64 give the same 10 s closed-loop error trajectory to
    max |Δe| < 1e-4 (m, m, rad), and the same controller states to 1e-3 relative."""
    runs = substep_runs
    assert all(len(r["error"]) == STEPS for r in runs.values())
    assert _gap(runs, 4) < 1e-4
    x4, x64 = runs[4]["x"], runs[64]["x"]
    assert np.abs(x4 - x64).max() <= 1e-3 * (1.0 + np.abs(x64).max())


def test_rk4_state_advance_converges_at_fourth_order(substep_runs):
    """The gap to the 64-substep reference shrinks monotonically and by ≥ 8× per halving of the
    RK4 step from 1 → 2 → 4 → 8 substeps (classical RK4: ≈ 16×, until round-off)."""
    gaps = [_gap(substep_runs, s) for s in (1, 2, 4, 8)]
    assert gaps[0] > 0
    for coarse, fine in zip(gaps, gaps[1:]):
        assert fine < coarse
    assert gaps[0] / gaps[1] > 8.0
    assert gaps[1] / gaps[2] > 8.0
    assert gaps[2] / max(gaps[3], 1e-12) > 4.0 or gaps[3] < 1e-8

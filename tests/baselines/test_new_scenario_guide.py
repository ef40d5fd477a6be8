"""The claims of docs/new-scenario.md about the 8 m circle, checked: with §5's bounds and gains MBC
leaves the heading band first, within half a second; the transverse functions' bounds are the
numbers the guide gives."""

from __future__ import annotations

import math

import numpy as np
import pytest

import usv_gym
from baselines import MBC, MBCParams
from baselines.rollout import rollout


def _circle() -> usv_gym.Scenario:
    return usv_gym.get_scenario("paper-calm").replace(
        name="circle-8m", reference=usv_gym.Circle(radius=8.0, omega=0.1), eta0=(0.0, 0.5, 0.2),
        nu0=(0.8, 0.0, 0.1), horizon=60.0,
    )  # fmt: skip


def test_transverse_function_bounds_of_the_guide():
    """|h_1| <= ε1 ε2 π/(4 m22) = 0.56 m/s and |h_2| <= ε1 ε2 π/(4 m23) = 17 rad/s with §5's gains (30)."""
    p, q = usv_gym.PAPER_TABLE1, MBCParams()
    assert q.eps1 * q.eps2 * math.pi / (4 * p.m22) == pytest.approx(0.56, abs=0.005)
    assert q.eps1 * q.eps2 * math.pi / (4 * p.m23) == pytest.approx(17.2, abs=0.05)


def test_mbc_on_the_guides_circle_leaves_the_heading_band_first_within_half_a_second():
    """The guide's example: the first violation is the heading's, at 0.36 s."""
    tr = rollout(MBC, _circle(), max_steps=50)
    k = int(np.argmax(tr.violation))
    assert tr.violation.any() and tr.t[k] + _circle().dt == pytest.approx(0.36, abs=1e-9)
    assert tr.margin[k, 2] < 0 and tr.margin[k, 0] > 0 and tr.margin[k, 1] > 0

"""An evaluation whose episodes end before the steady window says so (its steady-state columns
are NaN), and one that reaches it does not."""

from __future__ import annotations

import math
import warnings

import pytest

from agents.evaluation.evaluate import evaluate


def test_episodes_shorter_than_the_steady_window_warn():
    with pytest.warns(UserWarning, match=r"\['paper'\] end before the steady window t > 30 s"):
        rows = evaluate("mbc", "paper", seeds=[0], max_steps=50)
    assert math.isnan(rows[0]["rms_e1"])


def test_episodes_that_reach_the_steady_window_do_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        rows = evaluate("mbc", "paper", seeds=[0], max_steps=100, t_steady=1.0)  # 2 s > 1 s
    assert math.isfinite(rows[0]["rms_e1"])

"""IQM and stratified-bootstrap intervals (agents.evaluation.stats) against hand-computed cases."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.evaluation import stats


def test_iqm_hand_computed():
    # 8 values: cut 2 at each end, mean of 3, 4, 5, 6 = 4.5; an outlier at the top does not move it
    assert stats.iqm(np.arange(1, 9)) == pytest.approx(4.5)
    assert stats.iqm(np.array([1, 2, 3, 4, 5, 6, 7, 1e6])) == pytest.approx(4.5)
    # 5 values: floor(5/4) = 1 cut each end -> mean(2, 3, 4) = 3
    assert stats.iqm(np.array([5.0, 1.0, 4.0, 2.0, 3.0])) == pytest.approx(3.0)
    # fewer than 4 values: nothing cut, plain mean
    assert stats.iqm(np.array([1.0, 2.0, 6.0])) == pytest.approx(3.0)
    # along an axis: each row on its own
    np.testing.assert_allclose(stats.iqm(np.array([np.arange(8.0), 10 + np.arange(8.0)]), axis=1), [3.5, 13.5])


def test_iqm_equals_scipy_trim_mean():
    # the definition used by rliable (scipy.stats.trim_mean with 25 % cut) on random data
    from scipy.stats import trim_mean

    rng = np.random.default_rng(0)
    for n in (4, 7, 10, 33):
        x = rng.normal(size=n)
        assert stats.iqm(x) == pytest.approx(trim_mean(x, 0.25))


def test_iqm_rejects_bad_input():
    # empty and non-finite scores raise ValueError instead of returning NaN
    with pytest.raises(ValueError, match="empty"):
        stats.iqm(np.array([]))
    with pytest.raises(ValueError, match="finite"):
        stats.iqm(np.array([1.0, np.nan]))


def test_constant_data_gives_zero_width_interval():
    # every resample of constant scores has the same statistic: lo = estimate = hi
    x = np.full((5, 10), 7.0)
    ci = stats.interval_estimate(x, stats.iqm, reps=500)
    assert (ci.lo, ci.estimate, ci.hi) == (7.0, 7.0, 7.0)


def test_interval_contains_point_estimate_and_is_reproducible():
    # the percentile interval of the IQM brackets the IQM of the data; a fixed generator repeats it
    rng = np.random.default_rng(3)
    x = rng.exponential(100.0, size=(5, 20))
    a = stats.interval_estimate(x, stats.iqm, reps=2000, rng=np.random.default_rng(1))
    b = stats.interval_estimate(x, stats.iqm, reps=2000, rng=np.random.default_rng(1))
    assert a.lo <= a.estimate <= a.hi
    assert a.lo < a.hi
    assert a == b
    assert a.estimate == pytest.approx(stats.iqm(x))


def test_stratification_resamples_within_columns():
    # column j holds only the value j: if resampling stayed within each column, every replicate
    # is the same multiset {0, ..., n-1} (repeated per row), so its mean is exactly (n-1)/2 and the
    # interval has zero width; an unstratified bootstrap over all cells would spread it
    x = np.tile(np.arange(6.0), (4, 1))
    reps = stats.stratified_bootstrap(x, lambda a, axis: a.mean(axis=axis), reps=300, rng=np.random.default_rng(0))
    assert reps.shape == (300,)
    np.testing.assert_array_equal(reps, np.full(300, 2.5))
    # and the rows vary: seed i has the value i in every column, so the replicates spread
    y = np.tile(np.arange(4.0)[:, None], (1, 6))
    r2 = stats.stratified_bootstrap(y, lambda a, axis: a.mean(axis=axis), reps=300, rng=np.random.default_rng(0))
    assert r2.std() > 0.1


def test_single_seed_resamples_episodes():
    # a deterministic baseline (one training seed) gets an interval over its episodes
    x = np.array([[0.0, 0.0, 0.0, 100.0, 100.0, 100.0, 100.0, 100.0]])
    ci = stats.interval_estimate(x, lambda a, axis: np.mean(a, axis=axis), reps=2000)
    assert ci.method.startswith("bootstrap over episodes")
    assert ci.estimate == pytest.approx(62.5)
    assert ci.lo < 62.5 < ci.hi


def _rows(family, costs, violated):
    costs = np.asarray(costs)
    return [
        {"family": family, "train_seed": 10 * i, "scenario": "paper", "seed": 1_000_000_000 + j,
         "episode_cost": float(costs[i, j]), "violated": bool(violated[i, j])}
        for i in range(costs.shape[0]) for j in range(costs.shape[1])
    ]  # fmt: skip


def test_aggregate_cells_and_violation_rate(tmp_path):
    # aggregate.json has the keys the benchmark reads; the violation rate is the mean flag over
    # seeds x episodes (hand count: 3 of 10), its interval within [0, 1] and around it
    costs = np.array([[0, 0, 5, 0, 0], [0, 30, 0, 0, 8]], dtype=float)
    viol = costs > 0
    agg = stats.aggregate_rows(_rows("lag-ppo", costs, viol) + _rows("const", np.zeros((2, 5)), np.zeros((2, 5))),
                               reps=1000)  # fmt: skip
    cell = agg["families"]["lag-ppo"]["paper"]
    assert cell["n_seeds"] == 2 and cell["n_episodes"] == 5
    assert cell["violation_rate"] == pytest.approx(0.3)
    assert 0.0 <= cell["ci_violation"][0] <= 0.3 <= cell["ci_violation"][1] <= 1.0
    assert cell["iqm_cost"] == pytest.approx(stats.iqm(costs))
    assert cell["ci_cost"][0] <= cell["iqm_cost"] <= cell["ci_cost"][1]
    zero = agg["families"]["const"]["paper"]
    assert zero["ci_cost"] == [0.0, 0.0] and zero["ci_violation"] == [0.0, 0.0]
    path = stats.write_aggregate(agg, tmp_path)
    assert json.loads(path.read_text())["families"]["lag-ppo"]["paper"]["n_seeds"] == 2
    table = (tmp_path / "aggregate.md").read_text()
    assert "| paper | lag-ppo |" in table and "| 0.30 [" in table and "| 2 x 5 |" in table
    png = stats.plot_intervals(agg, tmp_path / "aggregate.png")
    assert png.stat().st_size > 1000


def test_incomplete_grid_is_refused():
    # a training seed missing an evaluation episode would bias the strata: refused by name
    rows = _rows("f", np.zeros((2, 3)), np.zeros((2, 3), dtype=bool))[:-1]
    with pytest.raises(ValueError, match="incomplete"):
        stats.aggregate_rows(rows, reps=10)


def test_cli_writes_aggregate(tmp_path):
    # the CLI reads an episodes CSV and writes aggregate.json and the plot
    import csv

    rows = _rows("f", np.arange(12.0).reshape(3, 4), np.zeros((3, 4), dtype=bool))
    p = tmp_path / "episodes.csv"
    with open(p, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    assert stats.main([str(p), "--out", str(tmp_path / "o"), "--reps", "200"]) == 0
    agg = json.loads((tmp_path / "o" / "aggregate.json").read_text())
    assert agg["families"]["f"]["paper"]["iqm_cost"] == pytest.approx(stats.iqm(np.arange(12.0)))
    assert (tmp_path / "o" / "aggregate.png").exists()


def test_median_seed_is_the_middle_run():
    # seeds with mean costs 30, 10, 20 (over two scenarios): the median run is the one at 20
    rows = []
    for seed, c in ((1, 30.0), (2, 10.0), (3, 20.0)):
        for scen in ("a", "b"):
            rows.append({"family": "f", "train_seed": seed, "scenario": scen, "seed": 0, "episode_cost": c})
    rows.append({"family": "g", "train_seed": 9, "scenario": "a", "seed": 0, "episode_cost": 0.0})
    assert stats.median_seed(rows, "f") == 3
    assert stats.median_seed(rows[:4], "f") == 2  # two seeds (30, 10): the lower median
    with pytest.raises(ValueError, match="no episodes"):
        stats.median_seed(rows, "h")

"""Paired comparisons and bootstrap intervals (calib_core.analysis.stats) against scipy and by construction."""
import numpy as np
import pytest
from scipy import stats as sps

from calib_core.analysis import stats


def test_paired_t_matches_scipy_and_interval_covers_the_mean():
    rng = np.random.default_rng(0)
    base = rng.normal(0.5, 0.08, 10)
    other = base - 0.02 + rng.normal(0, 0.01, 10)
    out = stats.paired_difference(other, base, "t")
    assert out["p_value"] == pytest.approx(sps.ttest_rel(other, base).pvalue)
    assert out["low"] < out["mean"] < out["high"] < 0
    assert out["wins"] + out["losses"] == out["n"] == 10
    w = stats.paired_difference(other, base, "wilcoxon")
    assert w["p_value"] == pytest.approx(sps.wilcoxon(other - base).pvalue) and w["test"] == "wilcoxon"


def test_cv_correction_widens_the_interval():
    rng = np.random.default_rng(1)
    a, b = rng.normal(0.45, 0.02, 15), rng.normal(0.46, 0.02, 15)
    plain = stats.paired_difference(a, b)
    corrected = stats.paired_difference(a, b, test_train_ratio=0.25)
    assert corrected["high"] - corrected["low"] > plain["high"] - plain["low"]
    assert corrected["p_value"] > plain["p_value"] and "Nadeau" in corrected["test"]


def test_bad_test_name_and_single_unit():
    with pytest.raises(ValueError, match="test"):
        stats.paired_difference([1.0], [2.0], "sign")
    one = stats.paired_difference([1.0], [2.0])
    assert one["low"] is None and one["p_value"] is None and one["mean"] == -1.0


def test_bootstrap_rmse_interval_contains_the_rmse_and_shrinks_with_points():
    rng = np.random.default_rng(2)
    small = stats.bootstrap_rmse(rng.normal(0, 0.5, 30))
    large = stats.bootstrap_rmse(rng.normal(0, 0.5, 3000))
    for r in (small, large):
        assert r["low"] < r["rmse"] < r["high"]
    assert large["high"] - large["low"] < 0.3 * (small["high"] - small["low"])
    assert stats.bootstrap_rmse([])["rmse"] is None


def test_rank_runs_says_best_only_beyond_noise():
    rng = np.random.default_rng(3)
    e = rng.normal(0, 0.5, 200)
    clear = stats.rank_runs({"a": 0.5 * e, "b": e, "c": 2 * e}, paired=True)
    assert clear["leader"] == "a" and clear["runner_up"] == "b" and clear["verdict"] == "best"
    assert clear["differences"]["b"]["low"] > 0 and not clear["differences"]["c"]["tied"]
    close = stats.rank_runs({"a": e, "b": e * 1.001 + rng.normal(0, 0.05, 200)}, paired=True)
    assert close["verdict"] == "tied" and close["differences"]["b"]["tied"]
    unpaired = stats.rank_runs({"a": 0.98 * e, "b": rng.normal(0, 0.5, 150)}, paired=False)
    assert unpaired["verdict"] == "tied" and not unpaired["paired"]
    assert stats.rank_runs({"a": e}, paired=True)["verdict"] == "best"
    assert stats.rank_runs({}, paired=True)["leader"] is None

"""The paper's metrics (Eq. 21) against values computed by hand: RMSE, "Std" = mean |e|, Max = max |e|.

Each figure a user reads comes from :func:`metrics.summarize`; replacing "Std" by the RMS or
Max by a percentile changes these numbers and fails here.
"""
import numpy as np
import pytest

from calib_core.analysis import metrics
from calib_core.calibrate import CalibrationRun, evaluate, prepare
from calib_core.methods import make_calibrator
from calib_core.simulate.session import simulate


def test_cable_errors_by_hand():
    # signed errors 3, -4, 0, 1 (mm): RMSE sqrt(26/4), mean |e| 8/4, max |e| 4, sd of (3,-4,0,1)
    e = metrics.point_errors(np.array([[13.0], [6.0], [10.0], [11.0]]), np.full((4, 1), 10.0))
    np.testing.assert_array_equal(e, [3.0, -4.0, 0.0, 1.0])
    m = metrics.summarize(e)
    assert m["rmse"] == pytest.approx(np.sqrt(6.5))
    assert m["mean_abs"] == pytest.approx(2.0)            # the paper's "Std": not the RMS (2.55)
    assert m["max"] == pytest.approx(4.0)                 # the largest |e|: not a 95th percentile (3.85)
    assert m["sd"] == pytest.approx(np.sqrt(((3 - 0) ** 2 + (-4 - 0) ** 2 + 0 + 1) / 4))   # mean 0 here


def test_position_errors_are_euclidean_by_hand():
    measured = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 0.0], [1.0, 2.0, 2.0], [0.0, 0.0, 12.0], [6.0, 0.0, 8.0]])
    e = metrics.point_errors(measured, np.zeros((5, 3)))
    np.testing.assert_allclose(e, [5.0, 0.0, 3.0, 12.0, 10.0])
    m = metrics.summarize(e)
    assert m["rmse"] == pytest.approx(np.sqrt((25 + 0 + 9 + 144 + 100) / 5))
    assert m["mean_abs"] == pytest.approx(30 / 5)
    assert m["max"] == pytest.approx(12.0)
    assert m["sd"] == pytest.approx(np.sqrt(((5 - 6) ** 2 + 36 + 9 + 36 + 16) / 5))
    assert metrics.rmse(measured, np.zeros((5, 3))) == pytest.approx(m["rmse"])


def test_empty_split_gives_nan():
    assert all(np.isnan(v) for v in metrics.summarize(np.array([])).values())


def test_a_run_reports_these_figures_per_split():
    """The run's "after" test metrics are the summary of its per-point test errors."""
    data, truth = simulate("paper", seed=1)
    p = prepare(data, truth.robot, truth.run_spec)
    run: CalibrationRun = evaluate(p, make_calibrator("lm").fit(p.train, p.model), "irb120")
    e = p.test.measurements[:, 0] - run.calibrator.predict(p.test.joints)[:, 0]
    after = run.metrics["after"]["test"]
    assert after["rmse"] == pytest.approx(np.sqrt(np.sum(e ** 2) / len(e)))
    assert after["mean_abs"] == pytest.approx(np.sum(np.abs(e)) / len(e))
    assert after["max"] == pytest.approx(max(abs(v) for v in e))

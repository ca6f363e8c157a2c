"""LM recovers known ground truth, reaches the real-data target, and keeps the contract."""
import numpy as np
import pytest

from calib_core.analysis import metrics
from calib_core.methods import make_calibrator
from calib_core.calibrate import prepare, run_calibration
from calib_core.io.lasertracker import to_cable
from calib_core.models.robots import load_robot
from calib_core.simulate.session import simulate
from calib_core.runspec import RunSpec, Setup, Split

SEEDS = range(5)


def _true_test_rmse(run, truth):
    test = run.prepared.test
    return metrics.rmse(test.measurements, truth.predict(test.joints))


def test_paper_preset_lm_within_1_3x_of_the_true_geometry():
    for seed in SEEDS:
        data, truth = simulate("paper", seed=seed)
        run = run_calibration(data, truth.robot, truth.run_spec)
        m = run.metrics
        assert 1.8 < m["before"]["test"]["rmse"] < 2.6
        assert m["after"]["test"]["rmse"] <= 1.3 * _true_test_rmse(run, truth), seed


def test_geometry_and_noise_only_recovers_parameters_within_three_sd():
    ratios = []
    for seed in SEEDS:
        data, truth = simulate("paper", seed=seed, nongeometric=False, identifiable_only=True)
        run = run_calibration(data, truth.robot, truth.run_spec)
        result, mask = run.calibrator.result_, run.prepared.model.mask
        z = (result.values[mask] - truth.values[mask]) / result.std[mask]
        assert np.all(np.abs(z) < 3.0), (seed, np.array(run.prepared.model.names)[np.abs(z) >= 3])
        assert 0.3 < np.mean(z ** 2) < 2.0          # the reported sd are the right size
        ratios.append(run.metrics["after"]["test"]["rmse"] / truth.noise_sd)
    assert np.mean(ratios) <= 1.25, ratios


def test_real_laser_tracker_data(real_position):
    robot = load_robot("irb120")
    after, before = [], []
    for seed in SEEDS:
        run = run_calibration(real_position, robot, RunSpec(Setup(tool=(0, 0, 118)), Split(seed=seed)))
        assert (len(run.prepared.train), len(run.prepared.test)) == (785, 197)
        after.append(run.metrics["after"]["test"]["rmse"])
        before.append(run.metrics["before"]["test"]["rmse"])
    assert np.mean(after) <= 0.57, after
    assert np.mean(before) > 0.8, before


def test_real_data_as_cable_with_free_anchor_5mm_off(real_position):
    robot = load_robot("irb120")
    frame = prepare(real_position, robot, RunSpec(setup=Setup(tool=(0, 0, 118)))).model
    anchor_tracker = real_position.measurements.mean(axis=0) + np.array([300.0, -400.0, -200.0])
    R, t = frame.base2tracker, frame.values[-3:]
    anchor_base = R.T @ (anchor_tracker - t)    # the anchor in the robot base frame (nominal)
    cable = to_cable(real_position, anchor_tracker)
    guess = tuple(anchor_base + np.array([3.0, -4.0, 0.0]))
    for seed in range(3):
        run = run_calibration(cable, robot, RunSpec(Setup(anchor=guess, tool=(0, 0, 118)), Split(seed=seed)))
        assert run.calibrator.result_.success
        assert run.metrics["after"]["test"]["rmse"] < 0.8 * run.metrics["before"]["test"]["rmse"]


def test_same_seed_same_result_and_zero_weight_is_removal():
    data, truth = simulate("paper", seed=1)
    p = prepare(data, truth.robot, truth.run_spec)
    a = make_calibrator("lm").fit(p.train, p.model).result_.values
    b = make_calibrator("lm").fit(p.train, p.model).result_.values
    np.testing.assert_array_equal(a, b)
    w = np.ones(len(p.train))
    w[[3, 10, 40]] = 0.0
    weighted = make_calibrator("lm").fit(p.train, p.model, sample_weight=w).result_
    keep = np.flatnonzero(w)
    removed = make_calibrator("lm").fit(p.train.subset(keep), p.model).result_
    np.testing.assert_allclose(weighted.values, removed.values, rtol=0, atol=1e-8)
    np.testing.assert_allclose(weighted.std, removed.std, rtol=1e-8)


def test_progress_and_result_fields():
    data, truth = simulate("paper", seed=2)
    p = prepare(data, truth.robot, truth.run_spec)
    seen = []
    cal = make_calibrator("lm").fit(p.train, p.model, progress=lambda f, m: seen.append((f, m)))
    assert seen[0][0] == 0.0 and seen[-1][0] == 1.0 and any("iteration" in m for _, m in seen)
    r = cal.result_
    assert r.success and r.n_iter > 0 and r.nfev >= r.n_iter and r.residuals.shape == (len(p.train), 1)
    assert cal.predict(p.test.joints).shape == (len(p.test), 1)
    assert cal.get_params()["max_iter"] == 100


def test_unknown_option_is_named():
    with pytest.raises(ValueError, match="unknown option.*max_iters"):
        make_calibrator("lm", max_iters=3)

"""Simulated sessions: reproducible, documented sizes, truth written beside the data."""
import json

import numpy as np

from calib_core.analysis import metrics
from calib_core.io.csv_reader import read_csv
from calib_core.simulate.session import simulate, write_simulation


def test_same_seed_same_session_other_seed_other_session():
    a, _ = simulate("paper", seed=3)
    b, _ = simulate("paper", seed=3)
    c, _ = simulate("paper", seed=4)
    np.testing.assert_array_equal(a.measurements, b.measurements)
    assert not np.allclose(a.joints, c.joints)


def test_paper_preset_shape_and_error_budget():
    data, truth = simulate("paper", seed=0)
    assert (len(data), data.measurement, data.dim) == (120, "cable", 1)
    assert list(np.unique(data.split, return_counts=True)[1]) == [24, 96]
    lo, hi = truth.robot.joint_limits.T
    assert np.all((data.joints >= lo) & (data.joints <= hi))
    offset = truth.values[truth.model.params.index("cable_offset")]
    lengths = data.measurements - offset           # the cable's range holds on the nominal geometry
    assert 140 < lengths.min() and lengths.max() < 1010
    geometric_left = metrics.rmse(data.measurements, truth.predict(data.joints))
    assert 0.3 < geometric_left < 1.0       # what the true geometry cannot explain
    clean, clean_truth = simulate("paper", seed=0, nongeometric=False)
    noise = clean.measurements - clean_truth.predict(clean.joints)
    assert abs(noise.std() - 0.02) < 0.005


def test_laser_tracker_preset():
    data, truth = simulate("laser-tracker", seed=0)
    assert (len(data), data.dim) == (300, 3)
    assert np.linalg.norm(data.measurements.mean(axis=0)) > 1000    # in the tracker frame


def test_written_session_and_truth(tmp_path):
    data, truth = simulate("paper", seed=5)
    csv_path, truth_path = write_simulation(data, truth, tmp_path)
    back = read_csv(csv_path)
    np.testing.assert_allclose(back.measurements, data.measurements, rtol=1e-12)
    np.testing.assert_array_equal(back.split, data.split)
    doc = json.loads(truth_path.read_text())
    names = [p["name"] for p in doc["parameters"]]
    assert "anchor_x" in names and "theta2" in names and doc["noise_sd_mm"] == 0.02
    assert set(doc["nongeometric_deg"]) == {"compliance2", "compliance3", "harmonic_base",
                                           "harmonic_wrist", "backlash"}


def test_realistic_preset_truth_is_modified_dh_with_beta_and_a_drawstring_sensor():
    data, truth = simulate("realistic", seed=0)
    assert (len(data), data.measurement) == (120, "cable")
    assert truth.robot.key == "irb120" and truth.model.robot.key == "irb120_mdh"
    beta = truth.model.params.index("beta3")
    assert truth.values[beta] != 0.0 and abs(np.degrees(truth.values[beta])) < 0.3
    sensor = truth.spec.cable_sensor
    steps = data.measurements[:, 0] / sensor.resolution          # the true offset is 0 here
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)
    # sensor errors alone: the reading at the robot's true pose against the true cable length
    actual = data.joints + truth.joint_errors
    sensor_error = data.measurements - truth.predict(actual)
    assert 1.2 * sensor.noise_sd < sensor_error.std() < 0.25
    assert np.abs(sensor_error).max() < sensor.linearity + sensor.exit_radius + 5 * sensor.noise_sd
    doc = truth.to_dict()
    assert doc["truth_robot"] == "irb120_mdh" and doc["cable_sensor_mm"]["linearity"] == sensor.linearity


def test_realistic_error_budget_is_the_real_robots():
    """Before calibration 0.5-0.9 mm (cable) on every seed; the LM fit leaves 0.25-0.5 mm."""
    from calib_core.calibrate import run_calibration
    for seed in range(3):
        data, truth = simulate("realistic", seed=seed)
        m = run_calibration(data, truth.robot, truth.run_spec).metrics
        assert 0.5 < m["before"]["test"]["rmse"] < 0.9, seed
        assert 0.2 < m["after"]["test"]["rmse"] < 0.55, seed


def test_measure_reads_the_same_robot_at_other_poses():
    data, truth = simulate("realistic-tracker", seed=1)
    q = data.joints[:50]
    a = truth.measure(q, np.random.default_rng(4))
    b = truth.measure(q, np.random.default_rng(4))
    np.testing.assert_array_equal(a, b)
    assert a.shape == (50, 3)
    # the same robot in the same order: the session's own readings up to the tracker noise
    assert metrics.rmse(a, data.measurements[:50]) < 4 * truth.noise_sd
    assert metrics.rmse(a, truth.predict(q)) > 10 * truth.noise_sd      # the non-geometric error is in


def test_simulated_sessions_are_recognised_by_label_and_joints():
    from calib_core.simulate.truth import find_simulation
    data, _ = simulate("paper", seed=2)
    assert find_simulation(data.joints, None, "paper-seed2.csv").seed == 2
    assert find_simulation(data.joints, "demo: simulated 'paper' preset (seed 2)").preset == "paper"
    assert find_simulation(data.joints, "paper-seed3.csv") is None          # other joints
    assert find_simulation(data.joints, "measured.csv", "lab session") is None
    assert find_simulation(data.joints[:-1], "paper-seed2.csv") is None

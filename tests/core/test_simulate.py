"""Simulated sessions: reproducible, documented sizes, truth written beside the data."""
import json

import numpy as np

from calib_core import metrics
from calib_core.data import read_csv
from calib_core.simulate import simulate, write_simulation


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

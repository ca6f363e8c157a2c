"""Registering a sensor's set-up: known frames and anchors are recovered, the motion between frames too."""
import numpy as np
import pytest

from calib_core.models.measurement import tracker_rotation
from calib_core.use.registration import euler_zyx, frame_change, register_anchor, register_frame


def rotation(axis, degrees):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    t = np.radians(degrees)
    return np.eye(3) + np.sin(t) * K + (1 - np.cos(t)) * K @ K


def test_a_known_frame_is_recovered_and_its_change_measured():
    rng = np.random.default_rng(0)
    p = rng.uniform(-600, 600, size=(200, 3))
    M, t = rotation([0.3, -0.2, 1.0], 35.0), np.array([2500.0, -300.0, 120.0])
    y = p @ M.T + t + rng.normal(0, 0.02, size=p.shape)
    frame = register_frame(p, y)
    np.testing.assert_allclose(frame.M, M, atol=1e-4)
    np.testing.assert_allclose(frame.t, t, atol=0.02)
    assert frame.rmse == pytest.approx(0.02 * np.sqrt(3), rel=0.15)
    # the tracker set up again: 20 deg about z and +400 mm in its old frame
    D, d = rotation([0, 0, 1], 20.0), np.array([400.0, 0.0, 0.0])
    moved = register_frame(p, y @ D.T + d)
    change = frame_change(frame.M, frame.t, moved.M, moved.t)
    assert change["rotation_deg"] == pytest.approx(20.0, abs=1e-9)
    np.testing.assert_allclose(change["axis"], [0, 0, 1], atol=1e-9)
    np.testing.assert_allclose(change["translation_mm"], d, atol=1e-6)
    assert moved.rmse == pytest.approx(frame.rmse, abs=1e-9)
    with pytest.raises(ValueError, match=r"expected two \(N, 3\) point sets"):
        register_frame(p[:, :2], y[:, :2])


def test_the_rotation_angles_round_trip():
    r = np.array([0.3, -0.4, 2.5])
    np.testing.assert_allclose(euler_zyx(tracker_rotation(r)), r, atol=1e-12)


def test_a_known_anchor_and_offset_are_recovered_with_a_model_correction():
    rng = np.random.default_rng(1)
    p = rng.uniform(-500, 500, size=(150, 3)) + [400, 0, 300]
    anchor, offset = np.array([250.0, -450.0, 10.0]), 3.5
    correction = 0.3 * np.sin(p[:, 0] / 100.0)
    lengths = np.linalg.norm(p - anchor, axis=1) + offset + correction
    fit = register_anchor(p, lengths, anchor + [30, -20, 15], 0.0, correction=correction)
    np.testing.assert_allclose(fit.anchor, anchor, atol=1e-6)
    assert fit.offset == pytest.approx(offset, abs=1e-6) and fit.rmse < 1e-6
    fixed = register_anchor(p, lengths - offset, anchor + [30, -20, 15], 0.0, fit_offset=False, correction=correction)
    np.testing.assert_allclose(fixed.anchor, anchor, atol=1e-6)
    assert fixed.offset == 0.0

"""The calibrated region: ranges and nearest poses, networks and phys's harmonics held at the
ends of the ranges (compliance extrapolates), and the model file predicting the same outside."""
from dataclasses import replace

import numpy as np
import pytest

from calib_core.methods import make_calibrator
from calib_core.calibrate import prepare, run_calibration
from calib_core.use.model_file import CalibratedModel, model_document
from calib_core.analysis.region import Region
from calib_core.simulate.presets import PRESETS
from calib_core.simulate.session import simulate


def test_ranges_distances_flags_and_fade_by_hand():
    q = np.radians([[0, 0, 0, 0, 0, 0], [10, 20, 0, 0, 0, 0], [20, 10, 0, 0, 0, 0]])
    region = Region.fit(q)
    np.testing.assert_allclose(np.degrees(region.low[:2]), [0, 0])
    np.testing.assert_allclose(np.degrees(region.high[:2]), [20, 20])
    # nearest-neighbour limit: the largest distance from a training pose to its nearest other one
    assert np.degrees(region.nearest_limit) == pytest.approx(np.hypot(10, 20))
    probe = np.radians([[10, 10, 0, 0, 0, 0], [25, 10, 0, 0, 0, 0], [30, 10, 0, 0, 0, 0], [10, 10, 0, 0, 0, -0.5]])
    np.testing.assert_allclose(np.degrees(region.excess(probe)), [0, 5, 10, 0.5])
    np.testing.assert_allclose(np.degrees(region.nearest(probe[:1])), [np.hypot(0, 10)])
    assert list(region.inside(probe)) == [True, False, False, True]        # 0.5 deg: within the tolerance
    hole = np.radians([[20, 20, 0, 0, 0, 0]])          # inside the ranges, far from every pose
    assert region.excess(hole)[0] == 0 and not region.inside(hole)[0] or \
        region.nearest(hole)[0] <= region.nearest_limit
    np.testing.assert_allclose(np.degrees(region.clamp(probe)[:, 0]), [10, 20, 20, 10])
    assert region.to_dict()["ranges_deg"][0] == pytest.approx([0.0, 20.0])


@pytest.fixture(scope="module")
def tracker():
    data, truth = simulate(replace(PRESETS["laser-tracker"], n_poses=120), seed=3)
    p = prepare(data, truth.robot, truth.run_spec)
    q_out = p.test.joints.copy()
    q_out[:, 0] = p.train.joints[:, 0].max() + np.radians(15)          # 15 deg beyond joint 1's range
    return p, q_out


def test_bp_joint_errors_are_held_at_the_ends_of_the_ranges(tracker):
    p, q_out = tracker
    cal = make_calibrator("bp", max_iter=40).fit(p.train, p.model)
    edge = cal.region_.clamp(q_out)
    np.testing.assert_array_equal(cal.joint_errors(q_out), cal.joint_errors(edge))
    assert np.max(np.abs(cal.joint_errors(p.train.joints[:5]) - cal.joint_errors(p.train.joints[5:10]))) > 0


@pytest.mark.parametrize("key", ["svm", "rbf", "ann"])
def test_network_corrections_are_held_at_the_ends_of_the_ranges(tracker, key):
    """Outside, a network acts as at the nearest edge of its ranges: changing its weights moves the
    prediction at a pose beyond joint 1's range exactly as at that pose with joint 1 at the edge."""
    p, q_out = tracker
    cal = make_calibrator(key, **({"n_networks": 1, "max_iter": 40} if key in ("svm", "ann") else {}))
    cal.fit(p.train, p.model)
    edge = cal.region_.clamp(q_out)
    assert not np.allclose(edge, q_out)
    before_out, before_edge = cal.predict(q_out), cal.predict(edge)
    rng = np.random.default_rng(0)
    if key == "rbf":
        units = cal.residual_model_.dim_ * (len(cal.residual_model_.centres_) + 1)
        cal.residual_model_.coef_[:units] += rng.normal(0, 0.1, units)
    else:
        k = cal.residual_model_.net_.n_params
        cal.residual_model_.thetas_ = [np.concatenate([t[:k] + rng.normal(0, 0.1, k), t[k:]])
                                       for t in cal.residual_model_.thetas_]
    moved_out, moved_edge = cal.predict(q_out) - before_out, cal.predict(edge) - before_edge
    assert np.max(np.abs(moved_edge)) > 1e-3
    np.testing.assert_allclose(moved_out, moved_edge, rtol=0, atol=1e-9)
    assert not cal.region_.inside(q_out).any() and cal.region_.inside(p.train.joints).all()


def test_phys_holds_harmonics_and_extrapolates_compliance(tracker):
    p, q_out = tracker
    harmonics = make_calibrator("phys", compliance=False).fit(p.train, p.model)
    np.testing.assert_allclose(harmonics.joint_errors(q_out), harmonics.joint_errors(harmonics.region_.clamp(q_out)))
    compliance = make_calibrator("phys", harmonics=()).fit(p.train, p.model)
    q2 = p.test.joints.copy()
    q2[:, 1] = p.train.joints[:, 1].min() - np.radians(20)
    assert np.max(np.abs(compliance.joint_errors(q2) - compliance.joint_errors(compliance.region_.clamp(q2)))) > 1e-6


@pytest.mark.parametrize("key", ["phys", "svm", "rbf", "bp", "em"])
def test_the_model_file_predicts_like_the_method_outside_the_region(tracker, key):
    p, q_out = tracker
    data, truth = simulate(replace(PRESETS["laser-tracker"], n_poses=120), seed=3)
    options = {"svm": {"n_networks": 1, "max_iter": 40},
               "em": {"members": ["lm", "phys", "phys+rbf", "phys+bp"], "cv_folds": 2}}.get(key)
    run = run_calibration(data, truth.robot, truth.run_spec.with_method(key, options))
    loaded = CalibratedModel(model_document(run))
    np.testing.assert_allclose(loaded.predict(q_out), run.calibrator.predict(q_out), rtol=0, atol=1e-6)


def test_a_joint_range_split_flags_its_test_rows():
    """Trained on q1 above its median, tested below: every test row lies beyond joint 1's range and
    the run says so (result and per-point flags), for em as for lm."""
    data, truth = simulate(replace(PRESETS["laser-tracker"], n_poses=120), seed=5)
    median = np.median(data.joints[:, 0])
    split = np.where(data.joints[:, 0] > median, "train", "test").astype(object)
    for key, options in (("lm", None), ("em", {"members": ["lm", "phys"], "cv_folds": 2, "cv": "blocked"})):
        run = run_calibration(replace(data, split=split), truth.robot, truth.run_spec.with_method(key, options))
        test = run.prepared.test
        beyond = run.calibrator.region_.excess(test.joints) > np.radians(1.0)
        assert beyond.sum() >= 0.9 * len(test)
        report = run.to_dict(points=True)
        assert report["region"]["test_out_of_region"] >= beyond.sum()
        flagged = [p for p in report["points"] if p["split"] == "test" and not p["in_region"]]
        assert len(flagged) == report["region"]["test_out_of_region"]
        assert all(p["in_region"] for p in report["points"] if p["split"] == "train")

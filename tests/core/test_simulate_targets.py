"""Multi-target and 6-DoF simulated sessions: the presets' truth, recovery of it within the run's
reported sd, what orientation data and extra reflectors buy, and the orientation weight.

"Within 2 sd" over several seeds and parameters is checked as a distribution, since about one
z-score in 22 lies beyond 2 when the sd are right: at least 90 % of the z-scores within 2, none
beyond 3.5, and a mean z^2 between 0.4 and 1.8 (the sd neither overstated nor understated).
"""
import json
from dataclasses import replace

import numpy as np
import pytest

from calib_core.analysis import metrics
from calib_core.calibrate import run_calibration
from calib_core.cli.main import main
from calib_core.io.csv_reader import read_csv
from calib_core.io.dataset import ORIENTATION_SCALE
from calib_core.models.measurement import CalibrationModel
from calib_core.runspec import RunSpec, Setup, Split
from calib_core.simulate.pose_baseline import orientation_related, position_only_orientation_errors, position_part
from calib_core.simulate.truth import find_simulation, run_z_scores, truth_comparison
from calib_core.simulate.robot import SimulatedRobot
from calib_core.simulate.session import simulate

SEEDS = range(4)


def rms(values) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


def within_two_sd(z) -> bool:
    """The z-scores (any shape) are what estimates within 2 of their sd give (module text)."""
    z = np.abs(np.asarray(z, dtype=float))
    return bool(np.mean(z <= 2.0) >= 0.9 and z.max() < 3.5 and 0.4 < np.mean(z ** 2) < 1.8)


def with_weight(spec: RunSpec, weight) -> RunSpec:
    return replace(spec, setup=replace(spec.setup, orientation_weight=weight))


@pytest.fixture(scope="module")
def pose_runs():
    """Per seed: the data, truth, pose run and position-only run (geometry and noise only)."""
    out = []
    for seed in SEEDS:
        data, truth = simulate("pose-tracker", seed=seed, nongeometric=False, identifiable_only=True)
        out.append((data, truth, run_calibration(data, truth.robot, truth.run_spec),
                    run_calibration(position_part(data), truth.robot, truth.run_spec)))
    return out


def test_presets_truth_holds_every_tool_point_the_tool_frame_and_the_tracker_frame(tmp_path):
    assert main(["simulate", "--preset", "multi-target", "--seed", "3", "--out", str(tmp_path)]) == 0
    data, truth = simulate("multi-target", seed=3)
    back = read_csv(tmp_path / "multi-target-seed3.csv")
    assert back.targets == ("SMR1", "SMR2", "SMR3") and back.measurements.shape == (300, 9)
    np.testing.assert_allclose(back.measurements, data.measurements, rtol=1e-12)
    doc = json.loads((tmp_path / "multi-target-seed3.truth.json").read_text())
    assert doc["targets"]["SMR2"] == pytest.approx([75.4, 87.8, 216.2])
    assert "tool_z[SMR3]" in [p["name"] for p in doc["parameters"]]
    M = np.array(doc["tracker_frame"]["rotation"])
    t = np.array(doc["tracker_frame"]["translation_mm"])
    # the truth's frame and tool points give the data back (geometry alone: within the non-geometric error)
    clean, clean_truth = simulate("multi-target", seed=3, nongeometric=False)
    position = clean_truth.model.position_model("SMR3")
    assert np.allclose(position.predict(None, clean.joints)[:, :3], clean.measurements[:, 6:9], atol=0.06)
    assert np.allclose(clean_truth.model.tools[2], [150.9, -4.1, 124.5])
    assert np.allclose(M @ M.T, np.eye(3)) and np.linalg.norm(t) > 1000

    assert main(["simulate", "--preset", "pose-tracker", "--seed", "3", "--out", str(tmp_path)]) == 0
    back = read_csv(tmp_path / "pose-tracker-seed3.csv")
    assert back.measurement == "pose"
    np.testing.assert_allclose(back.rotations(), simulate("pose-tracker", seed=3)[0].rotations(), atol=1e-12)
    data, truth = simulate("pose-tracker", seed=3, nongeometric=False)
    doc = json.loads((tmp_path / "pose-tracker-seed3.truth.json").read_text())
    angles = {p["name"]: p["true"] for p in doc["parameters"]}
    assert [angles[f"tool_r{a}"] for a in "xyz"] == pytest.approx([3.0, -2.0, 40.0])
    assert doc["orientation_noise_deg"] == 0.008
    # noise: 0.03 mm per axis, 0.008 deg about each axis (angle RMS sqrt(3) times that)
    predicted = truth.predict(data.joints)
    assert abs(rms(data.measurements[:, :3] - predicted[:, :3]) - 0.03) < 0.003
    angle = metrics.orientation_errors(data.measurements, predicted, ORIENTATION_SCALE * data.orientation_weight)
    assert abs(rms(angle) - np.sqrt(3) * 0.008) < 0.0015
    assert find_simulation(data.joints, "pose-tracker-seed3.csv").preset == "pose-tracker"


def test_pose_fit_recovers_the_orientation_related_parameters_within_two_sd(pose_runs):
    """Tool frame, tracker rotation and the kinematic parameters that only the orientation data
    separate (sd at least 10 times smaller than a position-only fit's: a5, d5, theta5, alpha5 with
    the tool point near the flange axis), over four seeds."""
    z = []
    for data, truth, pose, position in pose_runs:
        names = orientation_related(pose, position)
        assert {"theta5", "alpha5", "tool_rx", "tool_rz", "tracker_rx"} <= set(names), names
        scores = run_z_scores(pose, truth)
        z += [(n, scores[n]) for n in names]
    assert within_two_sd([score for _, score in z]), z


def test_broken_orientation_jacobian_fails_the_recovery(monkeypatch):
    """The recovery check of the test above catches a sign error in the orientation rows of the
    Jacobian (tool frame columns)."""
    original = CalibrationModel.jacobian_full

    def broken(self, values, joints):
        y, J = original(self, values, joints)
        if self.measurement == "pose":
            J[:, 3:, self.n_kin + 3:self.n_kin + 6] *= -1.0
        return y, J

    monkeypatch.setattr(CalibrationModel, "jacobian_full", broken)
    data, truth = simulate("pose-tracker", seed=0, nongeometric=False, identifiable_only=True)
    run = run_calibration(data, truth.robot, with_weight(truth.run_spec, 3.75))
    scores = run_z_scores(run, truth)
    assert not within_two_sd([scores[f"tool_r{a}"] for a in "xyz"])


def test_pose_fit_beats_position_only_in_orientation_error_on_test_poses(pose_runs):
    """The position-only fit's orientation error: its geometry, tool point and tracker frame, with
    the tool frame (which position data cannot see) fitted afterwards on the training orientations,
    kinematics fixed (:mod:`calib_core.simulate.pose_baseline`). Geometry and noise only: the pose
    fit's test orientation RMS is at least 5 times smaller per seed; with the preset's non-geometric
    errors it is smaller on average over the seeds."""
    for data, truth, pose, position in pose_runs:
        assert 5 * rms(pose.orientation_errors["after"]["test"]) < rms(position_only_orientation_errors(position, data))
    differences = []
    for seed in SEEDS:
        data, truth = simulate("pose-tracker", seed=seed)
        pose = run_calibration(data, truth.robot, truth.run_spec)
        position = run_calibration(position_part(data), truth.robot, truth.run_spec)
        differences.append(rms(pose.orientation_errors["after"]["test"])
                           - rms(position_only_orientation_errors(position, data)))
    assert np.mean(differences) < 0, differences


def test_auto_orientation_weight_is_the_noise_ratio_and_no_worse_than_a_weight_far_off(pose_runs):
    """'auto' lands within 15 % of position sd / orientation sd (0.03 mm / 0.008 deg); on the test
    poses its fit is within 2 % of, or better than, fits with 1/100 and 100 times that weight in
    both position and orientation RMS, and the low weight is clearly worse in orientation."""
    ratio = 0.03 / 0.008
    for data, truth, auto, _ in pose_runs[:3]:
        assert abs(auto.prepared.train.orientation_weight / ratio - 1) < 0.15
        figures = {}
        for weight in (ratio / 100, ratio * 100):
            run = run_calibration(data, truth.robot, with_weight(truth.run_spec, weight))
            figures[weight] = (run.metrics["after"]["test"]["rmse"], rms(run.orientation_errors["after"]["test"]))
        mine = (auto.metrics["after"]["test"]["rmse"], rms(auto.orientation_errors["after"]["test"]))
        for other in figures.values():
            assert mine[0] <= 1.02 * other[0] and mine[1] <= 1.02 * other[1], (mine, figures)
        assert figures[ratio / 100][1] > 1.1 * mine[1]


def _correlations(run) -> dict:
    """``{(a, b): |r|}`` of every pair of kinematic parameters in the run's diagnostics."""
    d = run.to_dict()["diagnostics"]
    r = np.abs(np.array(d["correlation"]))
    kinematic = [n for n in d["names"] if n in run.prepared.model.robot.parameter_names]
    index = [d["names"].index(n) for n in kinematic]
    return {(a, b): float(r[i, j]) for i, a in zip(index, kinematic) for j, b in zip(index, kinematic) if i < j}


def test_three_targets_separate_what_one_target_on_the_flange_axis_cannot():
    """SMR1 alone (3.6 mm off the flange axis) leaves kinematic pairs with |r| >= 0.99 (a5-theta5,
    d5-alpha5); the joint fit of SMR1-3 lowers each to below 0.95 (not below 0.9: a5-theta5 stays
    about 0.91, as on the real data's 0.92), recovers them within 2 sd, has a smaller sd for every
    kinematic parameter the two fits share and a smaller condition number, over four seeds."""
    z = []
    for seed in SEEDS:
        data, truth = simulate("multi-target", seed=seed, nongeometric=False, identifiable_only=True)
        joint = run_calibration(data, truth.robot, truth.run_spec)
        one = run_calibration(data.target("SMR1"), truth.robot, RunSpec(Setup(tool=(0.0, -4.0, 120.0)),
                                                                        Split(seed=seed)))
        r_one, r_joint = _correlations(one), _correlations(joint)
        pairs = [pair for pair, r in r_one.items() if r >= 0.99]
        assert {("a5", "theta5"), ("d5", "alpha5")} <= set(pairs), pairs
        assert all(r_joint[pair] < 0.95 for pair in pairs), {pair: r_joint[pair] for pair in pairs}
        names = sorted({n for pair in pairs for n in pair})
        scores = run_z_scores(joint, truth)
        z += [(seed, n, scores[n]) for n in names]
        sd_joint = {p["name"]: p["std"] for p in joint.parameters()}
        sd_one = {p["name"]: p["std"] for p in one.parameters()}
        shared = [n for n in sd_one if n in truth.robot.parameter_names and n in sd_joint]
        assert all(sd_joint[n] < sd_one[n] for n in shared), seed
        assert joint.to_dict()["condition_number"] < one.to_dict()["condition_number"]
    assert within_two_sd([score for _, _, score in z]), z


def test_truth_comparison_covers_every_target():
    """The job page's comparison (every parameter, as the stored model table) over three targets."""
    data, truth = simulate("multi-target", seed=1, nongeometric=False, identifiable_only=True)
    run = run_calibration(data, truth.robot, truth.run_spec)
    fitted = run.calibrator.model_
    p = fitted.params
    table = [{"name": n, "unit": "deg" if u == "rad" else u, "group": g,
              "estimate": float(np.degrees(v) if u == "rad" else v)} for n, u, g, v in
             zip(p.names, p.units, p.groups, fitted.values)]
    comparison = truth_comparison(truth, truth.robot, table, data.joints)
    names = [row["name"] for row in comparison["parameters"]]
    assert "tool_x[SMR3]" in names and not any(n.startswith("tracker") for n in names)
    after, before = comparison["tool_points"]["after"]["rmse"], comparison["tool_points"]["before"]["rmse"]
    assert after < 0.02 < 0.3 < before


@pytest.mark.parametrize("preset", ["multi-target", "pose-tracker"])
def test_simulated_robot_drives_the_first_target_of_the_truth(preset):
    data, truth = simulate(preset, seed=2, nongeometric=False)
    robot = SimulatedRobot(truth)
    np.testing.assert_allclose(robot.positions(data.joints), truth.predict(data.joints)[:, :3], atol=1e-9)

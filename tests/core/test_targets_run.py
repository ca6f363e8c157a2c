"""Several targets and pose rows through the core: model Jacobians, tool guesses, the figures a
user reads (pooled, per target, orientation) and the CLI's ``--smr all`` contract."""
import json

import numpy as np
import pytest

from calib_core.analysis import metrics
from calib_core.analysis.observability import diagnose
from calib_core.calibrate import prepare, run_calibration
from calib_core.cli.main import main
from calib_core.io.dataset import ORIENTATION_SCALE, Dataset
from calib_core.io.lasertracker import read_lasertracker
from calib_core.models.measurement import build_model, guess_setup, tracker_rotation
from calib_core.models.kinematics import Chain, forward_tools
from calib_core.models.robots import load_robot
from calib_core.runspec import RunSpec, SpecError

RNG = np.random.default_rng(23)
ROBOT = load_robot("irb120")
TOOLS = np.array([[0.4, -3.6, 123.3], [75.4, 87.8, 216.2], [150.9, -4.1, 124.5]])


def _joints(n):
    return RNG.uniform(ROBOT.joint_limits[:, 0], ROBOT.joint_limits[:, 1], (n, 6)) * 0.6


def _pose_rows(q, weight=1.0):
    R = tracker_rotation(RNG.normal(size=(len(q), 3)))
    return np.concatenate([RNG.normal(0, 300, (len(q), 3)) + [1500, 0, 0],
                           ORIENTATION_SCALE * weight * R.reshape(len(q), 9)], axis=1)


def _truth_points(q, tools, R0, t0):
    """Tool points (N, K, 3) on nominal kinematics, seen from a tracker at R0, t0."""
    _, p = forward_tools(Chain.from_robot(ROBOT), ROBOT.parameter_vector, q, tools)
    return p @ R0.T + t0


def test_tool_points_and_tracker_frame_are_guessed_from_the_data():
    q = _joints(60)
    R0 = tracker_rotation(np.array([0.3, -0.2, 2.0]))
    t0 = np.array([2500.0, 300.0, -600.0])
    y = _truth_points(q, TOOLS, R0, t0)
    R, t, tools = guess_setup(Chain.from_robot(ROBOT), ROBOT.parameter_vector, q, y,
                              np.tile(ROBOT.tool, (3, 1)), np.zeros(3, bool))
    np.testing.assert_allclose(tools, TOOLS, atol=1e-6)
    np.testing.assert_allclose(R, R0, atol=1e-9)
    given = guess_setup(Chain.from_robot(ROBOT), ROBOT.parameter_vector, q, y,
                        np.r_[TOOLS[:1], [[0, 0, 0], [0, 0, 0]]], np.array([True, False, False]))[2]
    np.testing.assert_allclose(given, TOOLS, atol=1e-6)


def test_frame_error_is_the_angle_of_the_best_rotation_between_the_triads():
    P = RNG.normal(0, 80, (40, 3, 3))
    angles = RNG.uniform(0.001, 0.05, 40)
    axes = RNG.normal(size=(40, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    R = tracker_rotation(np.zeros((40, 3)))
    K = np.zeros((40, 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -axes[:, 2], axes[:, 1], -axes[:, 0]
    K -= np.swapaxes(K, 1, 2)
    R = R + np.sin(angles)[:, None, None] * K + (1 - np.cos(angles))[:, None, None] * K @ K
    moved = np.einsum("nij,nkj->nki", R, P) + RNG.normal(0, 500, (40, 1, 3))
    np.testing.assert_allclose(metrics.frame_errors(moved, P), np.degrees(angles), rtol=1e-9)


def test_orientation_error_of_pose_rows_is_their_relative_angle():
    R = tracker_rotation(RNG.normal(size=(30, 3)))
    delta = tracker_rotation(np.column_stack([np.full(30, 0.01), np.zeros(30), np.zeros(30)]))
    rows = lambda M: np.concatenate([np.zeros((30, 3)), 4.0 * M.reshape(30, 9)], axis=1)   # noqa: E731
    np.testing.assert_allclose(metrics.orientation_errors(rows(R @ delta), rows(R), 4.0), np.degrees(0.01),
                               rtol=1e-9)


@pytest.fixture(scope="module")
def three(lasertracker_dir):
    return read_lasertracker(lasertracker_dir, smr="all")


@pytest.fixture(scope="module")
def joint_run(three):
    return run_calibration(three, ROBOT, RunSpec())


def test_a_joint_fit_reports_pooled_per_target_and_orientation_figures(three, joint_run):
    run, p = joint_run, joint_run.prepared
    predicted = run.calibrator.predict(p.test.joints).reshape(len(p.test), 3, 3)
    distances = np.linalg.norm(p.test.measurements.reshape(len(p.test), 3, 3) - predicted, axis=2)   # (N, 3)
    pooled = run.to_dict()["metrics"]["after"]["test"]
    assert pooled["mean_abs"] == pytest.approx(distances.mean(), rel=1e-12)      # over all 3N readings
    assert pooled["rmse"] == pytest.approx(np.sqrt(np.mean(distances ** 2)), rel=1e-12)
    assert pooled["max"] == pytest.approx(distances.max(), rel=1e-12)
    per_target = run.to_dict()["targets"]
    assert list(per_target) == ["SMR1", "SMR2", "SMR3"]
    for k, name in enumerate(per_target):
        assert per_target[name]["after"]["test"]["mean_abs"] == pytest.approx(distances[:, k].mean(), rel=1e-12)
        assert per_target[name]["after"]["test"]["max"] == pytest.approx(distances[:, k].max(), rel=1e-12)
    angles = metrics.frame_errors(p.test.points(), predicted)
    orientation = run.to_dict()["orientation"]
    assert orientation["after"]["test"]["rmse"] == pytest.approx(np.sqrt(np.mean(angles ** 2)), rel=1e-12)
    assert orientation["after"]["test"]["rmse"] < 0.6 * orientation["before"]["test"]["rmse"]
    row = run.points()[int(p.test_index[0])]
    assert row["after"] == pytest.approx(np.sqrt(np.mean(distances[0] ** 2)), rel=1e-12)
    assert row["targets"]["SMR2"]["after"] == pytest.approx(distances[0, 1], rel=1e-12)


def test_the_split_keeps_every_target_of_a_pose_on_one_side(three, joint_run):
    single = run_calibration(three.target("SMR2"), ROBOT, RunSpec())
    np.testing.assert_array_equal(single.prepared.test_index, joint_run.prepared.test_index)
    np.testing.assert_array_equal(joint_run.prepared.test.measurements[:, 3:6], single.prepared.test.measurements)


def test_the_joint_fit_separates_the_wrist_pairs_one_reflector_on_the_axis_cannot(three):
    """(a5, theta5) and (d5, alpha5) are r = +-1.000 with SMR1 alone; all three reflectors
    separate them and the condition number of the same candidates falls (README figures)."""
    spec = RunSpec.parse({"identify": {"drop_near_degenerate": "off"}})
    reports = {}
    for label, data in (("alone", three.target("SMR1")), ("together", three)):
        p = prepare(data, ROBOT, spec)
        d = diagnose(p.model, p.train.joints)
        index = {name: i for i, name in enumerate(d["names"])}
        R = np.asarray(d["correlation"])
        reports[label] = (p.identifiability.condition_number, R[index["a5"], index["theta5"]],
                          R[index["d5"], index["alpha5"]])
    (cond_1, r_a_1, r_d_1), (cond_3, r_a_3, r_d_3) = reports["alone"], reports["together"]
    assert abs(r_a_1) > 0.999 and abs(r_d_1) > 0.999
    assert abs(r_a_3) < 0.95 and abs(r_d_3) < 0.9
    assert cond_3 < cond_1 / 5
    auto = run_calibration(three.target("SMR1"), ROBOT, RunSpec())
    assert {"theta5", "alpha5"}.isdisjoint(auto.prepared.model.names)    # dropped alone, near-degenerate


def test_cli_smr_all_json_gives_pooled_and_per_target_test_metrics(lasertracker_dir, capsys):
    assert main(["calibrate", str(lasertracker_dir), "--smr", "all", "--json", "--quiet"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report["targets"]) == {"SMR1", "SMR2", "SMR3"}
    pooled = report["metrics"]["after"]["test"]["rmse"]
    each = [report["targets"][n]["after"]["test"]["rmse"] for n in ("SMR1", "SMR2", "SMR3")]
    assert pooled == pytest.approx(np.sqrt(np.mean(np.square(each))), rel=1e-12)   # equal test rows per target
    assert report["orientation"]["after"]["test"]["rmse"] > 0
    assert main(["calibrate", str(lasertracker_dir), "--smr", "1", "--json", "--quiet"]) == 0
    one = json.loads(capsys.readouterr().out)
    assert one["targets"] is None and one["orientation"] is None


@pytest.mark.parametrize("argv, text", [
    (["--smr", "4"], "smr: "), (["--smr", "1,1"], "smr: "), (["--smr", "x"], "smr: "),
    (["--smr", "all", "--tool", "SMR9=0,0,100"], "tools: no target named 'SMR9'"),
    (["--smr", "all", "--tool", "0,0,100"], "tool: the data has 3 targets"),
])
def test_cli_refuses_bad_reflectors_and_tool_points_naming_the_option(lasertracker_dir, capsys, argv, text):
    assert main(["calibrate", str(lasertracker_dir), "--json", "--quiet", *argv]) == 2
    assert text in capsys.readouterr().err


def test_a_tool_point_given_per_target_is_the_start_and_reported_as_a_guess(three):
    spec = RunSpec.parse({"setup": {"tools": ["SMR2=75,88,216"]}})
    run = run_calibration(three, ROBOT, spec)
    rows = {r["name"]: r for r in run.parameters()}
    assert rows["tool_x[SMR2]"]["source"] == "guess" and rows["tool_x[SMR2]"]["nominal"] == 75.0
    assert rows["tool_x[SMR1]"]["source"] == "fitted start" and rows["tool_x[SMR1]"]["nominal"] is None
    with pytest.raises(SpecError, match="tools: target 'SMR2' is given twice"):
        RunSpec.parse({"setup": {"tools": ["SMR2=1,2,3", "SMR2=1,2,3"]}})


def test_pose_rows_calibrate_and_report_the_orientation_error():
    q = _joints(120)
    truth = build_model(ROBOT, "pose", q, _pose_rows(q))
    values = truth.values.copy()
    values[truth.params.index("a2")] += 0.4
    values[truth.params.index("theta6")] += np.radians(0.05)
    values[truth.n_kin + 3:truth.n_kin + 6] = [0.02, -0.03, 0.5]            # tool frame off the flange
    rows = truth.predict_full(values, q)
    rows[:, :3] += RNG.normal(0, 0.02, (120, 3))
    data = Dataset(q, rows, "pose")
    run = run_calibration(data, ROBOT, RunSpec.parse({"setup": {"orientation_weight": 2.0}}))
    report = run.to_dict()
    assert report["orientation"]["after"]["test"]["rmse"] < 1e-3 < report["orientation"]["before"]["test"]["rmse"]
    assert report["metrics"]["after"]["test"]["rmse"] < 0.05
    assert run.prepared.model.orientation_weight == 2.0

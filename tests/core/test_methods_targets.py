"""Every method on several targets and on pose data (issue 23): simulated data with known truth
(three reflectors; a 6-DoF pose), the full run, the saved forms of each method round-tripped at
the block level, what the extra targets buy in the diagnostics, and the plausibility of guessed
tool points and tool frames."""
import json
from dataclasses import replace
from functools import lru_cache

import numpy as np
import pytest

from calib_core.analysis import metrics
from calib_core.analysis import observability as obs
from calib_core.analysis.observability import common_condition, diagnose, indices
from calib_core.analysis.plausibility import judge
from calib_core.calibrate import prepare, run_calibration, start_sources
from calib_core.io.dataset import ORIENTATION_SCALE, Dataset
from calib_core.io.lasertracker import read_lasertracker
from calib_core.jsonable import jsonable
from calib_core.methods import algorithm_keys
from calib_core.methods.blocks import Context, ModelFileError, layout, load_block
from calib_core.models.kinematics import Chain, forward_tools
from calib_core.models.measurement import build_model, tracker_rotation
from calib_core.models.robots import load_robot
from calib_core.planning.poses import sample_poses
from calib_core.runspec import RunSpec, Setup
from calib_core.simulate.presets import NonGeometric
from calib_core.simulate.session import joint_errors
from tests.core.test_contract import FAST

OPTIONS = {**FAST, "pf": {}, "ga": {}}   # pf and ga at their defaults: FAST's do not get far enough here
WEIGHT = 2.0                          # mm per degree of the simulated pose data's orientation columns
TOOLS = {"targets": np.array([[0.0, 0.0, 80.0], [60.0, 0.0, 60.0], [-30.0, 50.0, 70.0]]),
         "pose": np.array([[5.0, -3.0, 80.0]])}


@lru_cache(maxsize=None)
def simulated(kind: str, seed: int = 0, n: int = 120):
    """(Dataset, robot, truth model): ``kind`` 'targets' (three reflectors A, B, C; A on the flange
    axis) or 'pose' (one tool frame); the truth has kinematic errors, joint deviations
    (:func:`joint_errors`), 0.02 mm and 0.005 deg reading noise."""
    rng = np.random.default_rng(seed)
    robot = load_robot("irb120")
    q = sample_poses(robot, n, rng, (0.0, 0.0, 80.0), 150.0)
    tools = TOOLS[kind]
    R_f, p = forward_tools(Chain.from_robot(robot), robot.parameter_vector, q, tools)
    R, t = tracker_rotation(np.radians([3.0, -2.0, 120.0])), np.array([1800.0, -400.0, 200.0])
    y = (p @ R.T + t).reshape(n, -1)
    if kind == "pose":
        frames = R @ R_f @ tracker_rotation(np.radians([2.0, 1.0, -30.0]))
        y = np.column_stack([y, ORIENTATION_SCALE * WEIGHT * frames.reshape(n, 9)])
    targets = ("A", "B", "C") if kind == "targets" else None
    measurement = "pose" if kind == "pose" else "position"
    nominal = build_model(robot, measurement, q, y, targets=targets, orientation_weight=WEIGHT)
    values = nominal.values.copy()
    values[:nominal.n_kin] += 0.3 * nominal.params.scale[:nominal.n_kin] * rng.standard_normal(nominal.n_kin)
    truth = nominal.with_values(values)
    y = truth.predict(None, q + joint_errors(q, NonGeometric(), rng))
    y[:, :3 * len(tools)] += 0.02 * rng.standard_normal((n, 3 * len(tools)))
    if kind == "pose":
        turn = tracker_rotation(np.radians(0.005) * rng.standard_normal((n, 3)))
        y[:, 3:] = (y[:, 3:].reshape(n, 3, 3) @ turn).reshape(n, 9)
    data = Dataset(joints=q, measurements=y, measurement=measurement, targets=targets, orientation_weight=WEIGHT)
    return data, robot, truth


def spec(kind: str) -> RunSpec:
    return RunSpec(setup=Setup(orientation_weight=WEIGHT if kind == "pose" else "auto"))


@lru_cache(maxsize=None)
def run(kind: str, key: str):
    data, robot, _ = simulated(kind)
    return run_calibration(data, robot, spec(kind).with_method(key, OPTIONS.get(key, {})))


def rms(errors, axis=0):
    return np.sqrt(np.mean(np.asarray(errors) ** 2, axis=axis))


@pytest.mark.parametrize("kind", ["targets", "pose"])
@pytest.mark.parametrize("key", algorithm_keys())
def test_every_method_fits_every_target_and_the_orientation(key, kind):
    """Predictions (N, model.dim); each target's test error falls to under 0.6 of its error before
    (the simulated kinematic error is ~1.7 mm, the joint deviations leave ~0.2-0.8 mm); a pose's
    orientation error falls too."""
    r = run(kind, key)
    p = r.prepared
    pred = r.calibrator.predict(p.test.joints)
    assert pred.shape == (len(p.test), p.model.dim) and np.all(np.isfinite(pred))
    before, after = rms(r.target_errors["before"]["test"]), rms(r.target_errors["after"]["test"])
    assert after.shape == (p.model.n_targets,)
    assert np.all(after < 0.6 * before), (key, before, after)
    if kind == "pose":
        assert rms(r.orientation_errors["after"]["test"]) < rms(r.orientation_errors["before"]["test"])


@pytest.mark.parametrize("kind", ["targets", "pose"])
def test_the_joint_error_methods_fit_the_non_geometric_error_of_every_target(kind):
    """phys's joint-error terms are shared by all targets (and the orientation): it beats the pure
    geometry lm on every target and on the orientation, as it does on one target."""
    lm, phys = run(kind, "lm"), run(kind, "phys")
    assert np.all(rms(phys.target_errors["after"]["test"]) < 0.6 * rms(lm.target_errors["after"]["test"]))
    if kind == "pose":
        assert rms(phys.orientation_errors["after"]["test"]) < rms(lm.orientation_errors["after"]["test"])


def test_em_reports_its_consensus_error_per_reading_in_mm():
    """AdaBoost's consensus RMSE of three targets is the pooled per-reading position error (mm),
    not the norm of the stacked nine-column row (sqrt(3) times larger)."""
    data, robot, _ = simulated("targets")
    r = run_calibration(data, robot, spec("targets").with_method(
        "em", {"combine": "adaboost", "methods": ["lm", "phys"], "member_compensator": None}))
    cal, p = r.calibrator, r.prepared
    per_reading = metrics.target_errors(p.train.measurements, cal.model_.predict(None, p.train.joints),
                                        measurement="position", n_targets=3)
    assert cal.result_.extra["consensus_train_rmse"] == pytest.approx(float(rms(per_reading.ravel())))


def reloaded(r):
    """The fitted method's predictor written as a block dictionary (JSON), read back on the layout
    the model stores (:func:`blocks.layout`)."""
    model = r.calibrator.model_
    stored = json.loads(json.dumps(jsonable({**model.layout(), "block": r.calibrator.predictor().to_block()})))
    template = layout(stored["robot"], model.measurement, stored["parameters"])
    return load_block(stored["block"], Context(template)), template


@pytest.mark.parametrize("kind", ["targets", "pose"])
@pytest.mark.parametrize("key", algorithm_keys())
def test_saved_forms_round_trip_several_targets_and_poses(key, kind):
    r = run(kind, key)
    loaded, template = reloaded(r)
    model = r.calibrator.model_
    assert template.targets == model.targets and template.orientation_weight == model.orientation_weight
    assert template.dim == model.dim
    q = r.prepared.test.joints
    fitted = r.calibrator.predictor()
    assert [type(b) for b in loaded.blocks()] == [type(b) for b in fitted.blocks()]
    np.testing.assert_allclose(loaded.predict(q), r.calibrator.predict(q), rtol=0, atol=1e-9)
    tool = model.tools[0] + [10.0, -5.0, 20.0]
    expected = r.calibrator.predict_for_tool(q, tool)
    assert expected.shape == (len(q), 3) and np.all(np.isfinite(expected))
    np.testing.assert_allclose(loaded.predict_for_tool(q, tool), expected, rtol=0, atol=1e-9)


@pytest.mark.parametrize("kind", ["targets", "pose"])
def test_an_ensemble_member_on_another_parameterisation_round_trips(kind):
    """em's member on the robot file's modified-DH alternative carries its own layout (robot_model
    block): the targets and the orientation weight come back with it."""
    data, robot, _ = simulated(kind)
    r = run_calibration(data, robot, spec(kind).with_method("em", {"members": ("lm", "phys@mdh"), "cv_folds": 3}))
    loaded, _ = reloaded(r)
    member = next(b for b in loaded.blocks() if b.type_name == "robot_model")
    assert member.model.robot.key != robot.key and member.model.targets == r.calibrator.model_.targets
    assert member.model.orientation_weight == r.calibrator.model_.orientation_weight
    q = r.prepared.test.joints
    np.testing.assert_allclose(loaded.predict(q), r.calibrator.predict(q), rtol=0, atol=1e-9)


@pytest.mark.parametrize("kind", ["targets", "pose"])
@pytest.mark.parametrize("key", ["lm", "phys", "bp", "svm", "rbf"])
def test_another_tool_point_at_the_first_target_is_that_target(key, kind):
    """predict_for_tool at the first target's tool point: the first target's prediction, exactly for
    the geometric and joint-error methods, and within 0.2 mm for the residual networks (their
    correction of all targets is carried as one least-squares joint change)."""
    r = run(kind, key)
    q = r.prepared.test.joints
    at_first = r.calibrator.predict_for_tool(q, r.calibrator.model_.tools[0])
    tol = 1e-9 if key in ("lm", "phys", "bp") else 0.2
    np.testing.assert_allclose(at_first, r.calibrator.predict(q)[:, :3], rtol=0, atol=tol)


def test_layout_refuses_bad_targets_and_orientation_weight():
    model = run("pose", "lm").calibrator.model_
    stored = json.loads(json.dumps(jsonable(model.layout())))
    with pytest.raises(ModelFileError, match=r"parameters\.targets: several targets need position data"):
        layout(stored["robot"], "pose", {**stored["parameters"], "targets": ["a", "b"]})
    with pytest.raises(ModelFileError, match=r"parameters\.targets: expected a list of target names"):
        layout(stored["robot"], "pose", {**stored["parameters"], "targets": 3})
    with pytest.raises(ModelFileError, match=r"parameters\.targets: targets must be non-empty names"):
        layout(stored["robot"], "pose", {**stored["parameters"], "targets": [""]})
    with pytest.raises(ModelFileError, match=r"parameters\.orientation_weight: must be a positive"):
        layout(stored["robot"], "pose", {**stored["parameters"], "orientation_weight": -1.0})
    many = json.loads(json.dumps(jsonable(run("targets", "lm").calibrator.model_.layout())))
    with pytest.raises(ModelFileError, match=r"parameters\.names: expected .*tool_x\[A\]"):
        layout(many["robot"], "position", {**many["parameters"], "targets": ["A", "B", "D"]})


def test_diagnostics_say_which_pairs_the_other_targets_separate():
    """Target A sits on the flange axis: alone it cannot tell the wrist's parameters apart (|r| ~ 1,
    a large condition number); with B and C off the axis the condition number falls tenfold and
    those pairs come apart."""
    r = run("targets", "lm")
    p = r.prepared
    d = diagnose(p.model, p.train.joints, r.calibrator.result_.values)
    by_target = {c["alone"]: c for c in d["targets"]}
    assert list(by_target) == ["A", "B", "C"]
    a = by_target["A"]
    assert a["condition_number_unit_columns"]["alone"] > 10 * a["condition_number_unit_columns"]["joint"]
    assert a["condition_number_unit_columns"]["joint"] == pytest.approx(d["indices"]["condition_number_unit_columns"])
    # alone |r| > 0.999; with B and C 1 - |r| at least 20 times larger (the wrist pairs stay
    # correlated near 0.95 on these poses: the comparison says so, it does not round them away)
    pairs = {(pair["a"], pair["b"]): pair for pair in a["pairs"]}
    assert {("a5", "theta5"), ("d5", "alpha5")} <= set(pairs), a["pairs"]
    for pair in pairs.values():
        assert abs(pair["r_alone"]) > 0.999 and 1 - abs(pair["r"]) > 20 * (1 - abs(pair["r_alone"]))
    for pair in a["pairs"]:   # r as the joint fit's correlation matrix has it
        i, j = d["names"].index(pair["a"]), d["names"].index(pair["b"])
        assert pair["r"] == pytest.approx(d["correlation"][i, j])
        assert not ({pair["a"], pair["b"]} & {"tool_x[B]", "tool_y[B]", "tool_z[B]"})
    assert "a5/theta5 r +1.000 -> +0.9" in a["summary"] and "with all 3 targets" in a["summary"]
    assert r.to_dict()["diagnostics"]["targets"][0]["alone"] == "A"


def test_a_runs_diagnostics_give_the_correlation_with_a_poses_readings_sharing_their_error():
    """The run's diagnostics carry the pose-clustered correlation of its own training residuals
    (observability.pose_clustered_correlation on the scaled regressor), in the matrix, in each
    correlated pair and in the target comparison's pairs."""
    r = run("targets", "lm")
    p = r.prepared
    d = r.diagnostics()
    values = r.calibrator.result_.values
    G = obs.scaled_regressor(p.model, p.train.joints, values).reshape(len(p.train), p.model.dim, -1)
    residuals = p.train.measurements - r.calibrator.predict(p.train.joints)
    expected = obs.pose_clustered_correlation(G, residuals)
    np.testing.assert_allclose(d["correlation_pose_clustered"], expected, atol=1e-12)
    assert not np.allclose(expected, d["correlation"], atol=0.02)
    for pair in d["correlated_pairs"] + [q for c in d["targets"] for q in c["pairs"]]:
        i, j = d["names"].index(pair["a"]), d["names"].index(pair["b"])
        assert pair["r_pose_clustered"] == pytest.approx(expected[i, j])
    assert "pose-clustered" in d["targets"][0]["summary"]
    assert "correlation_pose_clustered" not in diagnose(p.model, p.train.joints, values)


def test_the_common_condition_number_is_that_of_the_schur_complement():
    """common_condition against the textbook route: S = A'A - A'B (B'B)^-1 B'A of the shared
    columns A with the others B free, scaled to a unit diagonal; cond(G) = sqrt(cond(S))."""
    rng = np.random.default_rng(3)
    G = rng.normal(size=(60, 7)) * np.array([1.0, 5.0, 0.2, 1.0, 3.0, 1.0, 0.5])
    G[:, 5] = G[:, 0] + 0.05 * G[:, 5]            # a shared column nearly explained by another
    common = np.array([True, True, True, False, False, True, False])
    A, B = G[:, common], G[:, ~common]
    S = A.T @ A - A.T @ B @ np.linalg.solve(B.T @ B, B.T @ A)
    d = 1.0 / np.sqrt(np.diag(S))
    assert common_condition(G, common) == pytest.approx(np.sqrt(np.linalg.cond(d[:, None] * S * d)), rel=1e-8)
    assert common_condition(G, np.ones(7, bool)) == pytest.approx(
        indices(G)["condition_number_unit_columns"], rel=1e-12)


def test_the_other_targets_lower_the_condition_of_the_shared_parameters():
    """The kinematic and tracker parameters (each fit's tool points projected out) of A (on the
    flange axis) alone are ill-conditioned, with B and C tenfold better; the joint figure is the
    same for every target. (Adding data cannot lower the information in any direction, but it can
    raise a condition number: here C alone is 12.4, all three 12.7; the real data in
    benchmarks/bench_targets.py.)"""
    r = run("targets", "lm")
    p = r.prepared
    d = diagnose(p.model, p.train.joints, r.calibrator.result_.values)
    common = {c["alone"]: c["condition_number_common"] for c in d["targets"]}
    assert len({c["joint"] for c in common.values()}) == 1
    assert common["A"]["alone"] > 10 * common["A"]["joint"]
    assert "of the kinematic and tracker parameters" in d["targets"][0]["summary"]


def test_diagnostics_of_a_pose_fit_compare_it_with_the_position_alone():
    r = run("pose", "lm")
    p = r.prepared
    (comparison,) = diagnose(p.model, p.train.joints, r.calibrator.result_.values)["targets"]
    assert comparison["alone"] == "position only"
    cond = comparison["condition_number_unit_columns"]
    assert cond["alone"] > cond["joint"]


def test_one_position_target_has_no_target_comparison():
    data, robot, _ = simulated("targets")
    one = data.target("B")
    model = prepare(one, robot).model
    assert diagnose(model, one.joints)["targets"] == []


def test_a_guessed_tool_point_or_tool_frame_that_moved_far_is_a_warning():
    """Tool points and a pose's tool frame guessed from the data are judged against their start
    (the setup fitted on nominal kinematics), not the raw guess; the start itself gives no
    warning, a tool point 30 mm off it (limit 25 mm) and a tool frame turned 7 deg (limit 6 joints
    x 1 deg) do."""
    for kind, name, change, limit in (("targets", "tool_y[C]", 30.0, "25 mm"), ("pose", "tool_rz", np.radians(7.0),
                                                                           "6 deg")):
        r = run(kind, "lm")
        model, setup = r.prepared.model, r.prepared.spec.setup
        sources, start = start_sources(model, setup), dict(zip(model.params.names, model.values))
        std = np.zeros(len(model.values))
        assert judge(model, model.values, std, sources, True, "", start=start) == []
        values = model.values.copy()
        values[model.params.index(name)] += change
        (warning,) = judge(model, values, std, sources, True, "", start=start)
        assert warning["check"] == "change" and warning["name"] == name
        assert "its start (guessed from the data" in warning["message"] and limit in warning["message"]


def test_one_target_tool_point_from_the_robot_file_is_still_not_judged():
    data, robot, _ = simulated("targets")
    model = prepare(data.target("B"), robot).model
    values = model.params.nominal.copy()
    values[model.params.index("tool_x")] += 100.0
    assert judge(model, values, np.zeros(len(values)), start_sources(model, Setup()), True, "") == []


@pytest.fixture(scope="module")
def real_three(lasertracker_dir):
    """The real IRB120 data, all three reflectors, every second pose (491 poses)."""
    data = read_lasertracker(lasertracker_dir, smr="all")
    return data.subset(np.arange(0, len(data), 2))


def test_real_three_reflectors_networks_and_phys_beat_the_geometry_on_every_reflector(real_three):
    """The residual networks (svm, rbf), the joint-error network (bp) and phys on the stacked
    nine-column residual of the real data: each beats lm on every reflector's test rows."""
    robot = load_robot("irb120")
    runs = {key: run_calibration(real_three, robot, RunSpec().with_method(key, OPTIONS.get(key, {})))
            for key in ("lm", "phys", "svm", "rbf", "bp")}
    lm = rms(runs["lm"].target_errors["after"]["test"])
    for key, r in runs.items():
        # the tool points guessed from the data (SMR1 ~70 mm off its ~118 mm on the flange axis
        # before the setup fit) are judged against their start, so no false alarm
        assert r.warnings == [], (key, r.warnings)
        assert r.calibrator.predict(r.prepared.test.joints).shape == (len(r.prepared.test), 9)
        if key != "lm":
            assert np.all(rms(r.target_errors["after"]["test"]) < lm), (key, lm, rms(r.target_errors["after"]["test"]))

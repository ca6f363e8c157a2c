"""The use side of several targets and pose data: model file, predict, export, compensate, validate.

Simulated sessions with known truth (three reflectors; a 6-DoF tracker) and the real IRB120 data
(three SMRs, ``../shared/data/irb120-lasertracker``, read in place).
"""
import csv
import io
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calib_core.calibrate import run_calibration
from calib_core.cli.main import main
from calib_core.io.dataset import ORIENTATION_SCALE, Dataset
from calib_core.io.lasertracker import read_lasertracker
from calib_core.models.frames import make_frames
from calib_core.models.kinematics import forward_frames, forward_tools
from calib_core.models.measurement import build_model, tracker_rotation
from calib_core.models.robots import load_robot
from calib_core.models.tool_tilt import GRAVITY
from calib_core.runspec import RunSpec, Split
from calib_core.io.errors import DatasetError
from calib_core.use.model_file import CalibratedModel, ModelFileError, model_document
from calib_core.use.compensate import compensate
from calib_core.use.export import export
from calib_core.use.orientation import orientation_values
from calib_core.use.pose_compensate import compensate_frames, default_tcp
from calib_core.use.validate import format_validation, validate
from tests.core.test_contract import FAST
from tests.core.urdf_reference import urdf_frames, urdf_points

REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "irb120-lasertracker"
TOOLS = {"A": (30.0, 0.0, 110.0), "B": (-15.0, 26.0, 120.0), "C": (-15.0, -26.0, 95.0)}
WEIGHT = 2.0          # mm per degree of the simulated pose data


def truth_session(measurement: str, n: int = 80, seed: int = 3, names: tuple = tuple(TOOLS)):
    """A simulated session (Dataset) and its true model: perturbed IRB120 kinematics, the
    reflectors ``names`` (position) or one measured frame (pose), a tracker 2 m away; noise 0.01 mm
    (and 0.01 deg)."""
    robot = load_robot("irb120")
    rng = np.random.default_rng(seed)
    lo, hi = robot.joint_limits.T
    q = rng.uniform(0.6 * lo, 0.6 * hi, size=(n, robot.n_joints))
    targets = names if measurement == "position" else None
    tool = {k: TOOLS[k] for k in names} if measurement == "position" else {"tool": TOOLS["A"]}
    width = 3 * len(names) if measurement == "position" else 12
    model = build_model(robot, measurement, q, np.zeros((n, width)), tool=tool, targets=targets,
                        orientation_weight=WEIGHT)
    values = model.values.copy()
    k = model.n_kin
    values[:k] += rng.normal(0.0, 1.0, k) * np.where(np.array(model.params.units[:k]) == "mm", 0.3, 0.002)
    values[-6:] = [0.01, -0.02, 0.03, 2000.0, 150.0, -400.0]
    if measurement == "pose":
        values[k + 3:k + 6] = [0.2, -0.1, 0.4]
    truth = replace(model, base2tracker=np.eye(3)).with_values(values)
    y = truth.predict(None, q)
    y[:, :3 * len(truth.target_names)] += rng.normal(0.0, 0.01, size=(n, 3 * len(truth.target_names)))
    if measurement == "pose":          # the measured frame turned by about 0.01 deg
        turn = tracker_rotation(rng.normal(0.0, np.radians(0.01), size=(n, 3)))
        y[:, 3:] = (turn @ y[:, 3:].reshape(n, 3, 3)).reshape(n, 9)
    return Dataset(q, y, measurement, targets=targets, orientation_weight=WEIGHT), truth


@pytest.fixture(scope="module", params=["position", "pose"])
def session(request):
    return truth_session(request.param)


def written(model: CalibratedModel, folder: Path) -> Path:
    """The model file of ``model`` written to ``folder``."""
    path = folder / "m.json"
    path.write_text(json.dumps(model.document))
    return path


def spec(key: str) -> RunSpec:
    s = RunSpec().with_method(key, FAST.get(key, {}))
    return replace(s, setup=replace(s.setup, orientation_weight=WEIGHT))


@pytest.fixture(scope="module")
def saved(session):
    """Per method: the run and its model file read back from JSON text."""
    data, truth = session
    out = {}
    for key in ("lm", "phys", "em"):
        run = run_calibration(data, truth.robot, spec(key))
        out[key] = run, CalibratedModel(json.loads(json.dumps(model_document(run))))
    return out


@pytest.mark.parametrize("key", ["lm", "phys", "em"])
def test_a_multi_target_or_pose_model_file_predicts_as_its_method(key, saved, session):
    data, _ = session
    run, model = saved[key]
    q = np.random.default_rng(1).uniform(-1.0, 1.0, size=(40, 6))
    np.testing.assert_allclose(model.predict(q), run.calibrator.predict(q), atol=1e-9, rtol=0)
    assert model.targets == run.prepared.model.target_names
    np.testing.assert_allclose(model.tools, run.prepared.model.with_values(run.calibrator.result_.values).tools,
                               atol=1e-12)
    assert model.geometry.orientation_weight == pytest.approx(run.prepared.train.orientation_weight)
    setup = model.document["setup"]
    if data.measurement == "position":
        assert set(setup["tools"]) == set(TOOLS) and "tool" not in setup
        np.testing.assert_allclose([setup["tools"][n] for n in model.targets], model.tools, atol=1e-12)
    else:
        np.testing.assert_allclose(np.array(setup["tool_frame"])[:3, :3], model.geometry.tool_rotation, atol=1e-12)
        np.testing.assert_allclose(np.array(setup["tool_frame"])[:3, 3], model.tool, atol=1e-12)
    # every target's base-frame point maps back to what the tracker reads
    M, t = model.base2tracker()
    K = len(model.targets)
    np.testing.assert_allclose(model.target_positions(q) @ M.T + t,
                               model.predict(q)[:, :3 * K].reshape(len(q), K, 3), atol=1e-9)
    # the geometric metrics are pooled over every target's readings, like the run's
    geometry = run.prepared.model.with_values(run.calibrator.result_.values)
    train = run.prepared.train
    e = np.linalg.norm((train.measurements[:, :3 * K] - geometry.predict(None, train.joints)[:, :3 * K])
                       .reshape(len(train), K, 3), axis=2)
    assert model.metrics["geometric"]["train"]["rmse"] == pytest.approx(float(np.sqrt(np.mean(e ** 2))), rel=1e-12)


def test_the_flange_pose_of_a_geometric_model_is_its_forward_kinematics(saved):
    _, model = saved["lm"]
    q = np.random.default_rng(2).uniform(-1.0, 1.0, size=(25, 6))
    T = model.flange_poses(q)
    assert model.flange_prediction == "measured"
    # from the predicted measured frame (pose) or the rigid fit of three points: exact for geometry
    np.testing.assert_allclose(T, forward_frames(model.geometry.chain, model.kinematics, q), atol=1e-9)


def test_the_flange_pose_of_phys_is_at_its_corrected_joints_turned_by_its_tool_tilt(saved, session):
    data, _ = session
    _, model = saved["phys"]
    q = np.random.default_rng(2).uniform(-1.0, 1.0, size=(25, 6))
    corrected = forward_frames(model.geometry.chain, model.kinematics, q + model.predictor.joint_errors(q))
    assert np.abs(model.predictor.joint_errors(q)).max() > 1e-7     # the correction is not zero
    if data.measurement == "pose":                                     # no tilt: the frame is measured
        assert model.predictor.tilt is None
        np.testing.assert_allclose(model.flange_poses(q), corrected, atol=1e-9)
        return
    # three reflectors: the tool tilts by w = A R^T g about the corrected flange (to first order)
    w = np.einsum("ij,nkj,k->ni", model.predictor.tilt, corrected[:, :3, :3], GRAVITY)
    turned = corrected.copy()
    turned[:, :3, :3] = corrected[:, :3, :3] @ Rotation.from_rotvec(w).as_matrix()
    assert np.abs(model.flange_poses(q) - corrected).max() > 1e-6      # the tilt is seen
    np.testing.assert_allclose(model.flange_poses(q), turned, atol=1e-8)


def test_the_flange_pose_of_two_targets_is_the_geometry_at_the_corrected_joints():
    data, truth = truth_session("position", names=("A", "B"))
    run = run_calibration(data, truth.robot, spec("phys"))
    model = CalibratedModel(json.loads(json.dumps(model_document(run))))
    q = data.joints[:20]
    assert model.flange_prediction == "joints"
    corrected = forward_frames(model.geometry.chain, model.kinematics, q + model.predictor.joint_errors(q))
    np.testing.assert_allclose(model.flange_poses(q), corrected, atol=1e-9)
    assert np.abs(model.predictor.joint_errors(q)).max() > 1e-7


def test_predict_writes_every_target_and_the_flange_pose(saved, session, tmp_path, capsys):
    data, _ = session
    _, model = saved["em"]
    path = written(model, tmp_path)
    q = data.joints[:5]
    (tmp_path / "q.csv").write_text("q1,q2,q3,q4,q5,q6\n" + "".join(",".join(repr(float(v)) for v in r) + "\n"
                                                                    for r in np.degrees(q)))
    assert main(["predict", str(path), str(tmp_path / "q.csv")]) == 0
    rows = list(csv.DictReader(io.StringIO(capsys.readouterr().out)))
    names = ["x", "y", "z"] if data.measurement == "pose" else [f"{c}[{n}]" for n in TOOLS for c in "xyz"]
    flange = [f"flange_{c}" for c in ("x", "y", "z", "qw", "qx", "qy", "qz", "rx", "ry", "rz")]
    assert list(rows[0]) == [f"q{j}" for j in range(1, 7)] + names + flange + ["in_region"]
    points = np.array([[float(r[c]) for c in names] for r in rows])
    np.testing.assert_allclose(points, model.target_positions(q).reshape(5, -1), atol=1e-6)
    T = model.flange_poses(q)
    np.testing.assert_allclose([[float(r[c]) for c in flange[:3]] for r in rows], T[:, :3, 3], atol=1e-6)
    quat = np.array([[float(r[c]) for c in flange[3:7]] for r in rows])
    np.testing.assert_allclose(Rotation.from_quat(quat[:, [1, 2, 3, 0]]).as_matrix(), T[:, :3, :3], atol=1e-9)
    angles = np.radians([[float(r[c]) for c in flange[7:]] for r in rows])
    R = [tracker_rotation(a) for a in angles]           # XYZ fixed axes: Rz(rz) Ry(ry) Rx(rx)
    np.testing.assert_allclose(R, T[:, :3, :3], atol=1e-9)


@pytest.mark.parametrize("session", ["pose"], indirect=True)
def test_a_pose_model_predicts_the_measured_frame_of_its_flange(saved, session):
    data, truth = session
    _, model = saved["lm"]
    q = data.joints[:10]
    T = model.flange_poses(q)
    M, _ = model.base2tracker()
    frame = M @ T[:, :3, :3] @ model.geometry.tool_rotation * ORIENTATION_SCALE * model.geometry.orientation_weight
    np.testing.assert_allclose(frame.reshape(10, 9), model.predict(q)[:, 3:], atol=1e-9)
    # the calibrated tool frame is the true one within a few hundredths of a degree
    angle = np.degrees(Rotation.from_matrix(model.geometry.tool_rotation.T @ truth.tool_rotation).magnitude())
    assert angle < 0.05


def test_a_bad_layout_is_an_error_naming_the_field(saved):
    _, model = saved["lm"]
    for field, value in (("targets", ["A", "A", "C"]), ("orientation_weight", -1.0), ("targets", ["A"])):
        doc = json.loads(json.dumps(model.document))
        doc["parameters"][field] = value
        with pytest.raises(ModelFileError, match=r"parameters"):
            CalibratedModel(doc)


@pytest.fixture(scope="module")
def real_model(tmp_path_factory):
    if not REAL.is_dir():
        pytest.skip(f"{REAL} not found")
    path = tmp_path_factory.mktemp("real") / "m.json"
    assert main(["calibrate", str(REAL), "--smr", "all", "--save-model", str(path)]) == 0
    return CalibratedModel.load(path), read_lasertracker(REAL, smr="all")


def test_the_real_three_smr_model_reads_back(real_model):
    model, data = real_model
    assert model.targets == ("SMR1", "SMR2", "SMR3")
    q = data.joints[:50]
    refit = model.geometry.predict(None, q)
    np.testing.assert_allclose(model.predict(q), refit, atol=1e-9, rtol=0)
    # the points of every SMR match the readings to the calibration's accuracy
    M, t = model.base2tracker()
    err = np.linalg.norm(model.target_positions(q) @ M.T + t - data.points()[:50], axis=2)
    assert err.shape == (50, 3) and np.sqrt(np.mean(err ** 2)) < 1.0
    _, p = forward_tools(model.geometry.chain, model.kinematics, q, model.tools)
    np.testing.assert_allclose(model.target_positions(q), p, atol=1e-9)


def with_run_split(data: Dataset, run) -> Dataset:
    """``data`` with the run's train/test split as its split column."""
    split = np.empty(len(data), dtype=object)
    split[run.prepared.train_index], split[run.prepared.test_index] = "train", "test"
    return replace(data, split=split.astype(str))


@pytest.mark.parametrize("key", ["lm", "phys"])
def test_validate_on_the_training_file_gives_the_run_per_target_and_orientation(key, saved, session):
    data, _ = session
    run, model = saved[key]
    report = validate(model, with_run_split(data, run), keep_frame=True)
    for split in ("train", "test"):
        assert report["metrics"][split]["rmse"] == pytest.approx(run.metrics["after"][split]["rmse"], rel=1e-9)
        assert report["orientation"]["metrics"][split]["rmse"] == \
            pytest.approx(run.orientation_metrics()["after"][split]["rmse"], rel=1e-6)
        for name, by_stage in (run.target_metrics() or {}).items():
            assert report["targets"][name]["metrics"][split]["max"] == \
                pytest.approx(by_stage["after"][split]["max"], rel=1e-9)
    assert set(report["targets"]) == set(model.targets)
    row = report["points"][0]
    assert set(row["targets"]) == set(model.targets) and set(row["orientation"]) == {"after", "geometric", "nominal"}
    text = format_validation(report)
    assert "flange orientation error (deg)" in text
    assert all(f"{name} model" in text for name in model.targets if len(model.targets) > 1)


def moved(data: Dataset, degrees: float, shift) -> Dataset:
    """The same session seen by a tracker turned about z and shifted (mm): points and frames."""
    R = tracker_rotation(np.array([0.0, 0.0, np.radians(degrees)]))
    values = data.measurements.copy()
    K = data.n_targets if data.measurement == "position" else 1
    values[:, :3 * K] = (data.points() @ R.T + shift).reshape(len(data), 3 * K)
    if data.measurement == "pose":
        scale = ORIENTATION_SCALE * data.orientation_weight
        values[:, 3:] = (R @ data.rotations() * scale).reshape(len(data), 9)
    return replace(data, measurements=values)


def test_validate_registers_a_moved_tracker_on_every_target(saved, session):
    data, _ = session
    _, model = saved["em"]
    day2 = data.subset(np.arange(50, 80))
    here, there = validate(model, day2), validate(model, moved(day2, 25.0, [300.0, -50.0, 10.0]))
    assert there["registration"]["change"]["rotation_deg"] == pytest.approx(25.0, abs=0.01)
    for a, b in ((here, there), (here["orientation"], there["orientation"])):
        for part in ("metrics", "geometric_metrics"):
            assert b[part]["all"]["rmse"] == pytest.approx(a[part]["all"]["rmse"], rel=1e-6, abs=1e-9)
    assert there["baseline"]["metrics"]["all"]["rmse"] == pytest.approx(here["baseline"]["metrics"]["all"]["rmse"],
                                                                          rel=1e-6)
    # the stored frame kept: the moved session is far off
    assert validate(model, moved(day2, 25.0, [300.0, -50.0, 10.0]), keep_frame=True)["metrics"]["all"]["rmse"] > 50


def test_validate_names_a_target_the_model_does_not_have(saved, session):
    data, _ = session
    if data.measurement == "pose":
        with pytest.raises(DatasetError, match="calibrated on pose data"):
            validate(saved["lm"][1], Dataset(data.joints, data.measurements[:, :3], "position"))
        return
    with pytest.raises(DatasetError, match="the model has no target 'D'"):
        validate(saved["lm"][1], replace(data, targets=("A", "B", "D")))
    # a session of two of the three targets: scored on those, no orientation
    report = validate(saved["lm"][1], Dataset(data.joints, data.measurements[:, 3:], "position", targets=("B", "C")))
    assert set(report["targets"]) == {"B", "C"} and report["orientation"] is None


def test_validate_a_real_three_smr_model_on_other_rows(tmp_path, capsys):
    """lm on the real rows 1-800 of SMR1-3 (all training), scored on rows 801-982."""
    if not REAL.is_dir():
        pytest.skip(f"{REAL} not found")
    data = read_lasertracker(REAL, smr="all")
    run = run_calibration(data.subset(np.arange(800)), load_robot("irb120"),
                          RunSpec(split=Split(test_fraction=0.0)))
    path = tmp_path / "m.json"
    path.write_text(json.dumps(model_document(run)))
    (tmp_path / "day2").mkdir()
    for name in ("joints_deg.txt", "smr1_mm.txt", "smr2_mm.txt", "smr3_mm.txt"):
        rows = (REAL / name).read_text().splitlines()[800:]
        (tmp_path / "day2" / name).write_text("\n".join(rows) + "\n")
    assert main(["validate", str(path), str(tmp_path / "day2"), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["n_points"] == 182 and set(report["targets"]) == {"SMR1", "SMR2", "SMR3"}
    for name in report["targets"]:
        t = report["targets"][name]
        assert t["metrics"]["all"]["rmse"] < t["nominal_metrics"]["all"]["rmse"]
    o = report["orientation"]
    assert o["metrics"]["all"]["rmse"] < o["nominal_metrics"]["all"]["rmse"]
    assert report["metrics"]["all"]["rmse"] < 1.0
    assert not any("training session" in w for w in report["warnings"])


def small_turns(n: int, degrees: float, seed: int = 5) -> np.ndarray:
    return tracker_rotation(np.random.default_rng(seed).normal(0.0, np.radians(degrees), size=(n, 3)))


@pytest.mark.parametrize("session", ["position"], indirect=True)
@pytest.mark.parametrize("key", ["lm", "em"])
def test_compensate_points_for_a_named_target(key, saved, session):
    data, _ = session
    _, model = saved[key]
    q = data.joints[:12]
    wanted = model.tool_positions(q, target="B") + [0.4, -0.3, 0.2]
    comp = compensate(model, wanted, q, target="B")
    np.testing.assert_allclose(model.tool_positions(comp.joints, target="B"), wanted, atol=1e-5)
    assert comp.error.max() < 1e-5 and comp.summary()["target"] == "B" and not comp.flags["not_converged"].any()
    assert np.abs(comp.change_deg).max() < 1.0
    other = compensate(model, wanted, q)                       # the first target, A, on the points
    np.testing.assert_allclose(model.tool_positions(other.joints, target="A"), wanted, atol=1e-5)
    assert np.abs(other.joints - comp.joints).max() > 1e-3
    assert other.summary()["target"] == "A" and other.summary_line().startswith("12 targets for A's point")
    with pytest.raises(ValueError, match="no target 'Z'"):
        compensate(model, wanted, q, target="Z")


@pytest.mark.parametrize("key", ["lm", "phys", "em"])
def test_compensate_frames_reaches_position_and_orientation(key, saved, session):
    data, _ = session
    _, model = saved[key]
    target = None if data.measurement == "pose" else "C"
    q = data.joints[:10]
    tcp = default_tcp(model, target)
    wanted = model.flange_poses(q) @ tcp
    wanted[:, :3, :3] = small_turns(10, 0.2) @ wanted[:, :3, :3]
    wanted[:, :3, 3] += [0.3, 0.2, -0.4]
    comp = compensate_frames(model, wanted, q, target=target, max_change_deg=5.0)
    reached_R = model.flange_poses(comp.joints)[:, :3, :3] @ tcp[:3, :3]
    turn = np.degrees(Rotation.from_matrix(np.swapaxes(reached_R, 1, 2) @ wanted[:, :3, :3]).magnitude())
    np.testing.assert_allclose(model.tool_positions(comp.joints, target=target), wanted[:, :3, 3], atol=1e-5)
    assert turn.max() < 1e-5
    np.testing.assert_allclose(comp.orientation_error, turn, atol=1e-6)
    assert not comp.flags["not_converged"].any() and not comp.flags["large_change"].any()
    if data.measurement == "pose":       # the TCP is the measured (tool) frame, not the flange's orientation
        assert Rotation.from_matrix(tcp[:3, :3]).magnitude() > np.radians(5)
    # from computed nominal solutions: the same reach
    computed = compensate_frames(model, wanted, target=target, start_pose=q[0])
    assert computed.summary()["nominal"] == "computed" and computed.error.max() < 1e-5
    assert computed.orientation_error.max() < 1e-5
    if data.measurement != "pose":       # without a target the first one's point, named
        first = compensate_frames(model, model.flange_poses(q) @ default_tcp(model, "A"), q)
        assert first.summary()["target"] == "A" and first.error.max() < 1e-5


def test_compensate_from_the_command_line_with_frames(saved, session, tmp_path, capsys):
    data, _ = session
    _, model = saved["em"]
    path = written(model, tmp_path)
    q = data.joints[:4]
    target = [] if data.measurement == "pose" else ["--target", "B"]
    wanted = model.flange_poses(q) @ default_tcp(model, None if not target else "B")
    wanted[:, :3, 3] += 0.5
    values = orientation_values(wanted[:, :3, :3])
    for columns, part in (("qw,qx,qy,qz", values[:, :4]), ("rx,ry,rz", values[:, 4:])):
        rows = np.column_stack([wanted[:, :3, 3], part, np.degrees(q)])
        (tmp_path / "t.csv").write_text(f"x,y,z,{columns},q1,q2,q3,q4,q5,q6\n" +
                                        "".join(",".join(repr(float(v)) for v in r) + "\n" for r in rows))
        assert main(["compensate", str(path), str(tmp_path / "t.csv"), *target]) == 0
        captured = capsys.readouterr()
        out = list(csv.DictReader(io.StringIO(captured.out)))
        assert list(out[0])[:7] == ["x", "y", "z", "qw", "qx", "qy", "qz"]
        assert max(float(r["predicted_orientation_error_deg"]) for r in out) < 1e-5
        tcp = " for B's point" if target else ""                    # the summary names a model's target
        assert f"4 target frames{tcp} (given nominal solutions)" in captured.err and " deg; " in captured.err
        joints = np.radians([[float(r[f"q{j}"]) for j in range(1, 7)] for r in out])
        np.testing.assert_allclose(model.tool_positions(joints, target=None if not target else "B"),
                                   wanted[:, :3, 3], atol=1e-5)
    assert main(["compensate", str(path), str(tmp_path / "t.csv"), "--target", "nowhere"]) == 2
    assert "--target: the model has no target 'nowhere'" in capsys.readouterr().err
    (tmp_path / "bad.csv").write_text("x,y,z,qw,qx,qy,qz\n400,0,500,1,0,0,0\n400,0,500,0.5,0,0,0\n")
    assert main(["compensate", str(path), str(tmp_path / "bad.csv")]) == 2
    assert "not a unit quaternion" in capsys.readouterr().err


@pytest.mark.parametrize("key", ["lm", "em"])
def test_the_urdf_tool_link_is_a_full_frame_when_the_data_give_one(key, saved, session):
    data, _ = session
    _, model = saved[key]
    text = export(model, "urdf")
    g = model.export_geometry
    q = np.random.default_rng(4).uniform(-1.5, 1.5, size=(20, 6))
    flange = forward_frames(g.chain, g.values[:g.n_kin], q)
    np.testing.assert_allclose(urdf_frames(text, "armcal_flange", q), flange, atol=1e-6)
    if data.measurement == "pose":
        tool = flange @ make_frames(g.tool_rotation, g.tools[0])
        np.testing.assert_allclose(urdf_frames(text, "armcal_tool", q), tool, atol=1e-6)
        assert Rotation.from_matrix(g.tool_rotation).magnitude() > np.radians(5)      # not the flange's
        assert "armcal_tool the calibrated measured frame" in text
    else:
        assert "armcal_tool" not in text
        points = forward_tools(g.chain, g.values[:g.n_kin], q, g.tools)[1]
        for k, name in enumerate(TOOLS):
            np.testing.assert_allclose(urdf_points(text, f"armcal_target_{name}", q), points[:, k], atol=1e-6)
            np.testing.assert_allclose(urdf_frames(text, f"armcal_target_{name}", q)[:, :3, :3], flange[:, :3, :3],
                                       atol=1e-9)
    table = export(model, "dh-csv")
    for name, point in zip(g.targets or ("tool",), g.tools):
        label = "tool_mm" if g.targets is None else f"tool_mm[{name}]"
        line = next(x for x in table.splitlines() if x.startswith(f"# {label} "))
        np.testing.assert_allclose([float(v) for v in line.split(": ")[1].split(",")], point, atol=1e-12)
    if data.measurement == "pose":
        line = next(x for x in table.splitlines() if x.startswith("# tool_rotation_deg"))
        R = tracker_rotation(np.radians([float(v) for v in line.split(": ")[1].split(",")]))
        np.testing.assert_allclose(R, g.tool_rotation, atol=1e-12)


@pytest.mark.parametrize("session", ["position"], indirect=True)
def test_target_link_names_are_safe_and_distinct(saved):
    _, model = saved["lm"]
    doc = json.loads(json.dumps(model.document))
    doc["parameters"]["targets"] = ["SMR 1", "SMR/1", "C"]
    doc["parameters"]["names"] = [n.replace("[A]", "[SMR 1]").replace("[B]", "[SMR/1]")
                                  for n in doc["parameters"]["names"]]
    text = export(CalibratedModel(doc), "urdf")
    assert 'name="armcal_target_SMR_1"' in text and 'name="armcal_target_SMR_1_"' in text


def test_a_one_target_file_of_before_has_one_unnamed_target(tmp_path, capsys):
    fixture = Path(__file__).parent / "fixtures" / "model_files_2026-12-18" / "phys-position.json"
    model = CalibratedModel.load(fixture)
    assert "targets" not in model.document["parameters"] and model.targets == ("tool",)
    q = np.random.default_rng(3).uniform(-1.0, 1.0, size=(8, 6))
    np.testing.assert_allclose(model.tool_positions(q, target="tool"), model.tool_positions(q), atol=0)
    np.testing.assert_allclose(model.target_positions(q)[:, 0], model.tool_positions(q), atol=1e-9)
    with pytest.raises(ValueError, match="no target 'SMR1'"):
        model.tool_positions(q, target="SMR1")
    (tmp_path / "q.csv").write_text("q1,q2,q3,q4,q5,q6\n10,20,-30,40,50,60\n")
    assert main(["predict", str(fixture), str(tmp_path / "q.csv")]) == 0
    assert capsys.readouterr().out.splitlines()[0] == "q1,q2,q3,q4,q5,q6,x,y,z,in_region"

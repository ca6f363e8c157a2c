"""Validating a stored calibration: the sensor re-registered on the session, the nominal robot beside
the model, warnings on training poses; with the stored set-up kept, its own training file gives the
run's metrics back."""
import re

import numpy as np
import pytest

from calib_core.calibrate import run_calibration
from calib_core.io.dataset import Dataset
from calib_core.io.errors import DatasetError
from calib_core.io.read import read_dataset
from calib_core.io.writer import write_csv
from calib_core.io.lasertracker import to_cable
from calib_core.use.model_file import CalibratedModel, model_document
from calib_core.models.robots import load_robot
from calib_core.simulate.session import simulate
from calib_core.use.validate import format_validation, validate
from calib_core.runspec import RunSpec, Split

PARTS = ("metrics", "geometric_metrics")


@pytest.mark.parametrize("preset,key", [("paper", "lm"), ("laser-tracker", "rbf")])
def test_validate_with_the_stored_setup_on_the_training_file_equals_calibrate(tmp_path, preset, key):
    data, truth = simulate(preset, seed=2)
    write_csv(data, tmp_path / "s.csv")
    data = read_dataset(tmp_path / "s.csv")
    run = run_calibration(data, truth.robot, truth.run_spec.with_method(key))
    model = CalibratedModel(model_document(run))
    report = validate(model, data, keep_frame=True)        # cable data keeps its anchor by default
    for split in ("train", "test"):
        for k, v in run.metrics["after"][split].items():
            assert report["metrics"][split][k] == pytest.approx(v, rel=1e-9, abs=1e-12)
    after = {p["index"]: p["after"] for p in run.points()}
    assert np.allclose([p["after"] for p in report["points"]], [after[i] for i in range(len(data))])
    if data.measurement == "position":
        p = report["points"][0]
        assert np.hypot(np.hypot(p["dx"], p["dy"]), p["dz"]) == pytest.approx(p["after"])
        # registered on its own session, the frame hardly moves and the figures stay close
        registered = validate(model, data)
        assert registered["registration"]["change"]["translation_norm_mm"] < 0.5
        assert registered["metrics"]["all"]["rmse"] == pytest.approx(report["metrics"]["all"]["rmse"], abs=0.02)
    assert any("the training session itself" in w for w in report["warnings"])
    assert "RMSE" in format_validation(report)


def test_validate_refuses_other_data():
    cable, truth = simulate("paper", seed=0)
    position, _ = simulate("laser-tracker", seed=0)
    model = CalibratedModel(model_document(run_calibration(cable, truth.robot, truth.run_spec)))
    with pytest.raises(DatasetError, match="calibrated on cable data"):
        validate(model, position)
    with pytest.raises(DatasetError, match="the session has 3 point.s.; registering the cable anchor"):
        validate(model, cable.subset(np.arange(3)))


def rigid(data: Dataset, degrees: float, shift) -> Dataset:
    """The same measurements seen by a tracker turned about z and shifted (mm)."""
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return Dataset(joints=data.joints, measurements=data.measurements @ R.T + np.asarray(shift, float),
                   measurement="position")


@pytest.fixture(scope="module")
def real_phys(real_position):
    """phys on the real rows 1-800 (all training)."""
    train = real_position.subset(np.arange(800))
    run = run_calibration(train, load_robot("irb120"), RunSpec(split=Split(test_fraction=0.0)).with_method("phys"))
    return CalibratedModel(model_document(run))


def test_a_tracker_moved_rigidly_gives_the_same_figures(real_phys, real_position):
    model = real_phys
    day2 = real_position.subset(np.arange(800, 982))
    moved = rigid(day2, 20.0, [400.0, 0.0, 0.0])
    stored = validate(model, day2, keep_frame=True)
    unmoved, after_move = validate(model, day2), validate(model, moved)
    for part in PARTS + ("baseline",):
        a = stored[part] if part != "baseline" else stored[part]["metrics"]
        b = after_move[part] if part != "baseline" else after_move[part]["metrics"]
        c = unmoved[part] if part != "baseline" else unmoved[part]["metrics"]
        for k in ("rmse", "mean_abs", "max", "sd"):
            assert b["all"][k] == pytest.approx(c["all"][k], abs=1e-6), (part, k)
            if part != "geometric_metrics":    # (phys's geometric part alone is off by mm: its frame is the model's)
                assert b["all"][k] == pytest.approx(a["all"][k], abs=0.03), (part, k)
    change = after_move["registration"]["change"]
    assert change["rotation_deg"] == pytest.approx(20.0, abs=0.01)
    assert change["axis"][2] == pytest.approx(1.0, abs=1e-3)
    assert change["translation_norm_mm"] == pytest.approx(400.0, abs=1.0)
    assert after_move["registration"]["residual_rmse_mm"] == pytest.approx(after_move["metrics"]["all"]["rmse"])
    # the nominal baseline is shown, and this model beats it on new rows
    assert after_move["metrics"]["all"]["rmse"] < after_move["baseline"]["metrics"]["all"]["rmse"]
    # rows 801-982 are no training poses; those beyond the calibrated region are counted and named
    outside = int((~model.in_region(day2.joints)).sum())
    assert after_move["out_of_region"] == outside
    assert [p["in_region"] for p in after_move["points"]] == list(model.in_region(day2.joints))
    assert [w for w in after_move["warnings"] if "calibrated region" not in w] == []
    said = f"{outside} pose lies" if outside == 1 else f"{outside} poses lie"
    assert any(f"{said} outside the calibrated region" in w for w in after_move["warnings"]) == (outside > 0)
    # keeping the stored frame after the move is what validate did before: a figure in metres
    kept = validate(model, moved, keep_frame=True)
    assert kept["metrics"]["all"]["rmse"] > 100.0
    text = format_validation(kept)
    assert "nominal" in text and "stored set-up is kept" in text
    rows = [line.split() for line in text.splitlines() if re.match(r"^(model|geometric|nominal) ", line)]
    assert len(rows) == 3 and all(len(r) == 6 for r in rows)          # columns apart even above 1000 mm
    assert all(re.fullmatch(r"\d+\.\d{4}", v) for r in rows for v in r[2:])
    moved_text = format_validation(after_move)
    assert re.search(r"rotation (19.99|20.00)\d\d deg", moved_text) and "registered on this session (6 DoF" in moved_text


def test_repeated_training_poses_and_the_training_session_are_warned(real_phys, real_position):
    rows = real_position.subset(np.arange(700, 982))          # 100 training poses, 182 new ones
    report = validate(real_phys, rows)
    assert report["repeats"]["n_repeated"] == 100
    assert any(w.startswith("100 of 282 poses repeat training poses") for w in report["warnings"])
    assert not any("training session itself" in w for w in report["warnings"])
    whole = validate(real_phys, real_position)
    assert any("training session itself: it holds 800 of the model's 800" in w for w in whole["warnings"])
    assert any("own training session" in w for w in validate(real_phys, rows, same_session=True)["warnings"])
    # poses nudged beyond the tolerance are new poses
    nudged = Dataset(joints=rows.joints + np.radians(0.2), measurements=rows.measurements, measurement="position")
    assert validate(real_phys, nudged)["repeats"]["n_repeated"] == 0


def test_a_moved_cable_sensor_is_registered_when_the_session_says_so(real_position):
    """Real poses as cable lengths from an exit point, then from one moved by (60, -40, 25) mm."""
    anchor = real_position.measurements.mean(axis=0) + np.array([300.0, -400.0, 50.0])
    train = to_cable(real_position.subset(np.arange(800)), anchor)
    spec = RunSpec(split=Split(test_fraction=0.0)).with_method("phys")
    model = CalibratedModel(model_document(run_calibration(train, load_robot("irb120"), spec)))
    day2 = real_position.subset(np.arange(800, 982))
    same = validate(model, to_cable(day2, anchor))
    moved = to_cable(day2, anchor + np.array([60.0, -40.0, 25.0]))
    kept, registered = validate(model, moved), validate(model, moved, sensor_moved=True)
    assert same["registration"]["mode"] == "kept" and kept["metrics"]["all"]["rmse"] > 10.0
    for part in PARTS:
        assert registered[part]["all"]["rmse"] == pytest.approx(same[part]["all"]["rmse"], abs=0.03)
    assert registered["registration"]["change"]["anchor_norm_mm"] == pytest.approx(np.hypot(np.hypot(60, 40), 25),
                                                                                    abs=1.5)
    assert registered["baseline"]["metrics"]["all"]["rmse"] > registered["metrics"]["all"]["rmse"]


def test_a_model_file_without_the_new_fields_still_validates(real_phys, real_position):
    doc = {k: v for k, v in real_phys.document.items() if k not in ("region", "baseline", "export_geometry")}
    old = CalibratedModel(doc)
    report = validate(old, real_position.subset(np.arange(800, 982)))
    assert report["repeats"] is None and "holds no training joints" in report["warnings"][0]
    assert report["baseline"]["metrics"]["all"]["rmse"] > report["metrics"]["all"]["rmse"]

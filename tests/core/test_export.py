"""URDF and DH-table exports: an independent URDF forward kinematics finds the calibrated flange."""
import csv
import io
import json
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from calib_core.calibrate import run_calibration
from calib_core.use.export import export, export_summary
from calib_core.use.export_geometry import fit_to_predictions
from calib_core.models.kinematics import forward
from calib_core.models.measurement import build_model
from calib_core.use.model_file import CalibratedModel, geometric_document, model_document
from calib_core.models.robots import list_robots, load_robot, parse_robot
from calib_core.simulate.presets import PRESETS
from calib_core.simulate.session import simulate
from tests.conftest import LASERTRACKER
from tests.core.urdf_reference import urdf_points


def perturbed(key: str, seed: int = 0) -> CalibratedModel:
    """A geometric model file of a shipped robot with kinematics and tool off the data sheet."""
    robot = load_robot(key)
    rng = np.random.default_rng(seed)
    q = rng.uniform(-1, 1, size=(10, robot.n_joints))
    model = build_model(robot, "position", q, np.zeros((10, 3)), tool=(3.0, -2.0, 110.0))
    values = model.values.copy()
    units = np.array(model.params.units)
    values += np.where(units == "mm", rng.normal(0, 1.0, len(values)), rng.normal(0, np.radians(0.3), len(values)))
    return CalibratedModel(geometric_document(model.with_values(values)))


def poses(model, n=1000, seed=1):
    lo, hi = model.robot.joint_limits.T
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, model.robot.n_joints))


@pytest.mark.parametrize("key", list_robots())
def test_urdf_flange_and_tool_equal_the_geometric_prediction(key):
    model = perturbed(key)
    q = poses(model)
    text = export(model, "urdf")
    flange = model.flange_frames(q)[:, :3, 3]
    assert np.abs(urdf_points(text, "armcal_flange", q) - flange).max() < 1e-6
    assert np.abs(urdf_points(text, "armcal_tool", q) - model.tool_positions_geometric(q)).max() < 1e-6


def test_urdf_from_a_users_template_keeps_its_links(lasertracker_dir):
    template = (LASERTRACKER / "irb120.urdf").read_text()
    model = perturbed("irb120", seed=3)
    q = poses(model, n=300)
    text = export(model, "urdf", template)
    assert np.abs(urdf_points(text, "armcal_flange", q) - model.flange_frames(q)[:, :3, 3]).max() < 1e-6
    assert np.abs(urdf_points(text, "armcal_tool", q) - model.tool_positions_geometric(q)).max() < 1e-6
    names = {link.get("name") for link in ET.fromstring(text).findall("link")}
    assert {"base_link", "link_1", "link_6", "tool0", "base"} <= names
    inertials = ET.fromstring(text).findall("link/inertial")
    assert len(inertials) == len(ET.fromstring(template).findall("link/inertial"))
    # a template that is not this robot is refused, naming the joint
    wrong = template.replace('<origin rpy="0 0 0" xyz="0 0 0.29"/>', '<origin rpy="0 0 0" xyz="0 0 0.31"/>')
    with pytest.raises(ValueError, match="joint_2.*does not match"):
        export(model, "urdf", wrong)


def test_dh_table_rebuilds_the_same_robot():
    for key in ("irb120", "irb120_mdh"):
        model = perturbed(key, seed=5)
        text = export(model, "dh-csv")
        rows = list(csv.DictReader(io.StringIO("".join(l for l in text.splitlines(True) if not l.startswith("#")))))
        spec = model.robot.to_dict()
        for j, row in enumerate(rows):
            for f, col in (("a", "a_mm"), ("d", "d_mm"), ("theta", "theta_offset_deg"), ("alpha", "alpha_deg"),
                           ("beta", "beta_deg")):
                if row[col]:
                    spec["joints"][j][f] = float(row[col])
        rebuilt = parse_robot(spec)
        np.testing.assert_allclose(rebuilt.parameter_vector, model.kinematics, atol=1e-12)


@pytest.fixture(scope="module")
def network_model():
    data, truth = simulate(replace(PRESETS["laser-tracker"], n_poses=60), seed=7)
    run = run_calibration(data, truth.robot, truth.run_spec.with_method("ann", {"n_networks": 1, "max_iter": 60}))
    return CalibratedModel(model_document(run)), run


def test_a_non_geometric_method_exports_the_chosen_geometry_and_says_so(network_model):
    model, run = network_model
    stored = model.document["export_geometry"]
    source, scores = stored["source"], stored["candidates"]
    assert source in ("fitted", "lm")
    assert scores[source]["train"]["rmse"] <= min(c["train"]["rmse"] for c in scores.values())   # chosen on training rows
    full = run.metrics["after"]["test"]["rmse"]
    for fmt in ("urdf", "dh-csv"):
        text = export(model, fmt)
        assert "Left out: ann residual network" in text
        assert f"this geometry {scores[source]['test']['rmse']:.4f} mm" in text
        assert f"the whole ann model {full:.4f} mm" in text and f"lm's geometry {scores['lm']['test']['rmse']:.4f} mm" in text
    assert f"# geometry: {source}" in export(model, "dh-csv")
    # the URDF's tool point is the export geometry's, not the method's geometric part (ann's is nominal)
    q = poses(model, n=50)
    g = model.export_geometry
    want = forward(g.chain, g.values[:g.n_kin], q, g.values[g.n_kin:g.n_kin + 3])
    urdf = urdf_points(export(model, "urdf"), "armcal_tool", q)
    assert np.abs(urdf - want).max() < 1e-6
    assert np.abs(urdf - model.tool_positions_geometric(q)).max() > 0.1
    doc = json.loads(export(model, "json"))
    assert doc["predictor"]["type"] == "residual_network" and "Left out" in doc["geometric_export_note"]
    assert "Left out" not in export(perturbed("irb120"), "urdf")
    with pytest.raises(ValueError, match="format: expected one of urdf, dh-csv, json"):
        export(model, "step")


def test_a_file_written_before_the_export_geometry_exports_as_then(network_model):
    model, run = network_model
    old = CalibratedModel({k: v for k, v in model.document.items() if k not in ("export_geometry", "region", "baseline")})
    geo = model.metrics["geometric"]["test"]["rmse"]
    text = export(old, "urdf")
    assert "This export holds the calibrated geometry only. Left out: ann residual network" in text
    assert f"geometric part alone: {geo:.4f} mm" in text
    q = poses(model, n=50)
    assert np.abs(urdf_points(text, "armcal_tool", q) - old.tool_positions_geometric(q)).max() < 1e-6
    assert export_summary(old)["source"] == "geometric part"


def test_physical_export_note_names_compliance_and_harmonics():
    data, truth = simulate(replace(PRESETS["paper"], n_poses=60), seed=7)
    run = run_calibration(data, truth.robot, truth.run_spec.with_method("phys"))
    model = CalibratedModel(model_document(run))
    for fmt in ("urdf", "dh-csv"):
        text = export(model, fmt)
        assert "Left out: phys gravity compliance" in text
        assert "joint compliance under gravity (joints 2, 3) and joint-angle harmonics (orders 1, 2" in text
        assert "no URDF joint origin or DH row can hold them" in text
    assert "Left out" not in export(perturbed("irb120"), "dh-csv")


def test_the_fitted_geometry_recovers_a_geometric_truth():
    """Fitted to a geometric model's own predictions, the geometry is that model (1e-6 mm over the region)."""
    data, truth = simulate(replace(PRESETS["laser-tracker"], n_poses=80), seed=3, nongeometric=False)
    run = run_calibration(data, truth.robot, truth.run_spec)
    start = run.prepared.model                       # nominal kinematics: the fit has mm to travel
    target = start.with_values(run.calibrator.result_.values)
    values = fit_to_predictions(start, lambda q: target.predict(None, q), run.prepared.train.joints, n_dense=500)
    q = np.random.default_rng(2).uniform(run.prepared.train.joints.min(0), run.prepared.train.joints.max(0), (300, 6))
    assert np.abs(start.predict_full(values, q) - target.predict(None, q)).max() < 1e-6
    assert np.abs(start.predict(None, q) - target.predict(None, q)).max() > 0.5


def test_an_ensembles_note_names_each_kind_of_left_out_block_once_with_its_count():
    """em's members carry the same kind of block (here phys's joint errors in phys and phys+rbf):
    the note lists it once with the count, the summary's list keeps every block."""
    model = CalibratedModel.load(Path(__file__).parent / "fixtures" / "model_files_2026-12-18" / "em-cable.json")
    summary = export_summary(model)
    phys = next(b for b in model.non_geometric if b["type"] == "joint_errors")
    text = f"{phys['name']} ({phys['type']}): {phys['corrects']}"
    assert summary["left_out"].count(text) == 2
    assert summary["note"].count(phys["name"]) == 1 and f"{text} (2 such blocks)" in summary["note"]
    assert "rbf RBF network (rbf_network)" in summary["note"] and "rbf_network): an RBF network of the joint angles " \
        "adds a correction to each measurement (" not in summary["note"]

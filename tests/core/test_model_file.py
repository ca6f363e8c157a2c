"""The calibrated model file: every method's prediction travels through portable JSON."""
import json
from dataclasses import replace

import numpy as np
import pytest

from calib_core.methods import algorithm_keys
from calib_core.calibrate import run_calibration
from calib_core.models.kinematics import forward
from calib_core.use.model_file import CalibratedModel, ModelFileError, model_document, save_model
from calib_core.simulate.presets import PRESETS
from calib_core.simulate.session import simulate
from tests.core.test_contract import FAST


@pytest.fixture(scope="module", params=["cable", "position"])
def session(request):
    preset = "paper" if request.param == "cable" else "laser-tracker"
    return simulate(replace(PRESETS[preset], n_poses=60), seed=7)


@pytest.mark.parametrize("key", algorithm_keys())
def test_every_method_round_trips_through_json(key, session):
    data, truth = session
    run = run_calibration(data, truth.robot, truth.run_spec.with_method(key, FAST.get(key, {})))
    text = json.dumps(model_document(run))          # plain JSON: no pickle, no numpy
    model = CalibratedModel(json.loads(text))
    q = np.random.default_rng(1).uniform(-1.0, 1.0, size=(50, 6))
    np.testing.assert_allclose(model.predict(q), run.calibrator.predict(q), atol=1e-9, rtol=0)
    np.testing.assert_allclose(model.predict_geometric(q),
                               run.prepared.model.with_values(run.calibrator.result_.values).predict(None, q),
                               atol=1e-9, rtol=0)
    assert model.is_geometric == (run.calibrator.kind == "geometric")
    assert bool(model.non_geometric) != model.is_geometric
    if data.measurement == "position":
        # base-frame points map back to exactly what the tracker would read
        M, t = model.base2tracker()
        np.testing.assert_allclose(model.tool_positions(q) @ M.T + t, model.predict(q), atol=1e-9)
        assert model.tool_prediction == "full"
    doc = json.loads(text)
    assert doc["metrics"]["after"]["test"]["rmse"] == pytest.approx(run.metrics["after"]["test"]["rmse"])


def test_geometric_tool_points_are_the_forward_kinematics(session, tmp_path):
    data, truth = session
    run = run_calibration(data, truth.robot, truth.run_spec)
    save_model(run, tmp_path / "m.json")
    model = CalibratedModel.load(tmp_path / "m.json")
    q = data.joints[:30]
    T = model.flange_frames(q)
    expected = T[:, :3, 3] + np.einsum("nij,j->ni", T[:, :3, :3], model.tool)
    np.testing.assert_allclose(model.tool_positions(q), expected, atol=1e-9)
    if data.measurement == "cable":
        anchor, offset = np.array(model.document["setup"]["anchor"]), model.document["setup"]["cable_offset"]
        np.testing.assert_allclose(np.linalg.norm(expected - anchor, axis=1) + offset, model.predict(q)[:, 0],
                                   atol=1e-9)


def test_bad_files_are_named(session, tmp_path):
    data, truth = session
    doc = model_document(run_calibration(data, truth.robot, truth.run_spec))
    with pytest.raises(ModelFileError, match="format"):
        CalibratedModel({**doc, "format": "pickle"})
    with pytest.raises(ModelFileError, match="version"):
        CalibratedModel({**doc, "version": 99})
    with pytest.raises(ModelFileError, match="predictor.type: unknown block type 'compliance'"):
        CalibratedModel({**doc, "predictor": {"type": "compliance"}})
    with pytest.raises(ModelFileError, match="geometry: missing field 'values'"):
        CalibratedModel({**doc, "geometry": {}})
    bad = json.loads(json.dumps(doc))
    bad["geometry"]["values"][0] = "x"
    with pytest.raises(ModelFileError, match="values"):
        CalibratedModel(bad)
    (tmp_path / "x.json").write_text("{not json")
    with pytest.raises(ModelFileError, match="not JSON"):
        CalibratedModel.load(tmp_path / "x.json")


def test_the_file_keeps_region_baseline_and_export_geometry_within_version_1(session):
    data, truth = session
    run = run_calibration(data, truth.robot, truth.run_spec.with_method("ann", FAST.get("ann", {})))
    doc = json.loads(json.dumps(model_document(run)))
    assert doc["version"] == 1
    model = CalibratedModel(doc)
    np.testing.assert_allclose(model.region["training_joints"], run.prepared.train.joints)
    np.testing.assert_allclose(model.region["joint_min"], run.prepared.train.joints.min(axis=0))
    np.testing.assert_allclose(model.nominal_model().values, run.prepared.model.values)   # the run's "before"
    assert doc["export_geometry"]["source"] in ("fitted", "lm")
    np.testing.assert_allclose(model.export_geometry.values, doc["export_geometry"]["values"])
    lm = run_calibration(data, truth.robot, truth.run_spec)
    assert doc["export_geometry"]["candidates"]["lm"]["train"]["rmse"] == \
        pytest.approx(lm.metrics["after"]["train"]["rmse"], abs=1e-3)      # lm's geometry, frame re-registered
    assert json.loads(json.dumps(model_document(lm)))["export_geometry"] == {"source": "method"}
    # an older file (no such fields) still loads: export and nominal fall back to the stored geometry
    old = CalibratedModel({k: v for k, v in doc.items() if k not in ("region", "baseline", "export_geometry")})
    assert old.region is None and old.export_geometry is old.geometry
    # and a wrong field is named
    bad = json.loads(json.dumps(doc))
    bad["region"]["joint_max"] = [0.0]
    with pytest.raises(ModelFileError, match=r"region.joint_max: expected shape \(6,\)"):
        CalibratedModel(bad)
    bad = json.loads(json.dumps(doc))
    del bad["export_geometry"]["values"]
    with pytest.raises(ModelFileError, match="export_geometry: missing field 'values'"):
        CalibratedModel(bad)


def test_a_new_block_type_registers_without_touching_the_reader(session):
    """The physical method's hook: a calibrator with ``model_block`` and a registered block class."""
    from calib_core.use.model_file import KinematicBlock, encode, load_block, register_block
    data, truth = session
    run = run_calibration(data, truth.robot, truth.run_spec)

    @register_block("test_offset")
    class Offset:
        def __init__(self, base, shift, name):
            self.base, self.shift, self.name = base, shift, name

        @classmethod
        def from_dict(cls, d, ctx, where):
            return cls(load_block(d["base"], ctx, where + ".base"), float(d["shift"]), d["name"])

        def predict(self, joints):
            return self.base.predict(joints) + self.shift

        def blocks(self):
            return [self] + self.base.blocks()

    class Shifted:
        key, kind = "shifted", "hybrid"

        def model_block(self, enc):
            return {"type": "test_offset", "name": "offset", "shift": 0.5, "base": enc(run.calibrator)}

    doc = model_document(run)
    doc["predictor"] = encode(Shifted())
    model = CalibratedModel(json.loads(json.dumps(doc)))
    q = data.joints[:5]
    np.testing.assert_allclose(model.predict(q), run.calibrator.predict(q) + 0.5)
    assert [b["type"] for b in model.non_geometric] == ["test_offset"]
    assert isinstance(model.predictor.base, KinematicBlock)


@pytest.fixture(scope="module")
def phys_run(session):
    data, truth = session
    return run_calibration(data, truth.robot, truth.run_spec.with_method("phys"))


def test_physical_terms_are_a_named_parameter_list_and_move_the_tool_points(phys_run):
    run = phys_run
    cal = run.calibrator
    doc = json.loads(json.dumps(model_document(run)))
    block = doc["predictor"]
    assert block["type"] == "joint_errors"
    assert [set(t) for t in block["terms"]] == [{"name", "joint", "function", "unit", "value", "std"}] * len(cal.terms_)
    assert [t["name"] for t in block["terms"]] == [t.name for t in cal.terms_]
    model = CalibratedModel(doc)
    q = np.random.default_rng(2).uniform(-1.0, 1.0, size=(40, 6))
    # the tool points are the calibrated FK at the corrected joints q + dq(q), cable or tracker
    T_flange = run.prepared.model.with_values(cal.result_.values)
    expected = forward(T_flange.chain, model.kinematics, q + cal.joint_errors(q), model.tool)
    assert model.tool_prediction == "full"
    np.testing.assert_allclose(model.tool_positions(q), expected, atol=1e-9)
    assert np.abs(model.tool_positions(q) - model.tool_positions_geometric(q)).max() > 1e-3
    (ng,) = model.non_geometric
    assert "joint compliance under gravity (joints 2, 3)" in ng["corrects"] and "harmonics" in ng["corrects"]


def test_bad_physical_terms_are_named(phys_run):
    doc = json.loads(json.dumps(model_document(phys_run)))
    for field, value, message in [("function", "tan(q2)", r"predictor.terms\[0\].function: expected cos or sin"),
                                  ("function", "cos(q9)", r"predictor.terms\[0\].function: 'cos\(q9\)' names a joint"),
                                  ("joint", 7, r"predictor.terms\[0\].joint: expected a joint number 1-6"),
                                  ("unit", "mm", r"predictor.terms\[0\].unit: expected 'deg' or 'rad'"),
                                  ("value", None, r"predictor.terms\[0\].value: must be finite")]:
        bad = json.loads(json.dumps(doc))
        bad["predictor"]["terms"][0][field] = value
        with pytest.raises(ModelFileError, match=message):
            CalibratedModel(bad)
    # a term in rad reads as the same term in deg
    same = json.loads(json.dumps(doc))
    term = same["predictor"]["terms"][0]
    term.update(unit="rad", value=np.radians(term["value"]))
    q = np.random.default_rng(3).uniform(-1, 1, (10, 6))
    np.testing.assert_allclose(CalibratedModel(same).predict(q), CalibratedModel(doc).predict(q), atol=1e-9)


@pytest.mark.parametrize("options", [
    {"members": ("lm", "phys3+svm", "phys3+bp", "ekf+bp"), "cv_folds": 3,
     "member_options": {"svm": {"n_networks": 1, "max_iter": 60}, "bp": {"max_iter": 40}}},
    {"combine": "select", "members": ("lm", "phys"), "cv_folds": 3},
    {"combine": "adaboost", "methods": ("lm", "phys", "ekf"), "validation_fraction": 0.0},
    {"combine": "adaboost", "methods": ("lm", "phys", "ekf"), "member_compensator": None},
], ids=["stack-networks", "select", "adaboost-all-rounds", "adaboost-early-stop"])
def test_every_ensemble_variant_round_trips(options, session):
    data, truth = session
    run = run_calibration(data, truth.robot, truth.run_spec.with_method("em", options))
    cal = run.calibrator
    doc = json.loads(json.dumps(model_document(run)))
    model = CalibratedModel(doc)
    q = np.random.default_rng(1).uniform(-1.0, 1.0, size=(50, 6))
    np.testing.assert_allclose(model.predict(q), cal.predict(q), atol=1e-9, rtol=0)
    block = doc["predictor"]
    if cal.combine == "adaboost":
        assert block["type"] == "weighted_median" and len(block["members"]) == cal.n_rounds_
        # the default inner validation stops early on these sessions: the file keeps only those rounds
        assert (cal.n_rounds_ < 3) == (options.get("validation_fraction") != 0.0)
    else:
        assert block["type"] == "stack"
        weights = {m["name"]: m["weight"] for m in block["members"]}
        assert weights == {n: a for n, a in zip(cal.round_methods_, cal.weights_) if a > 0}
        assert sorted(list(weights) + block["left_out"]) == sorted(cal.round_methods_)
        if cal.combine == "select":
            assert len(weights) == 1 and "chosen by cross-validation" in model.non_geometric[0]["corrects"]

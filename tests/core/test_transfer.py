"""Another tool point: what transfers predicts it from its offset alone (simulated truth)."""
import numpy as np
import pytest

from calib_core.analysis import metrics
from calib_core.methods import algorithm_keys, calibrator_class, make_calibrator
from calib_core.calibrate import prepare
from calib_core.methods.physical import joint_error_basis, joint_error_terms
from calib_core.io.dataset import Dataset
from calib_core.models.robots import load_robot
from calib_core.use.transfer import fit_tool

TOOL_A, TOOL_B = np.array([0.0, 0.0, 118.0]), np.array([150.0, -3.0, 121.0])


@pytest.fixture(scope="module")
def two_tools():
    """A tracker session of tool A; the same poses seen at tool B. The truth: geometric errors of
    joints 1-4 (the wrist's are what one reflector on the flange axis cannot tell apart) and
    gravity-compliance joint errors, no noise."""
    rng = np.random.default_rng(5)
    robot = load_robot("irb120")
    q = rng.uniform(np.radians(-60), np.radians(60), (200, 6))
    q[:, 1] = rng.uniform(np.radians(-40), np.radians(40), 200)
    split = np.where(np.arange(200) < 150, "train", "test").astype(object)
    start = prepare(Dataset(q, np.zeros((200, 3)) + [800.0, 0, 500], "position", split), robot).model
    truth = start.values.copy()
    kin = start.params.group_mask("kinematic") & (np.arange(len(truth)) < 16)
    truth[kin] += rng.normal(0, 1, kin.sum()) * start.params.scale[kin] * 0.5
    terms = joint_error_terms(6)
    c = np.zeros(len(terms))
    c[[0, 3, 4]] = np.radians([0.05, -0.04, 0.03])            # compliance terms of joints 2 and 3
    dq = joint_error_basis(terms, q) @ c
    model = start.with_values(truth)
    seen = {name: model.with_tool(t).predict(None, q + dq) for name, t in (("A", TOOL_A), ("B", TOOL_B))}
    p = prepare(Dataset(q, seen["A"], "position", split), robot)
    return p, seen["B"][:150], seen["B"][150:]


def _transfer_rmse(predict_for_tool, p, train_b, test_b):
    """Tool B's offset fitted on 10 training poses, then its test RMSE (mm)."""
    tool, _ = fit_tool(predict_for_tool, p.train.joints[:10], train_b[:10], (140, 0, 110))
    return metrics.rmse(test_b, predict_for_tool(p.test.joints, tool))


def test_fit_tool_recovers_a_known_offset(two_tools):
    p, _, _ = two_tools
    model = p.model
    q = p.train.joints[:6]
    y = model.with_tool(TOOL_B).predict(None, q)
    tool, residual = fit_tool(lambda joints, t: model.with_tool(t).predict(None, joints), q, y, (100, 10, 100))
    np.testing.assert_allclose(tool, TOOL_B, atol=1e-6)
    assert residual < 1e-6
    with pytest.raises(ValueError, match="at least 3 readings"):
        fit_tool(lambda joints, t: np.zeros((len(joints), 1)), q[:2], np.zeros((2, 1)), (0, 0, 0))


def test_joint_space_corrections_carry_to_another_tool(two_tools):
    """phys identifies the joint errors with tool A and predicts tool B from its offset alone, to
    0.01 mm; lm, whose geometry absorbed them at tool A, does worse; both, and rbf's correction
    carried as a joint change, beat the nominal robot."""
    p, train_b, test_b = two_tools
    out = {"before": _transfer_rmse(lambda q, t: p.model.with_tool(t).predict(None, q), p, train_b, test_b)}
    for key, options in (("lm", {}), ("phys", {"prior_sd": None}), ("rbf", {})):
        cal = make_calibrator(key, **options).fit(p.train, p.model)
        out[key] = _transfer_rmse(cal.predict_for_tool, p, train_b, test_b)
    assert out["phys"] < 0.01 < out["lm"] < out["before"], out
    assert out["rbf"] < out["before"], out


@pytest.mark.parametrize("key", algorithm_keys())
def test_the_own_tool_gives_the_own_prediction(two_tools, key):
    """predict_for_tool at the calibrated tool point is predict (a network's correction carried
    through joint space and back is itself), and every method says what transfers."""
    p, _, _ = two_tools
    light = {"svm": {"n_networks": 1, "max_iter": 30}, "ann": {"n_networks": 1, "max_iter": 30},
             "sga": {"ga__generations": 30, "svm__n_networks": 1, "svm__max_iter": 30},
             "em": {"members": ["lm", "phys+rbf", "phys+bp", "svm"], "cv_folds": 2,
                    "member_options": {"svm": {"n_networks": 1, "max_iter": 30}}},
             "pf": {"n_particles": 200, "n_passes": 2}, "epf": {"n_particles": 200, "n_passes": 2},
             "ga": {"generations": 30}, "lmga": {"ga__generations": 30}, "bp": {"max_iter": 30}}
    cal = make_calibrator(key, **light.get(key, {})).fit(p.train, p.model)
    tool = cal.model_.values[cal.model_.n_kin:cal.model_.n_kin + 3]
    q = p.test.joints
    np.testing.assert_allclose(cal.predict_for_tool(q, tool), cal.predict(q), rtol=0, atol=1e-5)
    cls = calibrator_class(key)
    assert cls.transfer in ("full", "partial") and cls.transfer_note


@pytest.mark.parametrize("key", ["lm", "phys", "rbf", "bp", "ann", "em"])
def test_the_model_file_predicts_another_tool_as_the_method_does(key):
    from dataclasses import replace
    from calib_core.calibrate import run_calibration
    from calib_core.use.model_file import CalibratedModel, model_document
    from calib_core.simulate.presets import PRESETS
    from calib_core.simulate.session import simulate
    data, truth = simulate(replace(PRESETS["laser-tracker"], n_poses=100), seed=2)
    options = {"ann": {"n_networks": 1, "max_iter": 40},
               "em": {"members": ["lm", "phys", "phys+rbf", "phys+bp", "svm"], "cv_folds": 2,
                      "member_options": {"svm": {"n_networks": 1, "max_iter": 30}}}}.get(key)
    run = run_calibration(data, truth.robot, truth.run_spec.with_method(key, options))
    model = CalibratedModel(model_document(run))
    q = np.concatenate([data.joints[:10], data.joints[:3] + np.radians([25, 0, 0, 0, 0, 0])])
    M, t = model.base2tracker()
    np.testing.assert_allclose(model.tool_positions(q, TOOL_B), (run.calibrator.predict_for_tool(q, TOOL_B) - t) @ M,
                               rtol=0, atol=1e-6)
    assert all(entry["transfer"] for entry in model.transfer)

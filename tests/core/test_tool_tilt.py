"""The tool's tilt under its weight (``phys``'s ``tool_tilt``): derivatives, recovery of a known
tilt from three simulated reflectors, the option's rule, the model file and another tool point."""
import json

import numpy as np
import pytest

from calib_core.calibrate import run_calibration
from calib_core.cli.main import format_report
from calib_core.io.dataset import Dataset
from calib_core.methods import make_calibrator
from calib_core.methods.blocks import ModelFileError
from calib_core.methods.physical import JointErrorBlock
from calib_core.models.kinematics import forward_tools
from calib_core.models.tool_tilt import GRAVITY, TILT_NAMES, tilt_jacobian, tilt_shift
from calib_core.runspec import RunSpec
from calib_core.use.model_file import CalibratedModel, model_document
from tests.core.test_use_targets import truth_session

# A tilt of up to 0.18 deg per g (in rad): the size phys finds on the real three-SMR tool.
TRUE_TILT = np.radians([[0.02, -0.10, -0.05], [0.18, 0.16, -0.18], [-0.02, 0.01, 0.05]])
NOISE = 0.01     # mm, truth_session's reading noise


@pytest.fixture(scope="module")
def tilted():
    """Three reflectors (truth_session) whose readings carry TRUE_TILT, and the true model."""
    data, truth = truth_session("position", n=120, seed=5)
    y = data.measurements + tilt_shift(truth, truth.values, data.joints, TRUE_TILT)
    return Dataset(data.joints, y, "position", targets=data.targets), truth


def _fit(data, truth, **options):
    spec = RunSpec().with_method("phys", {"harmonics": [], "compliance": False, **options})
    return run_calibration(data, truth.robot, spec)


def test_the_tilt_derivatives_match_finite_differences(tilted):
    data, truth = tilted
    rng = np.random.default_rng(0)
    values = truth.values + rng.normal(0.0, 1e-3, len(truth.values))
    q, A, h = data.joints[:15], TRUE_TILT * 3.0, 1e-6
    shift, J, J_A = tilt_jacobian(truth, values, q, A)
    np.testing.assert_allclose(shift, tilt_shift(truth, values, q, A), atol=1e-12)
    step = np.eye(len(values)) * h
    numeric = np.stack([(tilt_shift(truth, values + s, q, A) - tilt_shift(truth, values - s, q, A)) / (2 * h)
                        for s in step], axis=-1)
    np.testing.assert_allclose(J, numeric, atol=1e-6 * max(1.0, np.abs(numeric).max()))
    numeric_A = np.stack([(tilt_shift(truth, values, q, A + s.reshape(3, 3)) -
                           tilt_shift(truth, values, q, A - s.reshape(3, 3))) / (2 * h) for s in np.eye(9) * h], axis=-1)
    np.testing.assert_allclose(J_A, numeric_A, atol=1e-6 * np.abs(numeric_A).max())
    assert np.abs(J[:, :, :truth.n_kin]).max() > 1e-6          # the kinematics turn the tilt too


def test_a_known_tilt_is_recovered_from_three_reflectors_and_a_fit_without_it_is_worse(tilted):
    data, truth = tilted
    run = _fit(data, truth)
    cal = run.calibrator
    table = cal.result_.extra["tool_tilt"]
    assert table["names"] == list(TILT_NAMES) and table["unit"] == "deg"
    value, sd = np.radians(table["values"]), np.radians(table["std"])
    z = (value - TRUE_TILT.ravel())[sd > 0] / sd[sd > 0]
    assert (sd > 0).sum() >= 8 and np.all(np.abs(z) < 4.0), z
    after = np.sqrt(np.mean(run.target_errors["after"]["test"] ** 2))
    without = _fit(data, truth, tool_tilt=False)
    assert after < 3 * NOISE < np.sqrt(np.mean(without.target_errors["after"]["test"] ** 2))
    assert "9 tool-tilt terms" in cal.result_.message
    assert cal.predict(data.joints[:0]).shape == (0, 9)        # no rows (a run without test rows)
    text = format_report(run.to_dict())
    row = next(line for line in text.splitlines() if line.startswith("  about flange y:"))
    assert f"{table['values'][5]:+.4f} ({table['std'][5]:.4f})" in row      # A[1, 2]: about y per g_z


def test_the_option_decides_by_the_targets_and_refuses_data_without_points(tilted):
    data, truth = tilted
    one = data.target("A")
    assert "tool_tilt" not in _fit(one, truth).calibrator.result_.extra            # auto: one target, off
    assert "tool_tilt" in _fit(one, truth, tool_tilt=True).calibrator.result_.extra
    assert "tool_tilt" not in _fit(data, truth, tool_tilt=False).calibrator.result_.extra
    pose, pose_truth = truth_session("pose", n=30)
    with pytest.raises(ValueError, match="phys: tool_tilt: needs position measurements"):
        _fit(pose, pose_truth, tool_tilt=True)
    with pytest.raises(ValueError, match="tool_tilt"):
        make_calibrator("phys", tool_tilt="yes").fit(data, truth)


def test_the_model_file_keeps_the_tilt_and_another_tool_point_moves_with_it(tilted):
    data, truth = tilted
    run = _fit(data, truth)
    model = CalibratedModel(json.loads(json.dumps(model_document(run))))
    q = np.random.default_rng(4).uniform(-1.0, 1.0, size=(30, 6))
    np.testing.assert_allclose(model.predict(q), run.calibrator.predict(q), atol=1e-9, rtol=0)
    tool = np.array([40.0, -20.0, 150.0])
    block = run.calibrator.predictor()
    geometry = block.model
    R, points = forward_tools(geometry.chain, geometry.values[:geometry.n_kin], q, tool[None])
    w = np.einsum("ij,nkj,k->ni", block.tilt, R, GRAVITY)
    expected = points[:, 0] + np.einsum("nij,nj->ni", R, np.cross(w, tool))
    np.testing.assert_allclose(model.tool_positions(q, tool=tool), expected, atol=1e-9)
    np.testing.assert_allclose(model.predictor.tilt_std, block.tilt_std, atol=1e-15)
    raw = json.dumps(model_document(run))
    assert raw.count('"tool_tilt": {') == 1 and "tilt_y_gz" in raw       # the block's table (and the option)
    with pytest.raises(ModelFileError, match=r"tool_tilt\.names"):
        CalibratedModel(json.loads(raw.replace('"tilt_y_gz"', '"tilt_q_gz"')))


def test_a_block_without_a_tilt_adds_nothing(tilted):
    data, truth = tilted
    block = JointErrorBlock(truth, [], np.zeros(0), None)
    np.testing.assert_array_equal(block.tilt_offset(data.joints), np.zeros((len(data), truth.dim)))
    np.testing.assert_allclose(block.predict(data.joints), truth.predict(None, data.joints), atol=1e-12)


def test_em_carries_the_tilt_of_phys_into_the_network_on_its_joints(tilted):
    """phys+bp's network is fitted to what phys's joints and tilt leave, and its prediction adds the
    tilt back: it stays as close to the readings as phys (a lost tilt costs ~0.5 mm here)."""
    data, truth = tilted
    spec = RunSpec().with_method("em", {"members": ["phys", "phys+bp"], "cv_folds": 3,
                                        "phys__harmonics": [], "phys__compliance": False,
                                        "phys+bp__max_iter": 30})
    run = run_calibration(data, truth.robot, spec)
    fitted = run.calibrator.fitted_
    test = run.prepared.test
    errors = {name: np.sqrt(np.mean((fitted[name].predict(test.joints) - test.measurements) ** 2))
              for name in ("phys", "phys+bp")}
    assert errors["phys"] < 3 * NOISE and errors["phys+bp"] < 2 * errors["phys"], errors

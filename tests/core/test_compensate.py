"""Compensation on simulated truth: the compensated joints bring the true error to the model's level."""
from dataclasses import replace

import numpy as np
import pytest

from calib_core.calibrate import run_calibration
from calib_core.use.compensate import compensate, nominal_errors, nominal_solutions, predict_table, read_table
from calib_core.io.dataset import Dataset
from calib_core.io.errors import DatasetError
from calib_core.models.kinematics import forward
from calib_core.use.model_file import CalibratedModel, model_document
from calib_core.simulate.presets import PRESETS, NonGeometric
from calib_core.simulate.session import joint_errors, simulate
from calib_core.runspec import RunSpec, Setup, Split

SIZES = replace(NonGeometric(), backlash=0.0)   # a function of q alone, so it can be re-evaluated


def true_dq(q):
    """The simulated robot's joint deviations: compliance and harmonics with fixed phases."""
    return joint_errors(q, SIZES, np.random.default_rng(5))


@pytest.fixture(scope="module")
def world():
    """A tracker session of a robot with geometric and non-geometric errors, and fresh target poses."""
    _, truth = simulate(replace(PRESETS["laser-tracker"], n_poses=300), seed=3, nongeometric=False)
    rng = np.random.default_rng(11)
    lo, hi = truth.robot.joint_limits.T * 0.8
    q = rng.uniform(lo, hi, size=(300, 6))
    y = truth.predict(q + true_dq(q)) + rng.normal(0, 0.02, size=(300, 3))
    data = Dataset(joints=q, measurements=y, measurement="position")
    q_new = rng.uniform(lo * 0.9, hi * 0.9, size=(80, 6))
    return truth, data, q_new


@pytest.mark.parametrize("key", ["lm", "ann"])
def test_compensated_joints_reach_targets_on_the_true_robot(world, key):
    truth, data, q_nominal = world
    run = run_calibration(data, truth.robot, RunSpec(Setup(tool=(0, 0, 118)), Split(seed=0)).with_method(key))
    model = CalibratedModel(model_document(run))
    # what the programmer wants: the nominal model's tool points of nominal joint solutions,
    # in the calibrated base frame; physically, the tracker point the calibrated frame names
    targets = forward(model.geometry.chain, truth.robot.parameter_vector, q_nominal, model.tool)
    M, t = model.base2tracker()
    wanted = targets @ M.T + t

    def true_error(q):
        return np.linalg.norm(truth.predict(q + true_dq(q)) - wanted, axis=1)

    comp = compensate(model, targets, q_nominal)
    assert comp.error.max() < 1e-6 and not comp.at_limit.any()
    before, after = true_error(q_nominal), true_error(comp.joints)
    # the model's residual level on fresh poses (the same physics, measured noise-free)
    level = np.sqrt(np.mean(np.sum((truth.predict(q_nominal + true_dq(q_nominal))
                                    - model.predict(q_nominal)) ** 2, axis=1)))
    rms = lambda e: float(np.sqrt(np.mean(e ** 2)))
    assert rms(before) > 1.0                        # uncompensated: the nominal model's mm errors
    assert rms(after) < 1.3 * level + 0.01          # compensated: the calibrated model's residual
    print(f"{key}: true RMS error {rms(before):.3f} mm commanded nominal, {rms(after):.3f} mm compensated, "
          f"model residual {level:.3f} mm")
    assert rms(after) < 0.5 * rms(before)
    assert np.median(np.degrees(np.abs(comp.joints - q_nominal))) < 0.5   # small changes from nominal


def test_joint_limits_are_kept_and_reported(world):
    truth, data, _ = world
    model = CalibratedModel(model_document(run_calibration(data, truth.robot, RunSpec(Setup(tool=(0, 0, 118))))))
    lo, hi = model.robot.joint_limits.T
    q = np.zeros((2, 6))
    q[:, 1] = hi[1]                                 # joint 2 on its upper limit
    target = model.tool_positions(q) + np.array([[0, 0, 0], [0, 0, -800.0]])   # second: unreachable
    comp = compensate(model, target, q)
    assert np.all(comp.joints >= lo - 1e-12) and np.all(comp.joints <= hi + 1e-12)
    assert comp.error[0] < 1e-6 and comp.error[1] > 1.0
    with pytest.raises(ValueError, match="row 1, column q2: nominal solution"):
        compensate(model, target, q + np.array([0, 1.0, 0, 0, 0, 0]))


def test_tables_read_and_name_bad_cells(world):
    truth, data, _ = world
    model = CalibratedModel(model_document(run_calibration(data, truth.robot, RunSpec(Setup(tool=(0, 0, 118))))))
    q, _ = read_table("q1,q2,q3,q4,q5,q6\n10,20,30,0,45,0\n", 6, targets=False)
    text = predict_table(model, q)
    joints, points = read_table(text, 6, targets=True)
    np.testing.assert_allclose(points, model.tool_positions(np.radians([[10, 20, 30, 0, 45, 0]])))
    np.testing.assert_allclose(joints, q)
    comp = compensate(model, points)                # no nominal solution: the nominal inverse kinematics
    assert comp.error.max() < 1e-6 and comp.nominal_source == "computed"
    with pytest.raises(DatasetError, match="x, y, z"):
        read_table("q1,q2,q3,q4,q5,q6\n1,2,3,4,5,6\n", 6, targets=True)
    with pytest.raises(DatasetError, match="row 2 .line 3., column 'y'"):
        read_table("x,y,z\n1,2,3\n1,abc,3\n", 6, targets=True)
    with pytest.raises(DatasetError, match="all of q1"):
        read_table("x,y,z,q1\n1,2,3,4\n", 6, targets=True)


@pytest.fixture(scope="module")
def lm_model(world):
    truth, data, _ = world
    return CalibratedModel(model_document(run_calibration(data, truth.robot, RunSpec(Setup(tool=(0, 0, 118))))))


def nominal_points(model, q):
    """The nominal robot's tool points (nominal kinematics, calibrated tool) of joints q."""
    return forward(model.geometry.chain, model.robot.parameter_vector, q, model.tool)


def test_without_nominal_solutions_the_change_is_from_the_nominal_inverse_kinematics(world, lm_model):
    _, _, q_nominal = world
    model = lm_model
    targets = nominal_points(model, q_nominal)
    computed = compensate(model, targets)
    # every computed nominal solution reaches its target on the nominal robot, and the change
    # reported is the calibrated correction from it: as small as from the true nominal solutions
    assert computed.nominal_source == "computed" and computed.nominal_error.max() < 1e-3
    assert np.abs(nominal_points(model, computed.start) - targets).max() < 1e-3
    given = compensate(model, targets, q_nominal)
    assert np.median(np.abs(computed.change_deg)) < 2 * np.median(np.abs(given.change_deg)) + 0.05
    assert computed.summary()["nominal_miss"] == 0 and computed.error.max() < 1e-6
    # a start pose picks the solution: from the true nominal solution, the inverse kinematics stays there
    one = compensate(model, targets[:1], start_pose=q_nominal[0])
    np.testing.assert_allclose(one.start[0], q_nominal[0], atol=1e-4)
    # from the zero pose, a single target reached far from zero is found nearer zero
    sol, err = nominal_solutions(model, targets)
    assert err.max() < 1e-3 and np.median(np.linalg.norm(sol, axis=1)) < np.median(np.linalg.norm(q_nominal, axis=1))


def test_each_row_flags_what_to_check(world, lm_model):
    _, _, q_nominal = world
    model = lm_model
    lo, hi = model.robot.joint_limits.T
    targets = nominal_points(model, q_nominal[:4])
    wrong = q_nominal[:4].copy()
    wrong[1, 1] += np.radians(20)                    # row 2: not a nominal solution of its target
    targets[2] += [0.0, 0.0, -2000.0]                # row 3: out of reach
    wrong[3, 1] = hi[1]                              # row 4: joint 2 on its limit, reaching its target there
    targets[3] = model.tool_positions(wrong[3:4])[0]
    comp = compensate(model, targets, wrong)
    flags = comp.row_flags()
    assert flags[0] == []
    assert "nominal_miss" in flags[1] and "large_change" in flags[1]
    assert comp.nominal_error[1] > 50.0
    assert "not_converged" in flags[2]
    assert "at_limit" in flags[3]
    s = comp.summary()
    assert (s["nominal_miss"], s["not_converged"], s["n_targets"]) == (2, 1, 4) and s["at_limit"] >= 1   # row 3 misses too
    assert compensate(model, targets[:1], wrong[:1], max_change_deg=1e-6).summary()["large_change"] == 1
    table = comp.to_csv().splitlines()
    assert table[0].endswith("predicted_error_mm,at_limit,nominal_error_mm,flags")
    assert "nominal_miss;large_change" in table[2] or "large_change;nominal_miss" in table[2]
    assert nominal_errors(model, targets[:1], wrong[:1])[0] < 1e-9 and comp.nominal_error[3] < 3.0
    with pytest.raises(ValueError, match="start_pose, q2: .* outside the joint limits"):
        compensate(model, targets, start_pose=np.array([0, 3.0, 0, 0, 0, 0]))

"""Reference values, DH/MDH agreement, batching, and the Jacobian against central differences."""
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from calib_core.models.kinematics import Chain, forward, forward_frames, forward_jacobian
from calib_core.io.dataset import ORIENTATION_SCALE
from calib_core.models.measurement import build_model, tracker_rotation
from calib_core.models.robots import list_robots, load_robot

RNG = np.random.default_rng(0)


def _rot(axis, angle):
    c, s = np.cos(angle), np.sin(angle)
    x, y, z = axis / np.linalg.norm(axis)
    K = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + s * K + (1 - c) * K @ K


def _rpy(r, p, y):
    return _rot(np.array([0, 0, 1.0]), y) @ _rot(np.array([0, 1.0, 0]), p) @ _rot(np.array([1.0, 0, 0]), r)


def urdf_flange(path, q_deg):
    """Flange position (mm) by walking the URDF joints with 4x4 matrices: independent of calib_core."""
    joints = [j for j in ET.parse(path).getroot().iter("joint")]
    T = np.eye(4)
    k = 0
    for j in joints:
        o = j.find("origin")
        xyz = np.array([float(v) for v in o.get("xyz").split()]) * 1000.0
        rpy = [float(v) for v in o.get("rpy").split()]
        A = np.eye(4)
        A[:3, :3] = _rpy(*rpy)
        A[:3, 3] = xyz
        T = T @ A
        if j.get("type") == "revolute":
            axis = np.array([float(v) for v in j.find("axis").get("xyz").split()])
            R = np.eye(4)
            R[:3, :3] = _rot(axis, np.radians(q_deg[k]))
            T = T @ R
            k += 1
    return T[:3, 3]


REFERENCE_POSES_DEG = [
    [0, 0, 0, 0, 0, 0],
    [30, 0, 0, 0, 0, 0],
    [0, 90, 0, 0, 0, 0],
    [0, 0, -90, 0, 0, 0],
    [10, -20, 30, -40, 50, -60],
    [-150, 60, -100, 120, -110, 300],
]


def test_irb120_home_position_by_hand():
    """Zero pose: reach 302 + 72 along x from the 70 mm forearm offset, height 290 + 270 + 70."""
    robot = load_robot("irb120")
    p = forward(Chain.from_robot(robot), robot.parameter_vector, np.zeros((1, 6)), np.zeros(3))
    np.testing.assert_allclose(p[0], [374.0, 0.0, 630.0], atol=1e-9)


def test_irb120_matches_urdf_at_reference_poses(lasertracker_dir):
    robot = load_robot("irb120")
    q = np.array(REFERENCE_POSES_DEG, dtype=float)
    p = forward(Chain.from_robot(robot), robot.parameter_vector, np.radians(q), np.zeros(3))
    expected = np.array([urdf_flange(lasertracker_dir / "irb120.urdf", row) for row in q])
    np.testing.assert_allclose(p, expected, atol=1e-6)


def test_irb120_simple_poses_by_hand():
    """Joint 1 at 30 deg turns the home point about z. Joint 3 at -90 deg tilts the forearm up:
    its 70 mm offset then points back (x = -70) and 302 + 72 mm point up from z = 290 + 270."""
    robot = load_robot("irb120")
    chain = Chain.from_robot(robot)
    p = forward(chain, robot.parameter_vector, np.radians([[30, 0, 0, 0, 0, 0], [0, 0, -90, 0, 0, 0]]),
                np.zeros(3))
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    np.testing.assert_allclose(p[0], [374 * c, 374 * s, 630], atol=1e-9)
    np.testing.assert_allclose(p[1], [-70, 0, 290 + 270 + 302 + 72], atol=1e-9)


@pytest.mark.parametrize("key,expected", [("ur5e", [-817.2, -232.9, 62.8]),
                                          ("puma560", [452.12, -150.05, 431.8])])
def test_other_arms_zero_pose(key, expected):
    robot = load_robot(key)
    p = forward(Chain.from_robot(robot), robot.parameter_vector, np.zeros((1, 6)), np.zeros(3))
    np.testing.assert_allclose(p[0], expected, atol=1e-6)


def test_dh_and_mdh_forms_agree():
    dh, mdh = load_robot("irb120"), load_robot("irb120_mdh")
    q = RNG.uniform(dh.joint_limits[:, 0], dh.joint_limits[:, 1], (200, 6))
    tool = np.array([12.0, -7.0, 95.0])
    a = forward_frames(Chain.from_robot(dh), dh.parameter_vector, q)
    b = forward_frames(Chain.from_robot(mdh), mdh.parameter_vector, q)
    np.testing.assert_allclose(a, b, atol=1e-9)
    np.testing.assert_allclose(forward(Chain.from_robot(dh), dh.parameter_vector, q, tool),
                               forward(Chain.from_robot(mdh), mdh.parameter_vector, q, tool), atol=1e-9)


def test_batched_over_parameter_sets_equals_one_at_a_time():
    robot = load_robot("irb120")
    chain = Chain.from_robot(robot)
    q = RNG.uniform(-1, 1, (50, 6))
    kin = robot.parameter_vector + RNG.normal(0, 0.01, (7, chain.n_params))
    tools = RNG.normal(0, 50, (7, 3))
    batched = forward(chain, kin, q, tools)
    assert batched.shape == (7, 50, 3)
    for k in range(7):
        np.testing.assert_allclose(batched[k], forward(chain, kin[k], q, tools[k]), atol=1e-12)


def _central_differences(model, values, q):
    J = np.zeros(model.predict_full(values, q).shape + (len(values),))
    for k in range(len(values)):
        h = 1e-4 if model.params.units[k] == "mm" else 1e-6
        e = np.zeros_like(values)
        e[k] = h
        J[..., k] = (model.predict_full(values + e, q) - model.predict_full(values - e, q)) / (2 * h)
    return J


@pytest.mark.parametrize("key", list_robots())
@pytest.mark.parametrize("measurement", ["cable", "position"])
def test_jacobian_equals_central_differences(key, measurement):
    robot = load_robot(key)
    q = RNG.uniform(robot.joint_limits[:, 0], robot.joint_limits[:, 1], (30, 6)) * 0.9
    y = RNG.normal(0, 300, (30, 3)) + [1500, 0, 0] if measurement == "position" else RNG.uniform(300, 900, (30, 1))
    model = build_model(robot, measurement, q, y, tool=[10, 20, 100],
                        anchor=[245, -456, 6.65] if measurement == "cable" else None)
    values = model.values + RNG.normal(size=len(model.values)) * model.params.scale
    pred, J = model.jacobian_full(values, q)
    np.testing.assert_allclose(pred, model.predict_full(values, q), atol=1e-9)
    Jn = _central_differences(model, values, q)
    assert np.abs(J - Jn).max() <= 1e-6 * np.abs(J).max()


def _pose_rows(q, weight):
    """Random pose rows (N, 12): positions mm and rotations scaled as a pose data set's."""
    R = tracker_rotation(RNG.normal(size=(len(q), 3)))
    return np.concatenate([RNG.normal(0, 300, (len(q), 3)) + [1500, 0, 0],
                           ORIENTATION_SCALE * weight * R.reshape(len(q), 9)], axis=1)


@pytest.mark.parametrize("kind", ["targets", "pose"])
def test_jacobian_of_several_targets_and_of_poses_equals_central_differences(kind):
    robot = load_robot("irb120")
    q = RNG.uniform(robot.joint_limits[:, 0], robot.joint_limits[:, 1], (25, 6)) * 0.6
    if kind == "targets":
        model = build_model(robot, "position", q, RNG.normal(0, 300, (25, 9)) + 1500, targets=("a", "b", "c"))
    else:
        model = build_model(robot, "pose", q, _pose_rows(q, 2.5), orientation_weight=2.5)
    values = model.values + RNG.normal(size=len(model.values)) * model.params.scale
    pred, J = model.jacobian_full(values, q)
    np.testing.assert_allclose(pred, model.predict_full(values, q), atol=1e-9)
    np.testing.assert_allclose(model.predict_full(np.stack([values, values]), q)[1], pred, atol=1e-9)
    assert np.abs(J - _central_differences(model, values, q)).max() <= 1e-6 * np.abs(J).max()


def test_theta_column_is_the_joint_angle_derivative():
    robot = load_robot("irb120")
    chain = Chain.from_robot(robot)
    q = RNG.uniform(-1, 1, (10, 6))
    _, J, R = forward_jacobian(chain, robot.parameter_vector, q, np.array([5.0, 0, 80]))
    for j in range(6):
        e = np.zeros(6)
        e[j] = 1e-6
        d = (forward(chain, robot.parameter_vector, q + e, [5, 0, 80])
             - forward(chain, robot.parameter_vector, q - e, [5, 0, 80])) / 2e-6
        np.testing.assert_allclose(J[:, :, robot.parameter_names.index(f"theta{j + 1}")], d, atol=1e-5)
    np.testing.assert_allclose(R @ np.transpose(R, (0, 2, 1)), np.broadcast_to(np.eye(3), (10, 3, 3)), atol=1e-12)

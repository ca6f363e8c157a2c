"""The 6-DoF machinery: the pose Jacobian against finite differences, configuration flags of known
poses, nominal inverse kinematics on the branch configuration data names, full-pose compensation."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calib_core.models.arm_configuration import ConfigurationGeometry
from calib_core.models.frames import frame_from_xyzabc, invert, make_frames, parse_frame
from calib_core.models.kinematics import Chain, forward, forward_frames, forward_pose_jacobian, joint_axes
from calib_core.use.nominal_ik import BranchRequest, nominal_tool_frames, solve_nominal
from calib_core.use.pose_compensate import compensate_poses, default_tcp, model_pose_function
from calib_core.robot.programs import krl, rapid
from calib_core.models.robots import load_robot

from .robot_side_truth import perturbed_model

TCP = frame_from_xyzabc([0.0, 0.0, 118.0])


@pytest.mark.parametrize("key", ["irb120", "irb120_mdh", "ur5e", "puma560"])
def test_pose_jacobian_against_central_differences(key):
    robot = load_robot(key)
    chain, kin = Chain.from_robot(robot), robot.parameter_vector
    q = np.random.default_rng(0).uniform(-1.5, 1.5, size=(5, 6))
    tool = np.array([3.0, -2.0, 118.0])
    R, p, J = forward_pose_jacobian(chain, kin, q, tool)
    np.testing.assert_allclose(p, forward(chain, kin, q, tool), atol=1e-9)
    np.testing.assert_allclose(R, forward_frames(chain, kin, q)[:, :3, :3], atol=1e-12)
    h = 1e-6
    for j in range(6):
        dq = np.zeros(6)
        dq[j] = h
        Rp, pp, _ = forward_pose_jacobian(chain, kin, q + dq, tool)
        Rm, pm, _ = forward_pose_jacobian(chain, kin, q - dq, tool)
        np.testing.assert_allclose(J[:, :3, j], (pp - pm) / (2 * h), atol=1e-5)
        w = Rotation.from_matrix(Rp @ np.swapaxes(Rm, 1, 2)).as_rotvec() / (2 * h)
        np.testing.assert_allclose(J[:, 3:, j], w, atol=1e-6)


def test_joint_axes_are_points_on_the_axes():
    robot = load_robot("irb120")
    points, axes = joint_axes(Chain.from_robot(robot), robot.parameter_vector, np.zeros((1, 6)))
    # by hand at the zero pose: axis 1 vertical through the origin, axis 2 along y at 290 mm, axis 5 at the wrist
    np.testing.assert_allclose(np.abs(axes[0, 0]), [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(np.abs(axes[0, 1]), [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(points[0, 1], [0, 0, 290], atol=1e-9)
    np.testing.assert_allclose(points[0, 4], [302, 0, 630], atol=1e-9)


def test_configuration_flags_of_known_irb120_poses():
    g = ConfigurationGeometry.of(load_robot("irb120"))
    q = np.radians([[0, 0, 0, 0, 30, 0],          # the calibration pose: front, forward
                    [0, 40, -90, 0, 30, 0],       # forearm raised past the stretched angle (-77 deg): backward
                    [180, 0, 0, 0, 30, 0],        # turned half round: the wrist behind axis 1 ... of the zero pose
                    [0, -100, -90, 0, 30, 0],     # leaning back, forearm over: wrist behind axis 1, backward
                    [40, 30, -20, 10, -50, 0]])
    np.testing.assert_array_equal(g.flags(q), [[0, 0], [0, 1], [0, 0], [1, 1], [0, 0]])
    assert rapid.configuration(q[0], [0, 0]) == (0, 0, 0, 0)
    assert rapid.configuration(q[4], [0, 0]) == (0, 0, 0, 1)          # q5 < 0: cfx 1
    assert rapid.configuration(np.radians([-100, 0, 0, 95, 30, -200]), [1, 1]) == (-2, 1, -3, 6)
    assert rapid.configuration(q[0], [1, 0])[3] == 4 and rapid.configuration(q[0], [0, 1])[3] == 2   # ABB's table
    assert krl.configuration(q[0], [0, 0]) == (2, 0)
    assert krl.configuration(q[0], [1, 0]) == (3, 0) and krl.configuration(q[0], [0, 1]) == (0, 0)
    assert krl.configuration(q[4], [0, 0]) == (6, 20)                 # S: A5 <= 0 bit 2; T: A3, A5 negative (4 + 16)


def test_frames_helpers():
    T = parse_frame("10,20,30,90,0,0", "--tcp")
    np.testing.assert_allclose(T[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)   # Rz(90) by hand
    np.testing.assert_allclose(invert(T) @ T, np.eye(4), atol=1e-12)
    with pytest.raises(ValueError, match="--frame: expected X,Y,Z or X,Y,Z,A,B,C"):
        parse_frame("1,2", "--frame")


@pytest.mark.parametrize("key", ["irb120", "puma560"])
def test_nominal_ik_recovers_poses_on_their_branch(key):
    robot = load_robot(key)
    rng = np.random.default_rng(1)
    q = rng.uniform(*(robot.joint_limits.T * 0.8), size=(60, 6))
    q = q[np.abs(q[:, 4]) > np.radians(8)][:40]
    T = nominal_tool_frames(robot, TCP, q)
    flags = ConfigurationGeometry.of(robot).flags(q)
    request = BranchRequest(flags, np.where(q < 0, -np.inf, 0.0), np.where(q < 0, 0.0, np.inf))
    sol = solve_nominal(robot, TCP, T, request=request)
    assert sol.found.mean() >= 0.97
    np.testing.assert_allclose(sol.joints[sol.found], q[sol.found], atol=1e-2)    # 1 um near a singularity
    np.testing.assert_allclose(nominal_tool_frames(robot, TCP, sol.joints[sol.found]), T[sol.found], atol=1e-3)


def test_nominal_ik_takes_the_nearest_solution_and_the_wanted_turn():
    robot = load_robot("irb120")
    q = np.radians([[10, 20, -10, 30, 45, 200]])            # joint 6 at 200 deg: also -160 deg is in its range
    T = nominal_tool_frames(robot, TCP, q)
    near = solve_nominal(robot, TCP, T, reference=q)
    np.testing.assert_allclose(near.joints, q, atol=1e-4)
    other = solve_nominal(robot, TCP, T, reference=q - np.radians([0, 0, 0, 0, 0, 360]))
    np.testing.assert_allclose(other.joints[0, 5], q[0, 5] - 2 * np.pi, atol=1e-4)
    wanted = BranchRequest(np.full((1, 2), -1), np.full((1, 6), -np.inf), np.full((1, 6), np.inf))
    wanted.upper[0, 5] = 0.0                                   # a KUKA T bit / an ABB quadrant: joint 6 negative
    turned = solve_nominal(robot, TCP, T, request=wanted, reference=q)
    assert turned.joints[0, 5] < 0
    np.testing.assert_allclose(nominal_tool_frames(robot, TCP, turned.joints), T, atol=1e-3)
    far = solve_nominal(robot, TCP, make_frames(np.eye(3)[None], [[2000.0, 0, 0]]))
    assert not far.found[0] and "out of reach" in far.reasons[0]


def test_full_pose_compensation_puts_the_calibrated_tool_frame_on_target():
    model = perturbed_model()
    robot = model.robot
    q = np.random.default_rng(4).uniform(*(robot.joint_limits.T * 0.7), size=(30, 6))
    q = q[np.abs(q[:, 4]) > np.radians(10)]
    tcp = default_tcp(model)
    targets = nominal_tool_frames(robot, tcp, q)
    comp = compensate_poses(model, targets, q)
    assert comp.converged.all() and comp.position_error.max() < 1e-6 and comp.rotation_error.max() < 1e-9
    R, p, _ = model_pose_function(model, tcp)(comp.joints)
    np.testing.assert_allclose(p, targets[:, :3, 3], atol=1e-6)
    np.testing.assert_allclose(R, targets[:, :3, :3], atol=1e-9)
    # the calibrated frame really is the model's: its tool point is model.tool_positions
    np.testing.assert_allclose(p, model.tool_positions(comp.joints), atol=1e-6)
    assert np.median(np.degrees(np.abs(comp.joints - q))) < 0.5      # a small change from nominal
    # another TCP: the same flange, 50 mm further out and turned
    other = make_frames(Rotation.from_euler("x", 30, degrees=True).as_matrix(), [0, 0, 168.0])
    comp2 = compensate_poses(model, nominal_tool_frames(robot, other, q), q, tcp=other)
    F = forward_frames(model.geometry.chain, model.kinematics, comp2.joints) @ other
    np.testing.assert_allclose(F, nominal_tool_frames(robot, other, q), atol=1e-6)

"""Test files of several targets and of poses, written into a test's temporary folder.

``long_csv``: the real IRB120 laser-tracker poses (../shared/data/irb120-lasertracker, SMR1-3)
as the long CSV ``q1..q6, target, x, y, z, split``; ``pose_csv``: 6-DoF pose rows ``q1..q6, x,
y, z, qw, qx, qy, qz`` (or ``rx, ry, rz`` in degrees) simulated from the nominal IRB120 with a
known kinematic error, tool frame and tracker frame.
"""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from calib_core.io.lasertracker import read_lasertracker
from calib_core.models.kinematics import Chain, forward_tools
from calib_core.models.robots import load_robot

from .conftest import REPO

TRACKER = REPO.parent / "shared" / "data" / "irb120-lasertracker"


def lasertracker(step: int = 1):
    """The real data set with SMR1-3 (every ``step``-th pose)."""
    data = read_lasertracker(TRACKER, smr="all")
    return data.subset(np.arange(0, len(data), step))


def long_csv(path: Path, step: int = 1, test_every: int = 5) -> Path:
    """The laser-tracker poses as a long CSV (deg, mm); every ``test_every``-th pose is test."""
    data = lasertracker(step)
    points = data.points()
    with path.open("w", newline="") as file:
        writer = csv.writer(file)
        writer.writerow([f"q{j}" for j in range(1, 7)] + ["target", "x", "y", "z", "split"])
        for i, (q, pose) in enumerate(zip(np.degrees(data.joints), points)):
            split = "test" if i % test_every == 0 else "train"
            for name, xyz in zip(data.targets, pose):
                writer.writerow([repr(float(v)) for v in q] + [name] + [repr(float(v)) for v in xyz] + [split])
    return path


def simulated_poses(n: int = 120, seed: int = 0, noise_mm: float = 0.02, noise_deg: float = 0.005):
    """Joints (N, 6) deg, positions (N, 3) mm and orientations (N, 3, 3) of a simulated 6-DoF
    tracker: the IRB120 with 0.3 mm / 0.05 deg on every DH parameter, a tool frame
    ((5, -3, 110) mm, small rotation) and a tracker frame 2 m away."""
    rng = np.random.default_rng(seed)
    robot = load_robot("irb120")
    limits = robot.joint_limits
    joints = rng.uniform(0.6 * limits[:, 0], 0.6 * limits[:, 1], size=(n, 6))
    chain = Chain.from_robot(robot)
    kin = robot.parameter_vector + rng.normal(0, 1, robot.parameter_vector.shape) * \
        np.where(np.asarray(robot.parameter_units) == "rad", np.radians(0.05), 0.3)
    R_flange, points = forward_tools(chain, kin, joints, np.array([[5.0, -3.0, 110.0]]))
    tool_rotation = Rotation.from_euler("xyz", [2.0, -1.0, 3.0], degrees=True).as_matrix()
    tracker = Rotation.from_euler("xyz", [0.5, -0.3, 170.0], degrees=True)
    offset = np.array([2000.0, 150.0, -300.0])
    positions = tracker.apply(points[:, 0]) + offset + rng.normal(0, noise_mm, (n, 3))
    wobble = Rotation.from_rotvec(rng.normal(0, np.radians(noise_deg), (n, 3))).as_matrix()
    rotations = tracker.as_matrix() @ R_flange @ tool_rotation @ wobble
    return np.degrees(joints), positions, rotations


def pose_csv(path: Path, n: int = 120, seed: int = 0, orientation: str = "quaternion") -> Path:
    """Simulated pose rows ``q1..q6, x, y, z`` and ``qw, qx, qy, qz`` (``orientation='quaternion'``)
    or ``rx, ry, rz`` (``'angles'``: deg, XYZ fixed axes, ``R = Rz Ry Rx``); deg, mm."""
    joints, positions, rotations = simulated_poses(n, seed)
    if orientation == "quaternion":
        columns, values = ["qw", "qx", "qy", "qz"], Rotation.from_matrix(rotations).as_quat()[:, [3, 0, 1, 2]]
    else:
        columns, values = ["rx", "ry", "rz"], pose_angles(rotations)
    with path.open("w", newline="") as file:
        writer = csv.writer(file)
        writer.writerow([f"q{j}" for j in range(1, 7)] + ["x", "y", "z"] + columns)
        for row in np.hstack([joints, positions, values]):
            writer.writerow([repr(float(v)) for v in row])
    return path


def pose_angles(rotations: np.ndarray) -> np.ndarray:
    """``rx, ry, rz`` (N, 3) deg of rotations (N, 3, 3) about the fixed axes x, y, z (scipy's)."""
    return Rotation.from_matrix(rotations).as_euler("xyz", degrees=True)

"""What a planned pose reads: its targets and their tool points, readings per pose, the orientation
weight of pose data, and the nominal readings a plan without data starts from.

A pose gives every reading of it at once: 1 cable length, 3 coordinates per target of a position
plan (``3 K`` for K targets), or for pose data 3 coordinates and 3 orientation angles (its 12 rows,
the position and the nine scaled rotation-matrix entries, carry 6 independent readings).
"""
from __future__ import annotations

import numpy as np

from calib_core.calibrate import estimate_orientation_weight
from calib_core.io.dataset import DEFAULT_ORIENTATION_WEIGHT, ORIENTATION_SCALE, READINGS_PER_TARGET, Dataset
from calib_core.models.kinematics import Chain, forward_tools
from calib_core.models.robots import RobotModel
from calib_core.runspec import Setup


def readings_per_pose(measurement: str, n_targets: int = 1) -> int:
    """Independent readings of one pose: 1 (cable), 3 K (position, K targets), 6 (pose)."""
    return READINGS_PER_TARGET[measurement] * n_targets


def target_names(setup: Setup, existing: Dataset | None = None) -> tuple | None:
    """The plan's targets: the existing data's, else the names of ``setup.tools`` (None: one
    unnamed target)."""
    if existing is not None:
        return existing.targets
    return None if setup.tools is None else tuple(name for name, _ in setup.tools)


def given_tools(robot: RobotModel, setup: Setup, targets: tuple | None) -> np.ndarray:
    """Tool points (K, 3) mm in the flange frame: ``setup.tools``' per target, else ``setup.tool``,
    else the robot file's."""
    default = robot.tool if setup.tool is None else np.asarray(setup.tool, dtype=float)
    given = dict(setup.tools or ())
    names = ("tool",) if targets is None else targets
    return np.array([np.asarray(given.get(name, default), dtype=float) for name in names])


def orientation_weight(robot: RobotModel, setup: Setup, existing: Dataset | None = None) -> float:
    """mm per degree of a pose plan's orientation readings: ``setup.orientation_weight``, or for
    'auto' the estimate of a first fit on existing pose data
    (:func:`~calib_core.calibrate.estimate_orientation_weight`), else ``DEFAULT_ORIENTATION_WEIGHT``."""
    if setup.orientation_weight != "auto":
        return float(setup.orientation_weight)
    if existing is not None and existing.measurement == "pose":
        return estimate_orientation_weight(existing, robot, setup)
    return DEFAULT_ORIENTATION_WEIGHT


def nominal_readings(robot: RobotModel, measurement: str, joints: np.ndarray, tools: np.ndarray,
                     anchor=None, weight: float = DEFAULT_ORIENTATION_WEIGHT) -> np.ndarray:
    """Readings (N, dim) of the nominal robot at joints (N, nj) rad with tool points (K, 3) mm: cable
    lengths from ``anchor``, the K points in the base frame, or a pose (the first tool point and
    the flange orientation scaled by ``ORIENTATION_SCALE * weight``, the dataset's layout)."""
    R, points = forward_tools(Chain.from_robot(robot), robot.parameter_vector, joints, tools)
    if measurement == "cable":
        return np.linalg.norm(points[:, 0] - np.asarray(anchor, dtype=float), axis=1)[:, None]
    if measurement == "position":
        return points.reshape(len(joints), -1)
    return np.concatenate([points[:, 0], ORIENTATION_SCALE * weight * R.reshape(len(joints), 9)], axis=1)

"""Arm configuration of 6-axis poses: the inverse-kinematics branch a pose is on.

A 6-axis arm reaches most tool poses in up to eight ways. Controllers name the branch with
configuration data (ABB ``confdata``, KUKA ``S``/``T``); two geometric flags and the joint angles
themselves carry everything those need:

``shoulder``
    0 when the wrist point lies on the same side of axis 1 as at the robot's zero pose (ABB: "in
    front of axis 1", KUKA: the basic area), 1 on the other side (behind, overhead area). The
    side is the sign of the wrist point's offset from axis 1, across axes 1 and 2 (a shoulder
    offset runs along axis 2), along the zero pose's direction turned by q1.
``elbow``
    0 when the wrist point lies on the same side of the lower arm (the line from axis 2 to axis
    3) as at the zero pose (ABB "forward", KUKA A3 above its stretched angle), 1 on the other
    side: the sign of ``((o3 - o2) x (w - o3)) . z2``.

The wrist point ``w`` is where axis 5 turns (the wrist centre of a spherical wrist). The wrist
flip is the sign of joint 5, and the turn of a joint its quadrant or sign: vendors differ in
how they write those (see ``calib_core.robot.programs``), so they are read from the joints.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib_core.models.kinematics import Chain, joint_axes
from calib_core.models.robots import RobotModel


@dataclass(frozen=True)
class ConfigurationGeometry:
    """What the flags of one robot's kinematics are measured against.

    Attributes
    ----------
    chain : Chain
    kin : ndarray (n_kin,)
        Kinematic parameters (mm, rad): the nominal ones for a controller's view.
    axis1 : ndarray (3,)
        Unit direction of axis 1 (base frame; it does not move).
    side0 : ndarray (3,)
        Unit offset of the wrist point from axis 1 at the zero pose (perpendicular to axis 1).
    elbow0 : float
        Sign of the elbow product at the zero pose (+1 when it vanishes there).
    """

    chain: Chain
    kin: np.ndarray
    axis1: np.ndarray
    side0: np.ndarray
    elbow0: float

    @classmethod
    def of(cls, robot: RobotModel, kin: np.ndarray | None = None) -> "ConfigurationGeometry":
        """The geometry of ``robot`` with ``kin`` (default: its nominal parameters)."""
        if robot.n_joints < 5:
            raise ValueError(f"robot {robot.key}: configuration flags need at least 5 joints, "
                             f"it has {robot.n_joints}")
        chain = Chain.from_robot(robot)
        kin = robot.parameter_vector if kin is None else np.asarray(kin, dtype=float)
        zero = np.zeros((1, robot.n_joints))
        side, elbow = _products(chain, kin, zero)
        axis1 = joint_axes(chain, kin, zero)[1][0, 0]
        norm = np.linalg.norm(side[0])
        if norm > 1e-9:
            side0 = side[0] / norm
        else:       # the wrist on axis 1 at the zero pose: any direction across axis 1
            side0 = np.cross(axis1, [1.0, 0.0, 0.0] if abs(axis1[0]) < 0.9 else [0.0, 1.0, 0.0])
            side0 /= np.linalg.norm(side0)
        return cls(chain, kin, axis1, side0, float(np.sign(elbow[0])) or 1.0)

    def flags(self, joints: np.ndarray) -> np.ndarray:
        """``shoulder, elbow`` flags (N, 2) int of joints (N, nj) rad."""
        joints = np.asarray(joints, dtype=float)
        side, elbow = _products(self.chain, self.kin, joints)
        q1 = joints[:, 0:1]
        turned = np.cos(q1) * self.side0 + np.sin(q1) * np.cross(self.axis1, self.side0)
        shoulder = (np.einsum("ni,ni->n", side, turned) < 0).astype(int)
        return np.column_stack([shoulder, (elbow * self.elbow0 < 0).astype(int)])


def _products(chain: Chain, kin: np.ndarray, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Wrist offset from axis 1 (N, 3) mm (perpendicular part) and the elbow product (N,) mm^2."""
    points, axes = joint_axes(chain, kin, joints)
    wrist = points[:, 4]
    v = wrist - points[:, 0]
    z1 = axes[:, 0]
    side = v - np.einsum("ni,ni->n", v, z1)[:, None] * z1
    # a shoulder offset lies along axis 2: only the reach across axes 1 and 2 tells the sides apart
    z2 = axes[:, 1] - np.einsum("ni,ni->n", axes[:, 1], z1)[:, None] * z1
    z2 /= np.maximum(np.linalg.norm(z2, axis=1, keepdims=True), 1e-12)
    side = side - np.einsum("ni,ni->n", side, z2)[:, None] * z2
    arm = points[:, 2] - points[:, 1]
    elbow = np.einsum("ni,ni->n", np.cross(arm, wrist - points[:, 2]), axes[:, 1])
    return side, elbow


__all__ = ["ConfigurationGeometry"]

"""A URDF read back independently of calib_core.models.kinematics (plain 4x4 products), and its tool
point's RMSE on held-out rows; shared by tests/core/test_export*.py and benchmarks/bench_export.py."""
from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from calib_core.io.dataset import Dataset
from calib_core.use.registration import register_frame


def _rotation(rpy: np.ndarray) -> np.ndarray:
    """The URDF's fixed-axis roll, pitch, yaw (rad) as a 3x3 matrix."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def urdf_points(text: str, tip: str, joints: np.ndarray) -> np.ndarray:
    """Origin (N, 3) mm of link ``tip`` of a URDF at joints (N, n) rad: 4x4 products, batched over poses."""
    return urdf_frames(text, tip, joints)[:, :3, 3]


def urdf_frames(text: str, tip: str, joints: np.ndarray) -> np.ndarray:
    """Frame (N, 4, 4) mm of link ``tip`` of a URDF at joints (N, n) rad (see :func:`urdf_points`)."""
    root = ET.fromstring(text)
    by_child = {j.find("child").get("link"): j for j in root.findall("joint")}
    path, link = [], tip
    while link in by_child:
        path.append(by_child[link])
        link = by_child[link].find("parent").get("link")
    T = np.broadcast_to(np.eye(4), (len(joints), 4, 4)).copy()
    k = 0
    for joint in reversed(path):
        origin = joint.find("origin")
        O = np.eye(4)
        O[:3, :3] = _rotation(np.array([float(v) for v in origin.get("rpy").split()]))
        O[:3, 3] = [float(v) for v in origin.get("xyz").split()]
        T = T @ O
        if joint.get("type") in ("revolute", "continuous"):
            a = np.array([float(v) for v in joint.find("axis").get("xyz").split()])
            a /= np.linalg.norm(a)
            K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
            q = joints[:, k][:, None, None]
            Rq = np.broadcast_to(np.eye(4), (len(joints), 4, 4)).copy()
            Rq[:, :3, :3] = np.eye(3) + np.sin(q) * K + (1 - np.cos(q)) * (K @ K)
            T = T @ Rq
            k += 1
    T[:, :3, 3] *= 1000.0
    return T


def held_out_rmse(urdf: str, train: Dataset, test: Dataset) -> float:
    """RMSE (mm) on ``test`` of the URDF's ``armcal_tool`` point, the tracker frame registered on ``train``."""
    frame = register_frame(urdf_points(urdf, "armcal_tool", train.joints), train.measurements)
    e = np.linalg.norm(frame.apply(urdf_points(urdf, "armcal_tool", test.joints)) - test.measurements, axis=1)
    return float(np.sqrt(np.mean(e ** 2)))


def first_rows_split(data: Dataset, n_train: int = 800) -> Dataset:
    """``data`` with rows 1..n_train for training and the rest for testing (a fixed split)."""
    return Dataset(joints=data.joints, measurements=data.measurements, measurement=data.measurement,
                   split=np.array(["train"] * n_train + ["test"] * (len(data) - n_train)))

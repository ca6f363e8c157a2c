"""Accuracy metrics of the paper's Eq. 21, and per-point errors (mm).

For cable data the per-point error is the signed residual ``measured -
predicted``; for 3-D data it is the Euclidean distance. ``mean_abs`` is what
the paper calls "Std"; ``sd`` is the true standard deviation of the errors.
"""
from __future__ import annotations

import numpy as np

from calib_core.models.measurement import kabsch, nearest_rotation


def point_errors(measured: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """measured, predicted (N, dim) -> errors (N,), mm."""
    diff = np.asarray(measured, float) - np.asarray(predicted, float)
    if diff.ndim == 1 or diff.shape[-1] == 1:
        return diff.reshape(len(diff))
    return np.linalg.norm(diff, axis=-1)


def summarize(errors: np.ndarray) -> dict:
    """errors (N,) -> ``{"rmse", "mean_abs", "max", "sd"}`` in mm (NaN when empty)."""
    e = np.asarray(errors, dtype=float)
    if e.size == 0:
        return {"rmse": float("nan"), "mean_abs": float("nan"), "max": float("nan"), "sd": float("nan")}
    a = np.abs(e)
    return {"rmse": float(np.sqrt(np.mean(e ** 2))), "mean_abs": float(a.mean()),
            "max": float(a.max()), "sd": float(np.std(e))}


def rmse(measured: np.ndarray, predicted: np.ndarray) -> float:
    return summarize(point_errors(measured, predicted))["rmse"]


def target_errors(measured: np.ndarray, predicted: np.ndarray, *, measurement: str,
                  n_targets: int = 1) -> np.ndarray:
    """Per-target errors (N, K) mm: the signed residual of a cable length, the distance of each of
    K targets' positions (columns ``3k..3k+2``), or of a pose's position (its first three)."""
    diff = np.asarray(measured, float) - np.asarray(predicted, float)
    if measurement == "cable":
        return diff.reshape(len(diff), 1)
    if measurement == "pose":
        return np.linalg.norm(diff[:, :3], axis=-1)[:, None]
    return np.linalg.norm(diff.reshape(len(diff), n_targets, 3), axis=-1)


def pose_errors(errors: np.ndarray) -> np.ndarray:
    """One figure per pose from per-target errors (N, K): the error itself for one target (signed
    for cable), else the root mean square over the pose's targets -> (N,) mm."""
    errors = np.asarray(errors, float)
    return errors[:, 0] if errors.shape[1] == 1 else np.sqrt(np.mean(errors ** 2, axis=1))


def rotation_angles(R: np.ndarray) -> np.ndarray:
    """Rotation angles (...,) deg of rotation matrices (..., 3, 3)."""
    cos = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def orientation_errors(measured: np.ndarray, predicted: np.ndarray, scale: float) -> np.ndarray:
    """Angles (N,) deg between measured and predicted orientations of pose rows (N, 12) whose
    columns 3.. hold ``scale`` times a rotation matrix; a prediction that is not a rotation (a
    network's) counts as its nearest rotation."""
    A = np.asarray(measured, float)[:, 3:].reshape(-1, 3, 3) / scale
    B = nearest_rotation(np.asarray(predicted, float)[:, 3:].reshape(-1, 3, 3) / scale)
    return rotation_angles(np.swapaxes(B, -1, -2) @ A)


def frame_errors(measured: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """Flange orientation error (N,) deg from three or more targets per pose: the angle of the
    rotation that best (Kabsch) maps the predicted targets (N, K, 3) onto the measured ones."""
    R, _ = kabsch(np.asarray(predicted, float), np.asarray(measured, float))
    return rotation_angles(R)

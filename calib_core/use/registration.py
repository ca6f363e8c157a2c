"""Register a sensor's set-up on a session, the calibrated robot untouched.

A tracker set up again sees the same robot in another frame; a cable sensor moved has another
exit point (and zero offset). Both are nuisance parameters of the session, not of the robot:

* :func:`register_frame`: ``y ~ M p + t`` for tool points ``p`` (N, 3) in the robot base frame,
  a Kabsch start then Levenberg-Marquardt over the 6 frame parameters (``M = M_k E(r)``, analytic
  Jacobian), so that a caller's own point model is honoured to the last digit;
* :func:`register_anchor`: ``L ~ |p - A| + L0 + c`` over the anchor ``A`` and, when fitted, the
  offset ``L0`` (LM, analytic Jacobian); ``c`` (N,) is a model's correction of the lengths, kept;
* :func:`frame_change`: the rigid motion between two tracker frames (mm, deg);
* :func:`euler_zyx`: the angles of :func:`measurement.tracker_rotation` back from a rotation.

Lengths mm, angles rad inside.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib_core.methods.least_squares import levenberg_marquardt
from calib_core.models.measurement import kabsch, tracker_rotation


@dataclass(frozen=True)
class Frame:
    """A tracker frame ``y = M p + t`` fitted to points; ``errors`` (N,) mm after the fit."""

    M: np.ndarray
    t: np.ndarray
    errors: np.ndarray

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Tracker coordinates (N, 3) mm of base-frame points (N, 3) mm."""
        return points @ self.M.T + self.t

    @property
    def rmse(self) -> float:
        return float(np.sqrt(np.mean(self.errors ** 2)))


def register_frame(points: np.ndarray, measured: np.ndarray, max_iter: int = 20) -> Frame:
    """Tracker frame (6 DoF) putting base-frame ``points`` (N, 3) on ``measured`` (N, 3), mm."""
    points, measured = np.asarray(points, float), np.asarray(measured, float)
    if points.shape != measured.shape or points.ndim != 2 or points.shape[1] != 3 or len(points) < 3:
        raise ValueError(f"register_frame: expected two (N, 3) point sets with N >= 3, got "
                         f"{points.shape} and {measured.shape}")
    Mk, tk = kabsch(points, measured)

    def fun_jac(x):
        M = Mk @ tracker_rotation(x[:3])
        r = points @ M.T + x[3:] - measured
        dM = [Mk @ tracker_rotation(x[:3], derivative=k) for k in range(3)]
        J = np.concatenate([np.stack([points @ d.T for d in dM], axis=2),
                            np.broadcast_to(np.eye(3), (len(points), 3, 3))], axis=2)
        return r.ravel(), J.reshape(-1, 6)

    x = levenberg_marquardt(fun_jac, np.concatenate([np.zeros(3), tk]), max_iter=max_iter).x
    M = Mk @ tracker_rotation(x[:3])
    return Frame(M, x[3:].copy(), np.linalg.norm(points @ M.T + x[3:] - measured, axis=1))


@dataclass(frozen=True)
class Anchor:
    """A cable exit point (3,) mm and zero offset L0 mm; ``errors`` (N,) signed residuals, mm."""

    anchor: np.ndarray
    offset: float
    errors: np.ndarray

    def lengths(self, points: np.ndarray, correction=0.0) -> np.ndarray:
        """Cable lengths (N, 1) mm of base-frame points (N, 3) plus a model's correction (N,)."""
        return (np.linalg.norm(points - self.anchor, axis=1) + self.offset + correction)[:, None]

    @property
    def rmse(self) -> float:
        return float(np.sqrt(np.mean(self.errors ** 2)))


def register_anchor(points: np.ndarray, lengths: np.ndarray, anchor0, offset0: float, *,
                    fit_offset: bool = True, correction=0.0, max_iter: int = 50) -> Anchor:
    """Anchor (and offset) with ``lengths ~ |points - A| + L0 + correction``; points (N, 3),
    lengths (N,) mm; starts at ``anchor0`` (3,) and ``offset0``."""
    points = np.asarray(points, float)
    lengths = np.asarray(lengths, float).reshape(len(points))
    correction = np.broadcast_to(np.asarray(correction, float), lengths.shape)
    n = 4 if fit_offset else 3

    def fun_jac(x):
        diff = points - x[:3]
        dist = np.linalg.norm(diff, axis=1)
        offset = x[3] if fit_offset else offset0
        J = np.column_stack([-diff / dist[:, None]] + ([np.ones(len(points))] if fit_offset else []))
        return dist + offset + correction - lengths, J

    x0 = np.concatenate([np.asarray(anchor0, float), [offset0]])[:n]
    x = levenberg_marquardt(fun_jac, x0, max_iter=max_iter).x
    offset = float(x[3]) if fit_offset else float(offset0)
    errors = lengths - (np.linalg.norm(points - x[:3], axis=1) + offset + correction)
    return Anchor(x[:3].copy(), offset, errors)


def euler_zyx(E: np.ndarray) -> np.ndarray:
    """``(rx, ry, rz)`` rad with ``E = Rz(rz) Ry(ry) Rx(rx)`` (the tracker rotation's parametrisation)."""
    return np.array([np.arctan2(E[2, 1], E[2, 2]), np.arctan2(-E[2, 0], np.hypot(E[0, 0], E[1, 0])),
                     np.arctan2(E[1, 0], E[0, 0])])


def frame_change(old_M, old_t, new_M, new_t) -> dict:
    """The rigid motion D with ``T_new = D T_old``, mapping a point's coordinates in the old tracker
    frame to those in the new one:
    ``{"rotation_deg", "axis", "translation_mm": [x, y, z], "translation_norm_mm"}``."""
    R = np.asarray(new_M, float) @ np.asarray(old_M, float).T
    d = np.asarray(new_t, float) - R @ np.asarray(old_t, float)
    angle = float(np.degrees(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))))
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    norm = np.linalg.norm(axis)
    return {"rotation_deg": angle, "axis": (axis / norm).tolist() if norm > 1e-12 else None,
            "translation_mm": d.tolist(), "translation_norm_mm": float(np.linalg.norm(d))}


__all__ = ["Frame", "Anchor", "register_frame", "register_anchor", "frame_change", "euler_zyx"]

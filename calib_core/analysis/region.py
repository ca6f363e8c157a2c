"""The calibrated region of a fitted model: where its training poses were, in joint space.

A calibration is trusted where it was measured. :class:`Region` keeps, from the training
joints (rad), each joint's range ``[low, high]`` and the poses themselves, and tells for
other joints

* ``excess``: how far (rad) the pose lies outside the per-joint ranges (the largest joint's
  distance beyond its range; 0 inside the box);
* ``nearest``: the joint-space distance (rad, Euclidean over the joints) to the nearest
  training pose;
* ``inside``: within every range (to ``tolerance``) and no farther from the training poses than
  any training pose is from its nearest neighbour (``nearest_limit``);
* ``clamp``: the joints held at the ends of the ranges. The methods evaluate their learned
  non-geometric corrections there (``phys``'s joint harmonics, the networks), so that outside
  the region a correction is held at the value it had at the edge instead of extrapolating;
  the geometry, and ``phys``'s gravity compliance (a physical law of the posture), are
  evaluated where the arm is. Fading the networks to their own geometry instead was measured
  and rejected: their geometric part is no calibration on its own (README, "Accuracy").

Units: rad inside; ``to_dict`` gives degrees (the model file's edge unit).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

TOLERANCE_DEG = 1.0     # a pose this close to a range's end is inside


@dataclass
class Region:
    """Per-joint ranges and training poses of a fit.

    Attributes
    ----------
    low, high : ndarray, shape (nj,)
        Smallest and largest training angle per joint, rad.
    joints : ndarray, shape (N, nj)
        The training poses, rad.
    nearest_limit : float
        Largest distance (rad) from a training pose to its nearest other training pose.
    """

    low: np.ndarray
    high: np.ndarray
    joints: np.ndarray
    nearest_limit: float

    @classmethod
    def fit(cls, joints: np.ndarray) -> "Region":
        """The region of training joints (N, nj) rad (N >= 1)."""
        q = np.asarray(joints, dtype=float)
        if q.ndim != 2 or not len(q):
            raise ValueError(f"region: expected training joints of shape (N, nj), N >= 1, got {q.shape}")
        limit = 0.0
        if len(q) > 1:
            distances, _ = cKDTree(q).query(q, k=2)
            limit = float(distances[:, 1].max())
        return cls(q.min(axis=0), q.max(axis=0), q.copy(), limit)

    def _tree(self) -> cKDTree:
        if getattr(self, "_kdtree", None) is None:
            self._kdtree = cKDTree(self.joints)
        return self._kdtree

    def excess(self, joints: np.ndarray) -> np.ndarray:
        """Distance (N,) rad beyond the per-joint ranges: max over joints, 0 inside the box."""
        q = np.asarray(joints, dtype=float)
        outside = np.maximum(self.low - q, 0.0) + np.maximum(q - self.high, 0.0)
        return outside.max(axis=1) if q.shape[1] else np.zeros(len(q))

    def nearest(self, joints: np.ndarray) -> np.ndarray:
        """Joint-space distance (N,) rad to the nearest training pose."""
        distances, _ = self._tree().query(np.asarray(joints, dtype=float))
        return np.asarray(distances, dtype=float)

    def inside(self, joints: np.ndarray, tolerance_deg: float = TOLERANCE_DEG) -> np.ndarray:
        """True (N,) where a pose is within every range (to ``tolerance_deg``) and no farther
        from the training poses than ``nearest_limit``."""
        q = np.asarray(joints, dtype=float)
        return (self.excess(q) <= np.radians(tolerance_deg)) & \
            (self.nearest(q) <= self.nearest_limit + 1e-12)

    def clamp(self, joints: np.ndarray) -> np.ndarray:
        """Joints (N, nj) held at the ends of the ranges."""
        return np.clip(np.asarray(joints, dtype=float), self.low, self.high)

    def flags(self, joints: np.ndarray) -> dict:
        """Per pose: ``in_region`` (bool), ``beyond_range_deg`` and ``nearest_pose_deg`` (N,)."""
        q = np.asarray(joints, dtype=float)
        return {"in_region": self.inside(q), "beyond_range_deg": np.degrees(self.excess(q)),
                "nearest_pose_deg": np.degrees(self.nearest(q))}

    def to_dict(self) -> dict:
        """``{"ranges_deg": [[low, high], ...], "nearest_limit_deg", "n_poses"}`` (JSON types)."""
        return {"ranges_deg": np.degrees(np.column_stack([self.low, self.high])).tolist(),
                "nearest_limit_deg": float(np.degrees(self.nearest_limit)), "n_poses": int(len(self.joints))}

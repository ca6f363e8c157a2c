"""The measurement data set: commanded joint angles with measured cable lengths, positions or poses.

A :class:`Dataset` holds ``N`` poses; joint angles in radians and lengths in millimetres. A
position data set may hold several targets (reflectors) per pose, side by side: ``K`` targets
give ``3 K`` columns ``x, y, z`` per target in ``targets`` order, so that a pose is one row and
any split keeps all its targets on one side. A ``pose`` data set (6-DoF tracker) holds the
position and the orientation: ``x, y, z`` (mm) and the nine entries of the rotation matrix
(row-major) times ``ORIENTATION_SCALE * orientation_weight``, so that a small rotation of
``theta`` degrees moves the row by about ``orientation_weight * theta`` "mm". The
``check_*`` helpers return validated read-only copies of its fields and of counts.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass, replace

import numpy as np

MEASUREMENT_COLUMNS = {"cable": ("L",), "position": ("x", "y", "z")}   # the one-target table's columns
MEASUREMENT_WIDTH = {"cable": 1, "position": 3, "pose": 12}             # values per target and row
SPLIT_VALUES = ("train", "test")
ORIENTATION_SCALE = np.degrees(1.0) / np.sqrt(2.0)   # |scale (R - R')|_F ~ theta in deg for small theta
DEFAULT_ORIENTATION_WEIGHT = 1.0                      # mm per degree of orientation residual
MAX_TARGETS = 32
MAX_TARGET_NAME = 200                                 # characters
READINGS_PER_TARGET = {"cable": 1, "position": 3, "pose": 6}   # independent readings per target and row


@dataclass(frozen=True, eq=False)
class Dataset:
    """Joint angles and the measurements taken at them.

    The arrays are stored as read-only float64 copies.

    Parameters
    ----------
    joints : array-like, shape (N, n_joints)
        Commanded joint angles, rad.
    measurements : array-like, shape (N, m)
        Measured values, mm: cable length ``L`` (m = 1), tool position ``x, y, z`` (m = 3, or
        3 K for K targets) or a pose (m = 12, see the module text).
    measurement : {'cable', 'position', 'pose'}
        Kind of measurement, see ``MEASUREMENT_WIDTH``.
    split : array-like of str, shape (N,), optional
        ``'train'`` or ``'test'`` per row; None when the data fixes no split.
    targets : sequence of str, optional
        Names of the K targets of a position data set (None: one unnamed target).
    orientation_weight : float
        mm per degree of the orientation columns of a pose data set (see the module text).
    source_rows : array-like of int, shape (N,), optional
        The source's 1-based data row (JSON: sample) where each row's pose starts, when the source
        has several rows per pose (a long CSV, JSON samples with a target); None when row i is the
        source's row i + 1. Checks name these rows (:meth:`source_row`).
    """

    joints: np.ndarray
    measurements: np.ndarray
    measurement: str
    split: np.ndarray | None = None
    targets: tuple | None = None
    orientation_weight: float = DEFAULT_ORIENTATION_WEIGHT
    source_rows: np.ndarray | None = None

    def __post_init__(self):
        measurement = check_measurement(self.measurement)
        joints = check_float_array("joints", self.joints, ("N", "n_joints"))
        targets = check_targets(self.targets, measurement)
        m = MEASUREMENT_WIDTH[measurement] * (1 if targets is None else len(targets))
        measurements = check_float_array("measurements", self.measurements, (len(joints), m))
        split = None if self.split is None else check_split(self.split, len(joints))
        weight = float(self.orientation_weight)
        if not np.isfinite(weight) or weight <= 0:
            raise ValueError(f"orientation_weight must be a positive number (mm per deg), got {weight!r}")
        object.__setattr__(self, "joints", joints)
        object.__setattr__(self, "measurements", measurements)
        object.__setattr__(self, "split", split)
        object.__setattr__(self, "targets", targets)
        object.__setattr__(self, "orientation_weight", weight)
        object.__setattr__(self, "source_rows", None if self.source_rows is None
                           else check_source_rows(self.source_rows, len(joints)))

    def __len__(self) -> int:
        return len(self.joints)

    def source_row(self, i: int) -> int:
        """The source's 1-based data row of row ``i`` (0-based): where its pose starts."""
        return int(i) + 1 if self.source_rows is None else int(self.source_rows[i])

    @property
    def rows_per_pose(self) -> int:
        """Rows of the source per row of the data set: the targets of a source with one row per
        target (``source_rows`` given), else 1."""
        return 1 if self.source_rows is None else self.n_targets

    @property
    def n_joints(self) -> int:
        """Number of joints (columns of ``joints``)."""
        return self.joints.shape[1]

    @property
    def dim(self) -> int:
        """Number of values per row: 1 for 'cable', 3 K for 'position', 12 for 'pose'."""
        return self.measurements.shape[1]

    @property
    def readings_per_row(self) -> int:
        """Independent readings a row gives: 1 cable length, 3 K coordinates, or 6 for a pose
        (3 coordinates and 3 orientation angles; its 9 matrix entries hold 3)."""
        return READINGS_PER_TARGET[self.measurement] * self.n_targets

    @property
    def n_targets(self) -> int:
        """Number of targets measured per pose (1 unless ``targets`` names several)."""
        return 1 if self.targets is None else len(self.targets)

    @property
    def target_names(self) -> tuple:
        """The targets' names; ``('tool',)`` for one unnamed target."""
        return ("tool",) if self.targets is None else self.targets

    def target(self, name: str) -> "Dataset":
        """The single-target position data set of target ``name`` (same rows and split)."""
        if name not in self.target_names:
            raise ValueError(f"target: unknown {name!r}; the data has {', '.join(self.target_names)}")
        k = self.target_names.index(name)
        return Dataset(self.joints, self.measurements[:, 3 * k:3 * k + 3], "position", self.split,
                       source_rows=self.source_rows)

    def points(self) -> np.ndarray:
        """Measured target positions, shape (N, K, 3) mm (position and pose data)."""
        if self.measurement == "cable":
            raise ValueError("a cable data set has no points")
        return self.measurements[:, :3 * self.n_targets].reshape(len(self), self.n_targets, 3) \
            if self.measurement == "position" else self.measurements[:, None, :3]

    def rotations(self) -> np.ndarray:
        """Measured orientations of a pose data set, shape (N, 3, 3)."""
        if self.measurement != "pose":
            raise ValueError(f"a {self.measurement} data set has no orientations")
        scale = ORIENTATION_SCALE * self.orientation_weight
        return self.measurements[:, 3:].reshape(len(self), 3, 3) / scale

    def with_orientation_weight(self, weight: float) -> "Dataset":
        """The same pose data with the orientation columns rescaled to ``weight`` mm per deg."""
        if self.measurement != "pose":
            return self
        values = self.measurements.copy()
        values[:, 3:] *= float(weight) / self.orientation_weight
        return replace(self, measurements=values, orientation_weight=float(weight))

    def subset(self, index) -> Dataset:
        """Return the rows selected by ``index``, keeping the split.

        Parameters
        ----------
        index : array-like of int, shape (k,), or of bool, shape (N,)
            Row numbers (0-based) or a row mask.

        Returns
        -------
        Dataset
            A new data set with the selected rows in the given order.
        """
        index = np.asarray(index)
        if index.dtype == bool:
            if index.shape != (len(self),):
                raise ValueError(f"a boolean index must have shape ({len(self)},), got {index.shape}")
        elif index.dtype.kind not in "iu" or index.ndim != 1:
            raise ValueError(
                f"index must be a 1-D integer array or a boolean mask of shape ({len(self)},), "
                f"got dtype {index.dtype} and shape {index.shape}"
            )
        split = None if self.split is None else self.split[index]
        rows = None if self.source_rows is None else self.source_rows[index]
        return replace(self, joints=self.joints[index], measurements=self.measurements[index], split=split,
                       source_rows=rows)


def check_float_array(name, value, shape, *, allow_inf=False):
    """Return ``value`` as a read-only float64 copy of the given shape.

    Parameters
    ----------
    name : str
        Name used in error messages.
    value : array-like
        Real numbers.
    shape : tuple of (int or str)
        Expected shape; a str entry (e.g. ``"N"``) is a free dimension named in messages.
    allow_inf : bool
        Accept ±inf (NaN is never accepted).

    Raises
    ------
    ValueError
        If ``value`` is not real, has another shape, or holds NaN (or inf).
    """
    array = np.asarray(value)
    expected = "(" + ", ".join(str(size) for size in shape) + ")"
    if array.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be a real array of shape {expected}, got dtype {array.dtype}")
    if array.ndim != len(shape) or any(
        isinstance(size, int) and size != got for size, got in zip(shape, array.shape)
    ):
        raise ValueError(f"{name} must have shape {expected}, got {array.shape}")
    bad = np.isnan(array) if allow_inf else ~np.isfinite(array)
    if bad.any():
        position = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{name} must be {'free of NaN' if allow_inf else 'finite'}; "
                         f"element {position} is {array[position]}")
    array = array.astype(np.float64)
    array.setflags(write=False)
    return array


def check_split(value, n):
    """Return ``value`` as a read-only str array of shape (n,) holding 'train' or 'test'."""
    split = np.asarray(value)
    if split.shape != (n,):
        raise ValueError(f"split must have shape ({n},), got {split.shape}")
    bad = np.flatnonzero(~np.isin(split, SPLIT_VALUES))
    if bad.size:
        raise ValueError(f"split must hold only 'train' or 'test'; element {bad[0]} is {split[bad[0]]!r}")
    split = split.astype("<U5")
    split.setflags(write=False)
    return split


def check_measurement(value):
    """Return ``value`` if it is a key of ``MEASUREMENT_WIDTH``, else raise ValueError."""
    if not isinstance(value, str) or value not in MEASUREMENT_WIDTH:
        raise ValueError(f"measurement must be 'cable', 'position' or 'pose', got {value!r}")
    return value


def check_source_rows(value, n):
    """Return ``value`` as a read-only int array of shape (n,) of positive row numbers."""
    rows = np.asarray(value)
    if rows.shape != (n,) or (n and (rows.dtype.kind not in "iu" or rows.min() < 1)):
        raise ValueError(f"source_rows must be {n} positive integers, got shape {rows.shape} and dtype {rows.dtype}")
    rows = rows.astype(np.int64)
    rows.setflags(write=False)
    return rows


def check_targets(value, measurement):
    """Return target names as a tuple of distinct non-empty str (None stays None).

    Several targets are a position data set's; one name is kept only if given."""
    if value is None:
        return None
    names = tuple(value) if not isinstance(value, str) else (value,)
    if not names or not all(isinstance(n, str) and n.strip() and len(n) <= MAX_TARGET_NAME for n in names):
        raise ValueError(f"targets must be non-empty names of at most {MAX_TARGET_NAME} characters, got {value!r}")
    if len(set(names)) != len(names):
        raise ValueError(f"targets must be distinct, got {list(names)}")
    if len(names) > MAX_TARGETS:
        raise ValueError(f"targets: at most {MAX_TARGETS}, got {len(names)}")
    if measurement != "position" and len(names) > 1:
        raise ValueError(f"several targets need position data, not {measurement}")
    return names


def check_count(name, value, minimum):
    """Return ``value`` if it is an int >= ``minimum``, else raise ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)

"""The measurement data set: commanded joint angles with measured cable lengths or positions.

A :class:`Dataset` holds ``N`` poses; joint angles in radians and lengths in millimetres. The
``check_*`` helpers return validated read-only copies of its fields and of counts.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

MEASUREMENT_COLUMNS = {"cable": ("L",), "position": ("x", "y", "z")}
SPLIT_VALUES = ("train", "test")


@dataclass(frozen=True, eq=False)
class Dataset:
    """Joint angles and the measurements taken at them.

    The arrays are stored as read-only float64 copies.

    Parameters
    ----------
    joints : array-like, shape (N, n_joints)
        Commanded joint angles, rad.
    measurements : array-like, shape (N, m)
        Measured values, mm: cable length ``L`` (m = 1) or tool position ``x, y, z`` (m = 3).
    measurement : {'cable', 'position'}
        Kind of measurement, see ``MEASUREMENT_COLUMNS``.
    split : array-like of str, shape (N,), optional
        ``'train'`` or ``'test'`` per row; None when the data fixes no split.
    """

    joints: np.ndarray
    measurements: np.ndarray
    measurement: str
    split: np.ndarray | None = None

    def __post_init__(self):
        measurement = check_measurement(self.measurement)
        joints = check_float_array("joints", self.joints, ("N", "n_joints"))
        m = len(MEASUREMENT_COLUMNS[measurement])
        measurements = check_float_array("measurements", self.measurements, (len(joints), m))
        split = None if self.split is None else check_split(self.split, len(joints))
        object.__setattr__(self, "joints", joints)
        object.__setattr__(self, "measurements", measurements)
        object.__setattr__(self, "split", split)

    def __len__(self) -> int:
        return len(self.joints)

    @property
    def n_joints(self) -> int:
        """Number of joints (columns of ``joints``)."""
        return self.joints.shape[1]

    @property
    def dim(self) -> int:
        """Number of values per measurement: 1 for 'cable', 3 for 'position'."""
        return self.measurements.shape[1]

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
        return Dataset(self.joints[index], self.measurements[index], self.measurement, split)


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
    """Return ``value`` if it is a key of ``MEASUREMENT_COLUMNS``, else raise ValueError."""
    if not isinstance(value, str) or value not in MEASUREMENT_COLUMNS:
        raise ValueError(f"measurement must be 'cable' or 'position', got {value!r}")
    return value


def check_count(name, value, minimum):
    """Return ``value`` if it is an int >= ``minimum``, else raise ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)

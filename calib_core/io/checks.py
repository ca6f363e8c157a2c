"""Checks that a data set suits a robot and an identification: joint limits, enough rows and
distinct poses, positive cable lengths, plausible units."""

from __future__ import annotations

import numpy as np

from calib_core.io.dataset import check_count, check_float_array
from calib_core.io.errors import DatasetError


def check_dataset(dataset, *, joint_limits=None, n_parameters=None, joint_names=None) -> None:
    """Check that a data set suits a robot and an identification.

    Parameters
    ----------
    dataset : Dataset
        Data to check.
    joint_limits : array-like, shape (n_joints, 2), optional
        ``[lower, upper]`` per joint, rad (±inf for an unlimited joint).
    n_parameters : int, optional
        Number of parameters to identify; the readings of the training rows (rows whose split
        is not 'test', or all rows without a split; ``readings_per_row`` readings per row: 1 cable
        length, 3 position coordinates per target, 6 for a 6-DoF pose) must be at least as many.
    joint_names : sequence of str, optional
        Column names used in messages, default ``q1 .. q{n_joints}``.

    Raises
    ------
    DatasetError
        If a joint angle lies outside its limits (naming the first such row and column), or
        there are too few training readings.
    ValueError
        If an argument has a wrong shape or value.
    """
    names = [f"q{j}" for j in range(1, dataset.n_joints + 1)] if joint_names is None else list(joint_names)
    if len(names) != dataset.n_joints:
        raise ValueError(f"joint_names must have {dataset.n_joints} names, got {len(names)}")
    if joint_limits is not None:
        _check_within_limits(dataset, _check_joint_limits(joint_limits, dataset.n_joints), names)
    if n_parameters is not None:
        _check_enough_rows(dataset, check_count("n_parameters", n_parameters, 0))


def _check_joint_limits(value, n_joints):
    """Return joint limits as a read-only float64 array of shape (n_joints, 2), rad.

    Raises
    ------
    ValueError
        If the shape differs, a limit is NaN, or a lower limit exceeds its upper limit.
    """
    limits = check_float_array("joint_limits", value, (n_joints, 2), allow_inf=True)
    bad = np.flatnonzero(limits[:, 0] > limits[:, 1])
    if bad.size:
        raise ValueError(f"joint_limits row {bad[0] + 1} has lower > upper: {limits[bad[0]].tolist()}")
    return limits


def _units(dataset, n: int) -> str:
    """``'3 row(s)'``, or for a source with a row per target ``'3 pose(s) of 3 rows each'``."""
    k = dataset.rows_per_pose
    return f"{n} row(s)" if k == 1 else f"{n} pose(s) of {k} rows each"


def _check_within_limits(dataset, limits, names):
    """Raise DatasetError naming the first source row (:meth:`Dataset.source_row`) and column of
    the joints (N, n_joints) rad outside ``limits``.

    Parameters
    ----------
    dataset : Dataset
        The data.
    limits : ndarray, shape (n_joints, 2)
        ``[lower, upper]`` per joint, rad.
    names : list of str
        Column names of the joints.
    """
    joints = dataset.joints
    outside = (joints < limits[:, 0]) | (joints > limits[:, 1])
    rows = np.flatnonzero(outside.any(axis=1))
    if rows.size == 0:
        return
    i = rows[0]
    j = np.flatnonzero(outside[i])[0]
    value, (lower, upper) = np.rad2deg(joints[i, j]), np.rad2deg(limits[j])
    excess = f"{lower - value:.3g} deg below" if value < lower else f"{value - upper:.3g} deg above"
    raise DatasetError(
        f"{value:.6g} deg is outside the robot's limits [{lower:.6g}, {upper:.6g}] deg "
        f"({excess} the limit; {_units(dataset, rows.size)} in all are outside the limits)",
        row=dataset.source_row(i),
        column=names[j],
    )


def rows_needed(n_parameters: int, dim: int) -> int:
    """Fewest rows (poses) whose ``dim`` readings each reach ``n_parameters`` readings."""
    return -(-int(n_parameters) // int(dim))


def readings_text(n_rows: int, dim: int, rows: str = "rows") -> str:
    """``'30 rows (90 readings, 3 per row)'`` or ``'96 rows (96 readings)'`` (``rows`` names them)."""
    return f"{n_rows} {rows} ({n_rows * dim} readings{f', {dim} per row' if dim > 1 else ''})"


def _check_enough_rows(dataset, n_parameters):
    """Raise DatasetError if the training rows give fewer readings than ``n_parameters``."""
    if dataset.split is None:
        n_train, note = len(dataset), ""
    else:
        n_train = int(np.count_nonzero(dataset.split != "test"))
        note = " (rows with split 'test' not counted)"
    per_row = dataset.readings_per_row
    if n_train * per_row < n_parameters:
        raise DatasetError(
            f"too few readings: {readings_text(n_train, per_row)} for training but {n_parameters} "
            f"parameters to identify; need at least {rows_needed(n_parameters, per_row)} training rows "
            f"({n_parameters} readings){note}"
        )


def check_measurement_values(dataset) -> None:
    """Raise DatasetError naming the first row with a cable length that is not positive (mm)."""
    if dataset.measurement != "cable" or not len(dataset):
        return
    bad = np.flatnonzero(dataset.measurements[:, 0] <= 0)
    if bad.size:
        i = int(bad[0])
        raise DatasetError(f"a cable length must be positive, got {dataset.measurements[i, 0]:g} mm "
                           f"({bad.size} row(s) in all)", row=dataset.source_row(i), column="L")


def check_distinct_poses(dataset, n_parameters: int) -> None:
    """Raise DatasetError when the distinct poses give fewer readings than ``n_parameters``.

    Repeated poses add no rank: 120 copies of one pose identify nothing, yet a fit on them
    reaches a training error of 0. A pose gives ``dataset.readings_per_row`` readings (1 cable
    length, 3 coordinates per target, 6 for a 6-DoF pose). The message names the first repeated
    row and its original.
    """
    per_row = dataset.readings_per_row
    unique, first, inverse = np.unique(dataset.joints, axis=0, return_index=True, return_inverse=True)
    if len(unique) * per_row >= n_parameters:
        return
    inverse = np.asarray(inverse).ravel()
    repeated = np.flatnonzero(first[inverse] != np.arange(len(dataset)))
    where = {}
    if repeated.size:
        i = int(repeated[0])
        where = {"row": dataset.source_row(i)}
        note = f"it repeats row {dataset.source_row(first[inverse[i]])}; "
    else:
        note = ""
    readings = f" ({len(unique) * per_row} readings)" if per_row > 1 else ""
    among = f"{len(dataset)} rows" if dataset.rows_per_pose == 1 else _units(dataset, len(dataset))
    raise DatasetError(f"{note}only {len(unique)} distinct pose(s){readings} among {among}, "
                       f"{rows_needed(n_parameters, per_row)} needed ({n_parameters} readings) to identify "
                       f"the parameters (the data has no rank)", **where)


def check_units(dataset, *, angle_unit: str, length_unit: str) -> None:
    """Raise DatasetError when the values do not look like their declared units.

    Joint angles of a calibration session span tens of degrees: all within +-pi in a file declared
    in degrees means radians. A cable length or a position under 10 mm everywhere in a file
    declared in mm means metres; over 100 m in a file declared in metres means mm. Positions are
    those of every target (a pose's orientation columns are no lengths).
    """
    if not len(dataset):
        return
    peak_rad = float(np.max(np.abs(dataset.joints)))
    if angle_unit == "deg" and np.degrees(peak_rad) <= np.pi + 1e-9 and np.degrees(np.ptp(dataset.joints)) > 0:
        raise DatasetError(f"every joint angle lies within +-{np.degrees(peak_rad):.3g}, inside +-pi: "
                           "the angles look like radians, not the declared degrees; give angle_unit=rad "
                           "(or confirm the units are intended)", column="q1..q6")
    if angle_unit == "rad" and peak_rad > 4 * np.pi:
        raise DatasetError(f"a joint angle of {peak_rad:.4g} rad is beyond 2 turns: the angles look like "
                           "degrees, not the declared radians; give angle_unit=deg "
                           "(or confirm the units are intended)", column="q1..q6")
    lengths = dataset.measurements if dataset.measurement == "cable" else dataset.points()
    peak_mm = float(np.max(np.abs(lengths)))
    columns = "L" if dataset.measurement == "cable" else "x,y,z"
    if length_unit == "mm" and peak_mm < 10.0:
        raise DatasetError(f"every measurement is under {peak_mm:.3g} mm: the lengths look like metres, not "
                           "the declared mm; give length_unit=m (or confirm the units are intended)",
                           column=columns)
    if length_unit == "m" and peak_mm > 1e5:
        raise DatasetError(f"a measurement of {peak_mm / 1000:.4g} m is beyond 100 m: the lengths look like "
                           "mm, not the declared metres; give length_unit=mm "
                           "(or confirm the units are intended)", column=columns)

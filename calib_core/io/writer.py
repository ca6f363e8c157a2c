"""Write a data set as CSV that :func:`~calib_core.io.csv_reader.read_csv` reads back."""

from __future__ import annotations

import csv
import os

import numpy as np

from calib_core.io.dataset import MEASUREMENT_COLUMNS
from calib_core.io.units import unit_scale


def write_csv(dataset, path_or_file, *, angle_unit="deg", length_unit="mm") -> None:
    """Write a data set as CSV that :func:`read_csv` reads back.

    Values are written with ``repr``, so they round-trip exactly in rad and mm (in deg or m to
    within about one unit in the last place).

    Parameters
    ----------
    dataset : Dataset
        Data to write; the header is ``q1..q{n_joints}``, the measurement columns, and ``split``
        when ``dataset.split`` is set.
    path_or_file : str, path-like or text file object
        Where to write; a file object should be opened with ``newline=""``.
    angle_unit : {'deg', 'rad'}
        Unit of the written joint angles.
    length_unit : {'mm', 'm'}
        Unit of the written measurements.
    """
    angle_scale = unit_scale("angle_unit", angle_unit)
    length_scale = unit_scale("length_unit", length_unit)
    header = [f"q{j}" for j in range(1, dataset.n_joints + 1)]
    header += MEASUREMENT_COLUMNS[dataset.measurement]
    values = np.hstack([dataset.joints / angle_scale, dataset.measurements / length_scale]).tolist()
    rows = [[repr(value) for value in row] for row in values]
    if dataset.split is not None:
        header.append("split")
        for row, split in zip(rows, dataset.split.tolist()):
            row.append(split)
    if isinstance(path_or_file, (str, os.PathLike)):
        with open(path_or_file, "w", newline="", encoding="utf-8") as file:
            _write_rows(file, header, rows)
    else:
        _write_rows(path_or_file, header, rows)


def _write_rows(file, header, rows):
    """Write the header and rows to an open text file."""
    writer = csv.writer(file, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)

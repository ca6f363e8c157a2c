"""Checking an uploaded measurement file against its robot before anything is stored."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass

from calib_core.calibrate import check_targets_setup
from calib_core.io.checks import (check_dataset, check_distinct_poses, check_measurement_values, check_units,
    readings_text, rows_needed)
from calib_core.io.dataset import Dataset
from calib_core.io.errors import DatasetError
from calib_core.io.read import read_dataset
from calib_core.io.split import training_rows
from calib_core.models.measurement import build_model
from calib_core.models.robots import RobotModel
from calib_core.runspec import DEFAULT_TEST_FRACTION, Setup, SpecError


class UploadError(ValueError):
    """A bad form field or file; ``str`` starts with the field's name."""


@dataclass(frozen=True)
class CheckedUpload:
    dataset: Dataset
    setup: Setup
    n_parameters: int          # candidates the setup identifies (the rank test may drop some)


def parse_setup(fields: dict) -> Setup:
    """The upload form's setup fields as the run specification's Setup (UploadError naming the field)."""
    try:
        return Setup.parse(fields)
    except SpecError as exc:
        raise UploadError(str(exc)) from None


def _declared_units(content: bytes, angle_unit: str | None, length_unit: str | None) -> tuple[str, str]:
    """The units the values are in: the form's, else a JSON document's own keys, else deg and mm."""
    meta = {}
    if (angle_unit is None or length_unit is None) and content.lstrip()[:1] == b"{":
        try:
            document = json.loads(content)
            meta = document if isinstance(document, dict) else {}
        except (ValueError, RecursionError):
            meta = {}
    angle = angle_unit or (meta.get("angle_unit") if meta.get("angle_unit") in ("deg", "rad") else "deg")
    length = length_unit or (meta.get("length_unit") if meta.get("length_unit") in ("mm", "m") else "mm")
    return angle, length


def min_rows(n_parameters: int, dim: int = 1, test_fraction: float = DEFAULT_TEST_FRACTION) -> int:
    """Fewest rows whose random split leaves training rows with ``n_parameters`` readings
    (``dim`` per row)."""
    need = rows_needed(n_parameters, dim)
    n = need
    while n - math.ceil(test_fraction * n) < need:
        n += 1
    return n


def check_tools(setup: Setup, dataset: Dataset) -> None:
    """UploadError naming ``tool`` / ``tools`` when the tool points do not fit the data's targets."""
    try:
        check_targets_setup(setup, dataset)
    except ValueError as exc:
        raise UploadError(str(exc)) from None


def read_upload(content: bytes, *, filename: str | None, robot: RobotModel, measurement: str | None,
                angle_unit: str | None, length_unit: str | None, setup: Setup,
                units_intended: bool = False) -> CheckedUpload:
    """The data set, checked against the robot and the setup before anything is stored.

    Checks: the file parses (row and column named), joint count and limits, cable lengths
    positive, units plausible (unless ``units_intended``), the tool points name the data's
    targets, enough distinct poses and enough training rows (with the default split, or the
    file's) for the parameters to identify.

    Raises
    ------
    UploadError
        ``"file: row 5 (line 6), column 'q3': not a number: 'abc'"``, ``"tools: no target named
        'SMR9'; ..."`` and the like.
    """
    units = {k: v for k, v in (("angle_unit", angle_unit), ("length_unit", length_unit)) if v}
    try:
        dataset = read_dataset(content, filename=filename, measurement=measurement,
                               n_joints=robot.n_joints, **units)
        check_measurement_values(dataset)
        if not units_intended:
            check_units(dataset, **dict(zip(("angle_unit", "length_unit"),
                                            _declared_units(content, angle_unit, length_unit))))
        check_dataset(dataset, joint_limits=robot.joint_limits)
        check_tools(setup, dataset)
        start = build_model(robot, dataset.measurement, dataset.joints, dataset.measurements,
                            tool=setup.tool_guess(), fit_tool=not setup.fix_tool, anchor=setup.anchor,
                            fix_anchor=setup.fix_anchor, fit_offset=setup.fit_offset, targets=dataset.targets,
                            orientation_weight=dataset.orientation_weight)
        n_parameters = int(start.mask.sum())
        n_train = training_rows(dataset)
        per_row = dataset.readings_per_row
        if n_train * per_row < n_parameters:
            how = ("its split column marks" if dataset.split is not None
                   else f"a test fraction of {DEFAULT_TEST_FRACTION} leaves")
            need = "" if dataset.split is not None else \
                f"; upload at least {min_rows(n_parameters, per_row)} rows"
            raise DatasetError(f"too few readings: {len(dataset)} rows, of which {how} "
                               f"{readings_text(n_train, per_row, 'training rows')}, but {n_parameters} "
                               f"parameters to identify{need}")
        check_distinct_poses(dataset, n_parameters)
    except UploadError:
        raise
    except RecursionError:
        raise UploadError("file: nested too deeply") from None
    except (DatasetError, ValueError, IndexError, ArithmeticError) as exc:
        raise UploadError(f"file: {exc}") from None
    return CheckedUpload(dataset, setup, n_parameters)

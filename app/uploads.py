"""Checking an uploaded measurement file against its robot before anything is stored."""
from __future__ import annotations

from calib_core.data import Dataset, DatasetError, check_dataset, read_dataset
from calib_core.identifiability import analyse
from calib_core.measurement import build_model
from calib_core.robots import RobotModel


class UploadError(ValueError):
    """A bad form field or file; ``str`` starts with the field's name."""


def parse_triple(field: str, text: str | None) -> list[float] | None:
    """``"x,y,z"`` (mm) -> [x, y, z]; empty -> None."""
    if text is None or not text.strip():
        return None
    parts = text.split(",")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise UploadError(f"{field}: expected 'x,y,z' in mm, got {text!r}") from None
    if len(values) != 3 or not all(abs(v) < float("inf") for v in values):
        raise UploadError(f"{field}: expected three finite numbers 'x,y,z' in mm, got {text!r}")
    return values


def read_upload(content: bytes, *, filename: str | None, robot: RobotModel, measurement: str | None,
                angle_unit: str | None, length_unit: str | None, anchor: list[float] | None,
                tool: list[float] | None, fix_anchor: bool, fix_tool: bool, fit_offset: bool) -> Dataset:
    """The data set, checked against the robot (joint count, limits, enough rows to identify).

    Raises
    ------
    UploadError
        ``"file: row 5 (line 6), column 'q3': not a number: 'abc'"`` and the like.
    """
    units = {k: v for k, v in (("angle_unit", angle_unit), ("length_unit", length_unit)) if v}
    try:
        dataset = read_dataset(content, filename=filename, measurement=measurement,
                               n_joints=robot.n_joints, **units)
        start = build_model(robot, dataset.measurement, dataset.joints, dataset.measurements, tool=tool,
                            fit_tool=not fix_tool, anchor=anchor, fix_anchor=fix_anchor,
                            fit_offset=fit_offset)
        rank = analyse(start, dataset.joints).rank
        # with too few rows the rank is limited by the rows: ask for one row per candidate then
        limited = len(dataset) <= rank
        check_dataset(dataset, joint_limits=robot.joint_limits,
                      n_parameters=int(start.mask.sum()) if limited else rank)
    except (DatasetError, ValueError, IndexError, ArithmeticError) as exc:
        raise UploadError(f"file: {exc}") from None
    if fix_anchor and anchor is None:
        raise UploadError("fix_anchor: true needs an anchor 'x,y,z'")
    return dataset

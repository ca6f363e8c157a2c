"""What a position-only calibration gives on 6-DoF (pose) data, as the baseline of a pose fit.

A position-only fit sees the pose rows' ``x, y, z`` alone (:func:`position_part`). It knows nothing
of the measured frame's rotation in the flange frame, so for a fair orientation figure that frame
is fitted afterwards (:func:`with_tool_frame`): the position fit's geometry, tool point and
tracker frame held fixed, only ``tool_rx..rz`` fitted by LM on the training orientations. The
orientation errors of that model on the test poses are the position-only fit's
(:func:`position_only_orientation_errors`).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from calib_core.analysis import metrics
from calib_core.calibrate import CalibrationRun
from calib_core.io.dataset import ORIENTATION_SCALE, Dataset
from calib_core.methods.lm import LevenbergMarquardt
from calib_core.models.measurement import CalibrationModel, build_model


def position_part(data: Dataset) -> Dataset:
    """The position columns of a pose data set (N, 3) mm as a position data set, same split."""
    if data.measurement != "pose":
        raise ValueError(f"position_part: needs pose data, got {data.measurement}")
    return Dataset(data.joints, data.measurements[:, :3], "position", data.split)


def with_tool_frame(position: CalibrationModel, train: Dataset) -> CalibrationModel:
    """A pose model with a fitted position model's geometry, tool point and tracker frame, and
    the tool frame (``tool_rx..rz``, the only free parameters) fitted by LM on ``train`` (pose rows)."""
    start = build_model(position.robot, "pose", train.joints, train.measurements, tool=position.tools[0],
                        orientation_weight=train.orientation_weight)
    values = start.values.copy()
    n_kin = start.n_kin
    values[:n_kin + 3] = position.values[:n_kin + 3]
    values[-6:] = position.values[-6:]
    model = replace(start, values=values, base2tracker=position.base2tracker)
    return LevenbergMarquardt().fit(train, model.with_mask(model.params.group_mask("tool_rotation"))).model_


def position_only_orientation_errors(position_run: CalibrationRun, data: Dataset) -> np.ndarray:
    """Orientation errors (n_test,) deg on the test poses of a position-only run of
    ``position_part(data)``: its model with the tool frame fitted on the training poses of ``data``."""
    p = position_run.prepared
    train, test = data.subset(p.train_index), data.subset(p.test_index)
    model = with_tool_frame(position_run.calibrator.model_, train)
    return metrics.orientation_errors(test.measurements, model.predict(None, test.joints),
                                      ORIENTATION_SCALE * test.orientation_weight)


SEPARATION_FACTOR = 10.0    # sd ratio at which position data count as not separating a parameter


def orientation_related(pose_run: CalibrationRun, position_run: CalibrationRun) -> list[str]:
    """The parameters a pose fit owes to the orientation data: the tool frame and tracker
    rotations, and the kinematic parameters whose sd in the position-only run is at least
    ``SEPARATION_FACTOR`` times the pose run's (or that it drops)."""
    pose = {row["name"]: row["std"] for row in pose_run.parameters()}
    position = {row["name"]: row["std"] for row in position_run.parameters()}
    kinematic = set(pose_run.prepared.model.robot.parameter_names)
    return [name for name, sd in pose.items()
            if name.startswith(("tool_r", "tracker_r"))
            or name in kinematic and (name not in position or position[name] >= SEPARATION_FACTOR * sd)]

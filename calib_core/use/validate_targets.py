"""What a multi-target or pose model predicts on a session, for :func:`validate.validate`.

Per part (the model, its geometric part, the nominal robot) every session target's point in the
session's tracker frame and, when the session gives an orientation (pose rows, or three or more
targets), the flange orientation error. The tracker frame is registered on every target's point
at once (6 DoF; a pose's orientation is left out of the fit) or, with ``keep_frame``, the stored
one is kept; the nominal robot's is always registered. The session may hold any of the model's
targets (by name); the orientation of three or more targets is the rigid (Kabsch) fit of their
points (:func:`metrics.frame_errors`), a pose's the angle between measured and predicted frames.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib_core.analysis import metrics
from calib_core.io.dataset import Dataset
from calib_core.io.errors import DatasetError
from calib_core.models.kinematics import forward_frames, forward_tools
from calib_core.use.model_file import CalibratedModel
from calib_core.use.registration import frame_change, register_frame

PARTS = ("after", "geometric", "nominal")


@dataclass
class TargetPredictions:
    """Predictions of a session's targets by each part.

    Attributes
    ----------
    names : tuple of str
        The session's targets (its column order).
    points : dict
        part -> predicted points (N, K, 3) mm, session tracker frame (``PARTS``).
    orientation : dict or None
        part -> flange orientation errors (N,) deg; None when the session gives no orientation.
    registration : dict
        ``{"what", "mode", "dof", "residual_rmse_mm", "change"}`` as for one target.
    """

    names: tuple
    points: dict
    orientation: dict | None
    registration: dict


def check_targets(model: CalibratedModel, data: Dataset) -> list[int]:
    """The model's column of each session target; DatasetError naming an unknown one."""
    unknown = [n for n in data.target_names if n not in model.targets]
    if unknown:
        raise DatasetError(f"targets: the model has no target {unknown[0]!r}; it was calibrated on "
                           f"{', '.join(model.targets)} (name the session's targets so, e.g. --smr all)")
    return [model.targets.index(n) for n in data.target_names]


def predict_targets(model: CalibratedModel, data: Dataset, keep_frame: bool) -> TargetPredictions:
    """Each part's points of ``data``'s targets and flange orientation errors (see the module text)."""
    columns = check_targets(model, data)
    q = data.joints
    nominal = model.nominal_model()
    k = nominal.n_kin
    base = {"after": model.target_positions(q), "geometric": model.target_positions(q, geometric=True),
            "nominal": forward_tools(nominal.chain, nominal.values[:k], q, nominal.tools)[1]}
    base = {part: p[:, columns] for part, p in base.items()}
    if not np.all(np.isfinite(base["after"])):
        raise ValueError("the model's prediction is not finite on this data")
    measured = data.points()
    flat = measured.reshape(-1, 3)
    stored_M, stored_t = model.base2tracker()
    nominal_frame = register_frame(base["nominal"].reshape(-1, 3), flat)
    if keep_frame:
        frames = {"after": (stored_M, stored_t), "geometric": (stored_M, stored_t)}
        registration = {"what": "tracker frame", "mode": "kept", "residual_rmse_mm": None, "change": None}
    else:
        frame = register_frame(base["after"].reshape(-1, 3), flat)
        frames = {"after": (frame.M, frame.t), "geometric": (frame.M, frame.t)}
        registration = {"what": "tracker frame", "mode": "registered", "dof": 6, "residual_rmse_mm": frame.rmse,
                        "change": frame_change(stored_M, stored_t, frame.M, frame.t)}
    frames["nominal"] = (nominal_frame.M, nominal_frame.t)
    points = {part: base[part] @ frames[part][0].T + frames[part][1] for part in PARTS}
    return TargetPredictions(data.target_names, points, _orientation(model, data, points, frames), registration)


def _orientation(model: CalibratedModel, data: Dataset, points: dict, frames: dict) -> dict | None:
    """part -> flange orientation errors (N,) deg, or None without an orientation in the session."""
    if data.measurement == "pose":
        q, g, nominal = data.joints, model.geometry, model.nominal_model()
        flange = {"after": model.flange_poses(q)[:, :3, :3],
                  "geometric": forward_frames(g.chain, model.kinematics, q)[:, :3, :3],
                  "nominal": forward_frames(nominal.chain, nominal.values[:nominal.n_kin], q)[:, :3, :3]}
        tool = {"after": g.tool_rotation, "geometric": g.tool_rotation, "nominal": nominal.tool_rotation}
        measured = data.rotations()
        return {part: metrics.rotation_angles(np.swapaxes(frames[part][0] @ flange[part] @ tool[part], -1, -2)
                                              @ measured) for part in PARTS}
    if data.n_targets >= 3:
        return {part: metrics.frame_errors(data.points(), points[part]) for part in PARTS}
    return None


__all__ = ["TargetPredictions", "predict_targets", "check_targets", "PARTS"]

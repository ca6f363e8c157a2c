"""Score a stored calibration on another measurement session (same robot), the sensor re-registered.

A tracker set up again measures in another frame; that is the session's business, not the
robot's. So for 3-D data the tracker frame is registered on the session by default (6 DoF, the
calibrated robot untouched: a Kabsch start, then LM over the frame on the model's full tool
points, :mod:`calib_core.use.registration`), and the residual of that fit and the frame change
(rotation deg, translation mm, from the stored frame) are reported; ``keep_frame`` keeps the
stored frame. For cable data the anchor (and the zero offset, when it was fitted) are registered
only when the session says the sensor moved (``sensor_moved``); the model's length corrections
are kept as they are.

Beside the model: its geometric part alone (in the same registered frame) and the nominal robot
(nominal kinematics with the tool fitted on the training rows, :meth:`CalibratedModel.nominal_model`)
with its own frame, or anchor and offset, registered on this session: the "before" a figure is
read against. Metrics are those of a calibration (RMSE, Std (mean abs), Max, sd in mm) over all
points and, when the data has a split column, per split; with the stored set-up kept, validating
on a run's own training file gives back its "after" metrics. Warnings: poses that repeat the
model's training poses (every joint within ``repeat_tolerance_deg``) measure repeatability rather
than accuracy, and a session holding the training poses is the training session itself. Per point:
the errors (signed residual for cable data, Euclidean distance for 3-D data) and, for 3-D data,
dx, dy, dz (measured - predicted, the session's tracker frame).

A multi-target or pose model (:mod:`calib_core.use.validate_targets`): the tracker frame is
registered on every target's point at once; the metrics are pooled over every target's reading,
``targets`` has each target's (``{name: {"metrics", "geometric_metrics", "nominal_metrics"}}``) and
``orientation`` the flange orientation error (deg; pose rows, or three or more targets; else
None) of the three parts; a point's ``after``, ``geometric`` and ``nominal`` are the RMS over its
targets, ``targets`` each one's, ``orientation`` its angles, and ``dx, dy, dz`` the first target's.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from calib_core.analysis import metrics
from calib_core.io.checks import check_dataset
from calib_core.io.dataset import Dataset
from calib_core.io.errors import DatasetError
from calib_core.jsonable import jsonable
from calib_core.models.kinematics import forward
from calib_core.use.model_file import CalibratedModel
from calib_core.use.registration import frame_change, register_anchor, register_frame
from calib_core.use.validate_targets import PARTS, predict_targets

REPEAT_TOLERANCE_DEG = 0.05        # commanded joints this close are the same pose again
TRAINING_SESSION_SHARE = 0.95      # a session holding this share of the training poses is that session


def _repeats(model: CalibratedModel, joints: np.ndarray, tolerance_deg: float) -> dict | None:
    """How many poses repeat a training pose, and how many training poses the session holds."""
    if model.region is None:
        return None
    training = model.region["training_joints"]
    tol = np.radians(tolerance_deg)
    d_session, _ = cKDTree(training).query(joints, p=np.inf, distance_upper_bound=tol)
    d_training, _ = cKDTree(joints).query(training, p=np.inf, distance_upper_bound=tol)
    return {"n_repeated": int(np.count_nonzero(np.isfinite(d_session))), "n_points": len(joints),
            "training_poses_in_session": int(np.count_nonzero(np.isfinite(d_training))),
            "n_training": len(training), "tolerance_deg": tolerance_deg}


def _warnings(repeats: dict | None, same_session: bool, outside: int | None = None) -> list[str]:
    out = []
    if outside:
        out.append(f"{outside} {'pose lies' if outside == 1 else 'poses lie'} outside the calibrated region (a joint beyond its training range, or "
                   "farther from every training pose than the training poses are from each other): there the "
                   "model extrapolates")
    if same_session:
        out.append("this is the model's own training session: the figures are not a validation")
    if repeats is None:
        out.append("the model file holds no training joints (written before ArmCal stored them): "
                   "repeated training poses are not checked")
        return out
    share = repeats["training_poses_in_session"] / max(repeats["n_training"], 1)
    if not same_session and share >= TRAINING_SESSION_SHARE:
        out.append(f"this looks like the training session itself: it holds {repeats['training_poses_in_session']} "
                   f"of the model's {repeats['n_training']} training poses")
    if repeats["n_repeated"]:
        out.append(f"{repeats['n_repeated']} of {repeats['n_points']} poses repeat training poses (every joint "
                   f"within {repeats['tolerance_deg']:g} deg): on them the figures measure repeatability, "
                   f"not accuracy away from the training poses")
    return out


def _position(model, data, stored, points, geo_points, nominal_points, keep_frame):
    M, t = model.base2tracker()
    nominal = register_frame(nominal_points, data.measurements)
    if keep_frame:
        registration = {"what": "tracker frame", "mode": "kept", "residual_rmse_mm": None, "change": None}
        return stored, model.predict_geometric(data.joints), nominal.apply(nominal_points), registration
    frame = register_frame(points, data.measurements)
    registration = {"what": "tracker frame", "mode": "registered", "dof": 6, "residual_rmse_mm": frame.rmse,
                    "change": frame_change(M, t, frame.M, frame.t)}
    return frame.apply(points), frame.apply(geo_points), nominal.apply(nominal_points), registration


def _cable(model, data, stored, points, geo_points, nominal_points, sensor_moved):
    g, k = model.geometry, model.geometry.n_kin
    anchor0, offset0, fit_offset = g.values[k + 3:k + 6], float(g.values[k + 6]), bool(g.mask[k + 6])
    lengths = data.measurements[:, 0]
    nom = model.nominal_model().values
    nominal = register_anchor(nominal_points, lengths, nom[k + 3:k + 6], float(nom[k + 6]), fit_offset=fit_offset)
    if not sensor_moved:
        registration = {"what": "cable anchor and offset", "mode": "kept", "residual_rmse_mm": None, "change": None}
        return stored, model.predict_geometric(data.joints), nominal.lengths(nominal_points), registration
    # the model's correction of the lengths, kept as it is with the new anchor
    correction = stored[:, 0] - (np.linalg.norm(points - anchor0, axis=1) + offset0)
    fit = register_anchor(points, lengths, anchor0, offset0, fit_offset=fit_offset, correction=correction)
    shift = fit.anchor - anchor0
    registration = {"what": "cable anchor and offset" if fit_offset else "cable anchor", "mode": "registered",
                    "dof": 4 if fit_offset else 3, "residual_rmse_mm": fit.rmse,
                    "change": {"anchor_mm": shift.tolist(), "anchor_norm_mm": float(np.linalg.norm(shift)),
                               "offset_mm": fit.offset - offset0}}
    return fit.lengths(points, correction), fit.lengths(geo_points), nominal.lengths(nominal_points), registration


def validate(model: CalibratedModel, data: Dataset, *, keep_frame: bool = False, sensor_moved: bool = False,
             same_session: bool = False, repeat_tolerance_deg: float = REPEAT_TOLERANCE_DEG) -> dict:
    """The validation report (JSON types).

    Parameters
    ----------
    keep_frame : bool
        3-D data: keep the stored tracker frame instead of registering it on ``data``.
    sensor_moved : bool
        Cable data: register the anchor (and fitted offset) on ``data``.
    same_session : bool
        The caller knows ``data`` is the model's training session (warned).

    Returns
    -------
    dict
        ``{"algorithm", "robot", "measurement", "n_points", "metrics": {"all"|"train"|"test": M},
        "geometric_metrics", "baseline": {"name", "metrics"}, "registration": {"what", "mode",
        "residual_rmse_mm", "change"}, "repeats", "out_of_region", "warnings", "calibration_metrics",
        "points"}`` (``out_of_region``: poses outside the calibrated region, None for an older file
        without it; each point says ``in_region``).
    """
    if data.measurement != model.measurement:
        raise DatasetError(f"measurement: the model was calibrated on {model.measurement} data, "
                           f"the file has {data.measurement} data")
    if data.n_joints != model.robot.n_joints:
        raise DatasetError(f"the data has {data.n_joints} joint columns but {model.robot.key} has "
                           f"{model.robot.n_joints} joints")
    check_dataset(data, joint_limits=model.robot.joint_limits)
    needed = 3 if data.measurement == "position" else 4
    if len(data) < needed:
        raise DatasetError(f"the session has {len(data)} point(s); registering the "
                           f"{'tracker frame' if needed == 3 else 'cable anchor and offset'} of the nominal "
                           f"baseline needs at least {needed}")
    if len(model.targets) > 1 or model.measurement == "pose":
        return _validate_targets(model, data, keep_frame, same_session, repeat_tolerance_deg)
    q = data.joints
    points, geo_points = model.tool_positions(q), model.tool_positions_geometric(q)
    nominal = model.nominal_model()
    k = nominal.n_kin
    nominal_points = forward(nominal.chain, nominal.values[:k], q, nominal.values[k:k + 3])
    stored = model.predict(q)
    if not (np.all(np.isfinite(points)) and np.all(np.isfinite(stored))):
        raise ValueError("the model's prediction is not finite on this data")
    if data.measurement == "position":
        pred, geo, nom, registration = _position(model, data, stored, points, geo_points, nominal_points, keep_frame)
    else:
        pred, geo, nom, registration = _cable(model, data, stored, points, geo_points, nominal_points, sensor_moved)
    err, err_geo, err_nom = (metrics.point_errors(data.measurements, p) for p in (pred, geo, nom))
    groups = _groups(data)
    diff = data.measurements - pred
    inside = model.in_region(q)
    points_out = []
    for i in range(len(data)):
        row = {"index": i, "split": None if data.split is None else str(data.split[i]),
               "after": float(err[i]), "geometric": float(err_geo[i]), "nominal": float(err_nom[i]),
               "in_region": None if inside is None else bool(inside[i])}
        if data.dim == 3:
            row.update(dx=float(diff[i, 0]), dy=float(diff[i, 1]), dz=float(diff[i, 2]))
        points_out.append(row)
    repeats = _repeats(model, q, repeat_tolerance_deg)
    summary = lambda e: {name: metrics.summarize(e[idx]) for name, idx in groups.items()}  # noqa: E731
    return jsonable({
        "algorithm": model.document.get("algorithm"), "robot": model.robot.key,
        "measurement": model.measurement, "n_points": len(data),
        "metrics": summary(err), "geometric_metrics": summary(err_geo),
        "baseline": {"name": "nominal robot, its own set-up registered on this session", "metrics": summary(err_nom)},
        "registration": registration, "repeats": repeats,
        "out_of_region": None if inside is None else int((~inside).sum()),
        "warnings": _warnings(repeats, same_session, None if inside is None else int((~inside).sum())),
        "calibration_metrics": model.metrics.get("after"),
        "points": points_out,
    })


def _groups(data: Dataset) -> dict:
    """``all`` and, with a split column, ``train`` and ``test``: row indices."""
    groups = {"all": np.arange(len(data))}
    if data.split is not None:
        for split in ("train", "test"):
            groups[split] = np.flatnonzero(np.asarray(data.split) == split)
    return groups


def _validate_targets(model: CalibratedModel, data: Dataset, keep_frame: bool, same_session: bool,
                      repeat_tolerance_deg: float) -> dict:
    """The report of a multi-target or pose model (see the module text)."""
    pred = predict_targets(model, data, keep_frame)
    measured = data.points()
    errors = {part: np.linalg.norm(measured - p, axis=2) for part, p in pred.points.items()}   # (N, K)
    groups = _groups(data)
    pooled = lambda e: {g: metrics.summarize(np.ravel(e[idx])) for g, idx in groups.items()}  # noqa: E731
    parts = lambda by_part, f: {"metrics": f(by_part["after"]), "geometric_metrics": f(by_part["geometric"]),  # noqa: E731
                                "nominal_metrics": f(by_part["nominal"])}
    orientation = None if pred.orientation is None else parts(pred.orientation, pooled)
    inside = model.in_region(data.joints)
    diff = measured[:, 0] - pred.points["after"][:, 0]
    rms = {part: metrics.pose_errors(e) for part, e in errors.items()}
    rows = []
    for i in range(len(data)):
        row = {"index": i, "split": None if data.split is None else str(data.split[i]),
               **{part: float(rms[part][i]) for part in PARTS},
               "in_region": None if inside is None else bool(inside[i]),
               "dx": float(diff[i, 0]), "dy": float(diff[i, 1]), "dz": float(diff[i, 2]),
               "targets": {name: {part: float(errors[part][i, k]) for part in PARTS}
                           for k, name in enumerate(pred.names)}}
        if pred.orientation is not None:
            row["orientation"] = {part: float(pred.orientation[part][i]) for part in PARTS}
        rows.append(row)
    repeats = _repeats(model, data.joints, repeat_tolerance_deg)
    outside = None if inside is None else int((~inside).sum())
    return jsonable({
        "algorithm": model.document.get("algorithm"), "robot": model.robot.key,
        "measurement": model.measurement, "n_points": len(data),
        "metrics": pooled(errors["after"]), "geometric_metrics": pooled(errors["geometric"]),
        "baseline": {"name": "nominal robot, its own set-up registered on this session",
                     "metrics": pooled(errors["nominal"])},
        "targets": {name: parts({p: e[:, [k]] for p, e in errors.items()}, pooled)
                    for k, name in enumerate(pred.names)},
        "orientation": orientation,
        "registration": pred.registration, "repeats": repeats, "out_of_region": outside,
        "warnings": _warnings(repeats, same_session, outside),
        "calibration_metrics": model.metrics.get("after"),
        "points": rows,
    })


def text_table(header: list[str], rows: list[list[str]], right: set[int]) -> list[str]:
    """Lines of a table whose columns are as wide as their widest cell, two spaces apart;
    the columns in ``right`` right-aligned."""
    widths = [max(len(str(r[c])) for r in [header, *rows]) for c in range(len(header))]
    cell = lambda v, c: str(v).rjust(widths[c]) if c in right else str(v).ljust(widths[c])  # noqa: E731
    return ["  ".join(cell(v, c) for c, v in enumerate(r)).rstrip() for r in [header, *rows]]


def format_validation(report: dict) -> str:
    """Readable text of a validation: set-up, the table (model, geometric part, nominal robot), warnings."""
    lines = [f"{report['algorithm']} model on {report['n_points']} points ({report['measurement']})"]
    reg = report.get("registration")
    if reg and reg["mode"] == "registered":
        c = reg["change"]
        change = (f"rotation {c['rotation_deg']:.4f} deg, translation {c['translation_norm_mm']:.4f} mm "
                  f"({', '.join(f'{v:.3f}' for v in c['translation_mm'])})" if "rotation_deg" in c else
                  f"anchor moved {c['anchor_norm_mm']:.4f} mm ({', '.join(f'{v:.3f}' for v in c['anchor_mm'])}), "
                  f"offset {c['offset_mm']:+.4f} mm")
        lines.append(f"{reg['what']} registered on this session ({reg['dof']} DoF, the calibrated robot untouched): "
                     f"residual RMSE {reg['residual_rmse_mm']:.4f} mm; change from the stored set-up: {change}")
    elif reg:
        lines.append(f"{reg['what']}: the stored set-up is kept")
    fmt = lambda v: "-" if v is None else f"{v:.4f}"  # noqa: E731
    parts = [("model", report["metrics"]), ("geometric", report["geometric_metrics"])]
    if report.get("baseline"):
        parts.append(("nominal", report["baseline"]["metrics"]))
    parts += [(f"{name} {part}", by_part[key]) for name, by_part in (report.get("targets") or {}).items()
              for part, key in (("model", "metrics"), ("nominal", "nominal_metrics"))]
    rows = [[part, split] + [fmt(m[k]) for k in ("rmse", "mean_abs", "max", "sd")]
            for part, by_split in parts for split, m in by_split.items()]
    lines += [""] + text_table(["part", "split", "RMSE", "Std*", "Max", "sd"], rows, right={2, 3, 4, 5})
    lines.append("(mm) * Std is the paper's name for the mean absolute error; sd is the standard deviation.")
    if report.get("orientation"):
        o = report["orientation"]
        rows = [[part, split] + [fmt(m[k]) for k in ("rmse", "mean_abs", "max", "sd")]
                for part, key in (("model", "metrics"), ("geometric", "geometric_metrics"), ("nominal", "nominal_metrics"))
                for split, m in o[key].items()]
        lines += ["", "flange orientation error (deg):"] + text_table(["part", "split", "RMSE", "Std*", "Max", "sd"],
                                                                       rows, right={2, 3, 4, 5})
    if report.get("baseline"):
        lines.append(f"nominal: {report['baseline']['name']}")
    lines += [f"warning: {w}" for w in report.get("warnings", [])]
    return "\n".join(lines)


__all__ = ["validate", "format_validation", "text_table", "REPEAT_TOLERANCE_DEG"]

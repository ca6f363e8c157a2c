"""Downloads of a finished job: the calibrated model and the per-point residuals."""
from __future__ import annotations

import copy
import csv
import io
import json
import re

import numpy as np

from calib_core.io.dataset import ORIENTATION_SCALE, Dataset
from calib_core.io.writer import write_csv
from calib_core.methods import calibrator_class

from .models import CalibrationJob, CalibrationResult

_KINEMATIC = re.compile(r"^(a|d|theta|alpha|beta)(\d+)$")
_TOOL = re.compile(r"^tool_([xyz])(?:\[(.+)\])?$")          # tool_x, tool_x[SMR1]


def calibrated_model(job: CalibrationJob, result: CalibrationResult) -> dict:
    """``robot``: a model file (mm, deg) with the estimates, readable by ``parse_robot`` (its
    ``tool`` the first target's point); ``tools``: every target's tool point (mm, flange frame);
    ``parameters``: every parameter with nominal, estimate, std and whether it was identified."""
    robot = job.session.robot
    spec = copy.deepcopy(robot.spec)
    spec["key"] = f"{robot.key}_job{job.id}"
    spec["name"] = f"{robot.name} calibrated by job {job.id} ({job.algorithm})"
    tools: dict[str, list[float]] = {}
    for row in result.model_table:
        match = _KINEMATIC.match(row["name"])
        tool = _TOOL.match(row["name"])
        if match and row["group"] == "kinematic":
            spec["joints"][int(match.group(2)) - 1][match.group(1)] = row["estimate"]
        elif tool and row["group"] == "tool":
            point = tools.setdefault(tool.group(2) or "tool", list(spec.get("tool", [0.0, 0.0, 0.0])))
            point["xyz".index(tool.group(1))] = row["estimate"]
    spec["tool"] = next(iter(tools.values()), list(spec.get("tool", [0.0, 0.0, 0.0])))
    kind = calibrator_class(job.algorithm).kind
    note = ("The calibrated geometry only. " + (
        f"{job.algorithm} is {'an' if kind[:1] in 'aeiou' else 'a'} {kind} method: its non-geometric "
        "correction is NOT in this file; "
        if kind != "geometric" else "") + f"the whole model is GET /api/v1/jobs/{job.id}/model.")
    return {"job_id": job.id, "algorithm": job.algorithm, "session_id": job.session_id,
            "robot": spec, "tools": tools, "parameters": result.model_table, "note": note}


def _csv(header: list[str], rows) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return out.getvalue()


def parameters_csv(table: list[dict]) -> str:
    """The DH table and setup unknowns: name, group, unit, nominal, estimate, std, identified."""
    header = ["name", "group", "unit", "nominal", "estimate", "std", "identified"]
    return _csv(header, ([r[k] if r[k] is not None else "" for k in header] for r in table))


def residuals_csv(points: list[dict]) -> str:
    """index, split, error_before_mm, error_after_mm per data point (several targets: the RMS over
    the pose's targets); for 3-D data also dx_mm, dy_mm, dz_mm (measured - predicted after
    calibration, tracker frame, the first target's); for several targets
    ``error_before_mm[NAME]``, ``error_after_mm[NAME]`` per target; with an orientation
    ``orientation_before_deg``, ``orientation_after_deg``."""
    first = points[0] if points else {}
    vectors = "dx" in first
    targets = list(first.get("targets") or ())
    angles = "orientation_after" in first
    header = (["index", "split", "error_before_mm", "error_after_mm"] + (["dx_mm", "dy_mm", "dz_mm"] if vectors else [])
              + [f"error_{stage}_mm[{t}]" for t in targets for stage in ("before", "after")]
              + (["orientation_before_deg", "orientation_after_deg"] if angles else []))
    return _csv(header, ([p["index"], p["split"], p["before"], p["after"]] +
                         ([p["dx"], p["dy"], p["dz"]] if vectors else []) +
                         [p["targets"][t][stage] for t in targets for stage in ("before", "after")] +
                         ([p["orientation_before"], p["orientation_after"]] if angles else []) for p in points))


def model_download(job: CalibrationJob, document: dict) -> dict:
    """The stored model file with the job it came from."""
    return {**document, "job_id": job.id, "session_id": job.session_id}


MODEL_FORMATS = {"urdf": ("application/xml", "urdf"), "dh-csv": ("text/csv", "csv"),
                 "model": ("application/json", "json")}


TEMPLATE_JOINTS = [[0, 0, 0, 0, 30, 0], [20, -10, 15, 30, -45, 60], [-35, 25, -20, -60, 50, -90]]   # deg


def targets_template() -> str:
    """A long CSV template (``q1..q6, target, x, y, z, split``): three poses, two targets (mm, deg)."""
    points = [[2874.1, 150.2, 180.4, 2950.3, 120.8, 215.0], [2701.6, 321.9, 402.8, 2779.4, 300.2, 441.7],
              [2590.3, -210.5, 95.1, 2668.0, -240.1, 131.9]]
    return _written(Dataset(np.radians(TEMPLATE_JOINTS), points, "position", ["train", "train", "test"],
                            targets=("SMR1", "SMR2")))


def pose_template() -> str:
    """A pose CSV template (``q1..q6, x, y, z, qw, qx, qy, qz, split``): three poses (mm, deg)."""
    rotations = [np.eye(3), [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
                 [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]]
    rows = np.hstack([[[2874.1, 150.2, 180.4], [2701.6, 321.9, 402.8], [2590.3, -210.5, 95.1]],
                      np.reshape(rotations, (3, 9)) * ORIENTATION_SCALE])
    return _written(Dataset(np.radians(TEMPLATE_JOINTS), rows, "pose", ["train", "train", "test"]))


def _written(dataset: Dataset) -> str:
    out = io.StringIO()
    write_csv(dataset, out)
    return out.getvalue()


def session_template(measurement: str, fmt: str) -> str:
    """An upload template: the columns of a session file and three example rows (mm, deg);
    ``targets`` (several targets, long CSV) and ``pose`` are CSV only."""
    if measurement in ("targets", "pose"):
        return targets_template() if measurement == "targets" else pose_template()
    q = TEMPLATE_JOINTS
    values = [[512.3], [498.7], [640.2]] if measurement == "cable" else \
        [[2874.1, 150.2, 180.4], [2701.6, 321.9, 402.8], [2590.3, -210.5, 95.1]]
    split = ["train", "train", "test"]
    columns = ["L"] if measurement == "cable" else ["x", "y", "z"]
    if fmt == "json":
        samples = [{"q": row, **({"L": m[0]} if measurement == "cable" else {"xyz": m}), "split": s}
                   for row, m, s in zip(q, values, split)]
        return json.dumps({"measurement": measurement, "angle_unit": "deg", "length_unit": "mm",
                           "samples": samples}, indent=1) + "\n"
    return _csv([f"q{j}" for j in range(1, 7)] + columns + ["split"],
                (row + m + [s] for row, m, s in zip(q, values, split)))

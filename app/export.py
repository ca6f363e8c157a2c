"""Downloads of a finished job: the calibrated model and the per-point residuals."""
from __future__ import annotations

import copy
import csv
import io
import re

from .models import CalibrationJob, CalibrationResult

_KINEMATIC = re.compile(r"^(a|d|theta|alpha|beta)(\d+)$")


def calibrated_model(job: CalibrationJob, result: CalibrationResult) -> dict:
    """``robot``: a model file (mm, deg) with the estimates, readable by ``parse_robot``;
    ``parameters``: every parameter with nominal, estimate, std and whether it was identified."""
    robot = job.session.robot
    spec = copy.deepcopy(robot.spec)
    spec["key"] = f"{robot.key}_job{job.id}"
    spec["name"] = f"{robot.name} calibrated by job {job.id} ({job.algorithm})"
    tool = list(spec.get("tool", [0.0, 0.0, 0.0]))
    for row in result.model_table:
        match = _KINEMATIC.match(row["name"])
        if match and row["group"] == "kinematic":
            spec["joints"][int(match.group(2)) - 1][match.group(1)] = row["estimate"]
        elif row["group"] == "tool":
            tool["xyz".index(row["name"][-1])] = row["estimate"]
    spec["tool"] = tool
    return {"job_id": job.id, "algorithm": job.algorithm, "session_id": job.session_id,
            "robot": spec, "parameters": result.model_table}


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
    """index, split, error_before_mm, error_after_mm per data point."""
    return _csv(["index", "split", "error_before_mm", "error_after_mm"],
                ([p["index"], p["split"], p["before"], p["after"]] for p in points))

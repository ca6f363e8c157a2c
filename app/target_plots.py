"""Figures of a job on several targets or on pose data: the error per point of each target and
the flange orientation error per point (Plotly JSON, WebGL traces, :mod:`app.plots`' house style).

Both read the stored ``points`` rows (``CalibrationRun.points``): ``targets`` ``{name: {before,
after}}`` (mm) and ``orientation_before`` / ``orientation_after`` (deg).
"""
from __future__ import annotations

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from .models import CalibrationJob, CalibrationResult
from .plots import NoData, _style, _title, figure_json, point_columns, stage_traces

PANEL_HEIGHT = 210          # px per target panel


def target_names(result: CalibrationResult) -> list[str]:
    """The targets of a stored result with per-target errors (several targets), else []."""
    points = result.data.get("points") or []
    return list(points[0].get("targets") or ()) if points else []


def target_errors(job: CalibrationJob, result: CalibrationResult) -> dict:
    """One panel per target: its error per point (mm) before and after calibration (WebGL)."""
    names = target_names(result)
    if not names:
        raise NoData(f"job {job.id} has one target; per-target errors need a session with several")
    points = result.data["points"]
    cols = point_columns(result)
    fig = make_subplots(rows=len(names), cols=1, shared_xaxes=True, vertical_spacing=0.3 / len(names),
                        subplot_titles=[f"{name}: error [mm]" for name in names])
    for row, name in enumerate(names, start=1):
        values = {stage: np.fromiter((p["targets"][name][stage] for p in points), np.float32, len(points))
                  for stage in ("before", "after")}
        stage_traces(fig, job, cols, values, "mm", name=f"{name}, ", row=row, col=1)
        fig.update_yaxes(title_text="error [mm]", rangemode="tozero", row=row, col=1)
    fig.update_xaxes(title_text="point index", row=len(names), col=1)
    _style(fig, title=_title(job, "error per point of each target (before vs after; ◇ test)"),
           height=120 + PANEL_HEIGHT * len(names))
    return figure_json(fig)


def orientation_errors(job: CalibrationJob, result: CalibrationResult) -> dict:
    """The flange orientation error per point (deg) before and after calibration (WebGL)."""
    points = result.data.get("points") or []
    if not points or "orientation_after" not in points[0]:
        raise NoData(f"job {job.id} has no orientation error; it needs pose data or three or more targets")
    cols = point_columns(result)
    values = {stage: np.fromiter((p[f"orientation_{stage}"] for p in points), np.float32, len(points))
              for stage in ("before", "after")}
    fig = go.Figure()
    stage_traces(fig, job, cols, values, "deg")
    _style(fig, title=_title(job, "flange orientation error per point (before vs after; ◇ test)"),
           xaxis_title="point index", yaxis_title="orientation error [deg]", yaxis_rangemode="tozero")
    return figure_json(fig)


TARGET_PLOTS = {"targets": target_errors, "orientation": orientation_errors}

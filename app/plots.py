"""Plotly figures built server-side, returned as plain JSON (``{"data", "layout"}``)."""
from __future__ import annotations

import json

import numpy as np
import plotly.graph_objects as go
import plotly.io as pio
from plotly.subplots import make_subplots

from .models import CalibrationJob, CalibrationResult

COLORS = {"before": "#9aa5b1", "after": "#1f77b4"}


class NoData(LookupError):
    """The job has nothing to draw for this kind."""


def figure_json(fig: go.Figure) -> dict:
    """JSON-safe (NaN -> null, numpy -> lists) ``fig.to_plotly_json()``."""
    return json.loads(pio.to_json(fig, validate=False, engine="json"))


def _title(job: CalibrationJob, what: str) -> str:
    return f"job {job.id} ({job.algorithm}): {what}"


def point_errors(job: CalibrationJob, result: CalibrationResult) -> dict:
    """Per-point errors before vs after; test points drawn as open diamonds."""
    points = result.data["points"]
    fig = go.Figure()
    for stage in ("before", "after"):
        for split, symbol in (("train", "circle"), ("test", "diamond-open")):
            pts = [p for p in points if p["split"] == split]
            if pts:
                fig.add_trace(go.Scatter(x=[p["index"] for p in pts], y=[p[stage] for p in pts],
                                         mode="markers", name=f"{stage} ({split})",
                                         marker={"symbol": symbol, "color": COLORS[stage], "size": 7}))
    fig.update_layout(title=_title(job, "error per point"), xaxis_title="point index",
                      yaxis_title="error [mm]", legend_title="stage (split)")
    return figure_json(fig)


def histogram(job: CalibrationJob, result: CalibrationResult) -> dict:
    """Error histograms before and after on the test split (train when there is no test)."""
    split = _split_with_points(result)
    fig = go.Figure()
    for stage in ("before", "after"):
        fig.add_trace(go.Histogram(x=[p[stage] for p in result.data["points"] if p["split"] == split],
                                   name=stage, opacity=0.6, marker_color=COLORS[stage]))
    fig.update_layout(barmode="overlay", title=_title(job, f"error histogram ({split})"),
                      xaxis_title="error [mm]", yaxis_title="points")
    return figure_json(fig)


def _ecdf(values):
    x = np.sort(np.abs(np.asarray(values, dtype=float)))
    return x, np.arange(1, len(x) + 1) / max(len(x), 1)


def ecdf(job: CalibrationJob, result: CalibrationResult) -> dict:
    """Empirical CDF of the absolute error, before and after, train and test."""
    fig = go.Figure()
    for stage in ("before", "after"):
        for split, dash in (("train", "dot"), ("test", "solid")):
            x, y = _ecdf([p[stage] for p in result.data["points"] if p["split"] == split])
            if len(x):
                fig.add_trace(go.Scatter(x=x, y=y, mode="lines", name=f"{stage} ({split})",
                                         line={"shape": "hv", "dash": dash, "color": COLORS[stage]}))
    fig.update_layout(title=_title(job, "ECDF of |error|"), xaxis_title="|error| [mm]",
                      yaxis_title="share of points", yaxis_range=[0, 1.02])
    return figure_json(fig)


def parameters(job: CalibrationJob, result: CalibrationResult) -> dict:
    """Identified deviations (estimate - nominal) with one standard deviation; mm and deg panels."""
    rows = [r for r in result.model_table if r["identified"]]
    fig = make_subplots(rows=1, cols=2, subplot_titles=("lengths [mm]", "angles [deg]"))
    for col, unit in ((1, "mm"), (2, "deg")):
        sel = [r for r in rows if r["unit"] == unit]
        fig.add_trace(go.Bar(x=[r["name"] for r in sel], y=[r["estimate"] - r["nominal"] for r in sel],
                             error_y={"type": "data", "array": [r["std"] for r in sel], "visible": True},
                             name=f"deviation [{unit}]"), row=1, col=col)
    fig.update_layout(title=_title(job, "parameter deviations ± 1 sd"), showlegend=False)
    return figure_json(fig)


def rounds(job: CalibrationJob, result: CalibrationResult) -> dict:
    """The ensemble's accuracy round by round (paper Fig. 2), from the result's ``extra.rounds``."""
    table = (result.data.get("extra") or {}).get("rounds")
    if not table or not isinstance(table, list) or not all(isinstance(r, dict) for r in table):
        raise NoData(f"job {job.id} ({job.algorithm}) records no rounds; the ensemble 'em' does")
    fig = go.Figure()
    keys = [k for k, v in table[0].items() if isinstance(v, (int, float)) and k not in ("round", "index")]
    x = [r.get("round", i + 1) for i, r in enumerate(table)]
    labels = [str(r.get("algorithm", r.get("method", ""))) for r in table]
    for key in keys:
        fig.add_trace(go.Scatter(x=x, y=[r.get(key) for r in table], mode="lines+markers", name=key,
                                 text=labels, hovertemplate="round %{x} %{text}: %{y}<extra>" + key + "</extra>"))
    fig.update_layout(title=_title(job, "ensemble accuracy per round"), xaxis_title="round",
                      yaxis_title="value")
    return figure_json(fig)


def _split_with_points(result: CalibrationResult) -> str:
    return "test" if any(p["split"] == "test" for p in result.data["points"]) else "train"


def compare_bars(jobs: list[CalibrationJob]) -> dict:
    """Grouped bars of RMSE after calibration, train and test, one group per job."""
    names = [f"{j.id}: {j.algorithm}" for j in jobs]
    fig = go.Figure()
    for split in ("train", "test"):
        fig.add_trace(go.Bar(x=names, y=[j.result.data["metrics"]["after"][split]["rmse"] for j in jobs],
                             name=f"RMSE {split}"))
    before = [j.result.data["metrics"]["before"]["test"]["rmse"] for j in jobs]
    fig.add_trace(go.Scatter(x=names, y=before, mode="markers", name="RMSE test before",
                             marker={"symbol": "line-ew-open", "size": 24, "color": COLORS["before"]}))
    fig.update_layout(barmode="group", title="comparison: RMSE after calibration", yaxis_title="RMSE [mm]")
    return figure_json(fig)


def compare_ecdf(jobs: list[CalibrationJob]) -> dict:
    """ECDF of the test |error| after calibration, one line per job."""
    fig = go.Figure()
    for j in jobs:
        split = _split_with_points(j.result)
        x, y = _ecdf([p["after"] for p in j.result.data["points"] if p["split"] == split])
        fig.add_trace(go.Scatter(x=x, y=y, mode="lines", line={"shape": "hv"}, name=f"{j.id}: {j.algorithm}"))
    fig.update_layout(title="comparison: ECDF of |error| (test)", xaxis_title="|error| [mm]",
                      yaxis_title="share of points", yaxis_range=[0, 1.02])
    return figure_json(fig)


JOB_PLOTS = {"errors": point_errors, "histogram": histogram, "ecdf": ecdf, "parameters": parameters,
             "rounds": rounds}
COMPARE_PLOTS = {"bars": compare_bars, "ecdf": compare_ecdf}

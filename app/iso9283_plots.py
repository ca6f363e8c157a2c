"""Plotly figures of an ISO 9283 report (``calib_core.robot.iso9283.iso_report``), built from the report
alone (no database): ``bars`` (AP_p and RP_l per pose, before and after) and ``clouds`` (the
attained positions of each pose around the commanded one, x-y and x-z, mm)."""
from __future__ import annotations

import plotly.graph_objects as go
from plotly.subplots import make_subplots

from .plots import BEFORE_COLOR, FONT, figure_json

SERIES = (("before", "measured", BEFORE_COLOR), ("after_predicted", "after, predicted by the model", "#e8822d"),
          ("after_measured", "after, measured", "#2f7ed8"))


def _layout(fig: go.Figure, title: str, **extra) -> go.Figure:
    fig.update_layout(template="plotly_white", font=FONT, title={"text": title, "x": 0.01, "xanchor": "left"},
                      legend={"orientation": "h", "yanchor": "bottom", "y": 1.1, "x": 0},
                      margin={"l": 60, "r": 20, "t": 110, "b": 50}, **extra)
    return fig


def bars_figure(report: dict) -> dict:
    """AP_p and RP_l per pose, one bar group per campaign (mm)."""
    fig = make_subplots(rows=1, cols=2, subplot_titles=("AP_p [mm]", "RP_l [mm]"))
    for key, label, colour in SERIES:
        part = report.get(key)
        if not part:
            continue
        poses = [f"P{s['pose']}" for s in part["poses"]]
        for col, metric in ((1, "AP_p"), (2, "RP_l")):
            fig.add_trace(go.Bar(x=poses, y=[s[metric] for s in part["poses"]], name=label, marker_color=colour,
                                 legendgroup=key, showlegend=col == 1,
                                 hovertemplate=f"%{{x}} {label}: %{{y:.4f}} mm<extra>{metric}</extra>"), row=1, col=col)
    return figure_json(_layout(fig, "ISO 9283 AP and RP per pose", barmode="group"))


def clouds_figure(report: dict) -> dict:
    """Deviations of the attained positions from the commanded one, per pose: x-y (top) and x-z (bottom)."""
    poses = report["before"]["poses"]
    n = len(poses)
    fig = make_subplots(rows=2, cols=n, subplot_titles=[f"P{s['pose']}" for s in poses] + [""] * n,
                        horizontal_spacing=0.04, vertical_spacing=0.12)
    for key, label, colour in SERIES:
        part = report.get(key)
        if not part:
            continue
        for i, s in enumerate(part["poses"]):
            d = s["deviations"]
            for row, axis in ((1, 1), (2, 2)):
                fig.add_trace(go.Scatter(x=[p[0] for p in d], y=[p[axis] for p in d], mode="markers", name=label,
                                         legendgroup=key, showlegend=i == 0 and row == 1,
                                         marker={"color": colour, "size": 5, "opacity": 0.75},
                                         hovertemplate=f"P{s['pose']} {label}<br>dx %{{x:.4f}} mm, "
                                                       f"d{'yz'[axis - 1]} %{{y:.4f}} mm<extra></extra>"),
                              row=row, col=i + 1)
    for i in range(n):
        for row in (1, 2):
            fig.add_trace(go.Scatter(x=[0], y=[0], mode="markers", marker={"symbol": "cross-thin", "size": 12,
                                                                           "line": {"width": 2, "color": "#1f2933"}},
                                     name="commanded", legendgroup="commanded", showlegend=i == 0 and row == 1,
                                     hoverinfo="skip"), row=row, col=i + 1)
    fig.update_xaxes(title_text="dx [mm]", row=2)
    fig.update_yaxes(title_text="dy [mm]", row=1, col=1)
    fig.update_yaxes(title_text="dz [mm]", row=2, col=1)
    return figure_json(_layout(fig, "Attained positions around the commanded pose", height=560))


def iso_figures(report: dict) -> dict:
    """Both figures of a report: ``{"bars": fig, "clouds": fig}`` (plotly JSON)."""
    return {"bars": bars_figure(report), "clouds": clouds_figure(report)}


__all__ = ["iso_figures", "bars_figure", "clouds_figure"]

"""Figures of a measurement session (Plotly JSON, :mod:`app.plots`' house style): the nominal
target points in 3-D and the measurement per point.

Several targets: every target's points (one 3-D trace per target) and one panel of x, y, z per
target (legend ``SMR1 x`` ...). Pose data: a panel of the position (mm) and one of the orientation
``rx, ry, rz`` (deg, XYZ fixed axes: ``R = Rz(rz) Ry(ry) Rx(rx)``, the angles of
:func:`calib_core.models.frames.matrix_to_abc`, the inverse of the pose reader's
:func:`calib_core.io.orientation.angle_rotations`). Per-point traces are WebGL (``scattergl``).
"""
from __future__ import annotations

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from calib_core.io.dataset import Dataset
from calib_core.io.orientation import ANGLE_COLUMNS
from calib_core.models.frames import matrix_to_abc

from .plots import _style, figure_json

AXIS_COLORS = ("#4e79a7", "#f28e2b", "#59a14f")           # x, y, z (and rx, ry, rz)
TARGET_COLORS = ("#4e79a7", "#f28e2b", "#59a14f", "#e15759", "#76b7b2", "#edc948", "#b07aa1", "#9c755f")
SPLIT_COLORS = {"all": "#4e79a7", "train": "#4e79a7", "test": "#e15759"}
PANEL_HEIGHT = 260          # px per panel of a figure with several


def _split_groups(split, n: int) -> list[tuple[str, np.ndarray]]:
    """``(name, mask (n,))`` of every point ("all") or of the train and the test points."""
    groups = [("all", np.ones(n, bool))] if split is None else \
        [(s, np.asarray(split) == s) for s in ("train", "test")]
    return [(name, sel) for name, sel in groups if sel.any()]


def session_positions(title: str, points: np.ndarray, split, measured: np.ndarray | None, measurement: str,
                      targets: tuple | None = None) -> dict:
    """3-D scatter of the nominal target points ``points`` (N, K, 3) mm (base frame); one target:
    coloured by the cable length (cable sessions) or by the split; several: one colour per target
    (``targets``' names), test points as open diamonds."""
    fig = go.Figure()
    hover = "x %{x:.1f} mm<br>y %{y:.1f} mm<br>z %{z:.1f} mm<br>point %{customdata}"
    idx = np.arange(len(points))
    if measurement == "cable" and measured is not None:
        xyz = points[:, 0]
        fig.add_trace(go.Scatter3d(x=xyz[:, 0], y=xyz[:, 1], z=xyz[:, 2], mode="markers", customdata=idx,
                                   name="tool point", marker={"size": 3, "color": measured[:, 0],
                                                              "colorscale": "Viridis",
                                                              "colorbar": {"title": {"text": "L [mm]"}}},
                                   hovertemplate=hover + "<br>L %{marker.color:.2f} mm<extra></extra>"))
    elif targets is None:
        xyz = points[:, 0]
        for name, sel in _split_groups(split, len(points)):
            fig.add_trace(go.Scatter3d(x=xyz[sel, 0], y=xyz[sel, 1], z=xyz[sel, 2], mode="markers",
                                       customdata=idx[sel], name=name,
                                       marker={"size": 3, "color": SPLIT_COLORS[name]},
                                       hovertemplate=hover + "<extra>" + name + "</extra>"))
    else:
        for k, target in enumerate(targets):
            color = TARGET_COLORS[k % len(TARGET_COLORS)]
            for name, sel in _split_groups(split, len(points)):
                label = target if name == "all" else f"{target} ({name})"
                fig.add_trace(go.Scatter3d(x=points[sel, k, 0], y=points[sel, k, 1], z=points[sel, k, 2],
                                           mode="markers", customdata=idx[sel], name=label,
                                           marker={"size": 3, "color": color,
                                                   "symbol": "diamond-open" if name == "test" else "circle"},
                                           hovertemplate=hover + "<extra>" + label + "</extra>"))
    _style(fig, title=title, scene={"xaxis_title": "x [mm]", "yaxis_title": "y [mm]", "zaxis_title": "z [mm]",
                                    "aspectmode": "data"})
    fig.update_layout(margin={"l": 10, "r": 10, "t": 40, "b": 10}, scene_camera={"eye": {"x": 1.5, "y": 1.5, "z": 1.1}})
    return figure_json(fig)


def measurement_panels(dataset: Dataset) -> list[tuple[str, str, list[tuple[str, np.ndarray, str]]]]:
    """What the measurement figure draws: ``(panel title, y axis title, [(trace name, values (N,),
    unit), ...])`` per panel. Cable: L; one target: x, y, z; several: x, y, z of each target
    (``SMR1 x`` ...); a pose: the position and the orientation ``rx, ry, rz`` in degrees."""
    if dataset.measurement == "cable":
        return [("", "cable length L [mm]", [("L [mm]", dataset.measurements[:, 0], "mm")])]
    points = dataset.points()
    if dataset.measurement == "pose":
        angles = matrix_to_abc(dataset.rotations())
        return [("position x, y, z", "position [mm]",
                 [(f"{c} [mm]", points[:, 0, a], "mm") for a, c in enumerate("xyz")]),
                ("orientation rx, ry, rz (XYZ fixed axes)", "orientation [deg]",
                 [(f"{c} [deg]", angles[:, a], "deg") for a, c in enumerate(ANGLE_COLUMNS)])]
    if dataset.targets is None:
        return [("", "measured position [mm]", [(f"{c} [mm]", points[:, 0, a], "mm") for a, c in enumerate("xyz")])]
    return [(f"{target}: x, y, z", "position [mm]",
             [(f"{target} {c}", points[:, k, a], "mm") for a, c in enumerate("xyz")])
            for k, target in enumerate(dataset.targets)]


def session_measurements(title: str, dataset: Dataset) -> dict:
    """The measurement per point (:func:`measurement_panels`, one panel each, sharing the point
    index), WebGL, test points as open diamonds."""
    panels = measurement_panels(dataset)
    single = len(panels) == 1
    fig = go.Figure() if single else make_subplots(rows=len(panels), cols=1, shared_xaxes=True,
                                                   vertical_spacing=0.3 / len(panels),
                                                   subplot_titles=[t for t, _, _ in panels])
    idx = np.arange(len(dataset))
    symbols = None if dataset.split is None else ["diamond-open" if s == "test" else "circle" for s in dataset.split]
    for row, (_, axis_title, traces) in enumerate(panels, start=1):
        where = {} if single else {"row": row, "col": 1}
        for c, (name, values, unit) in enumerate(traces):
            label = name.partition(" [")[0]
            fig.add_trace(go.Scattergl(x=idx, y=values, mode="markers", name=name,
                                       marker={"size": 5, "color": AXIS_COLORS[c], "symbol": symbols},
                                       hovertemplate=f"point %{{x}}: %{{y:.3f}} {unit}<extra>{label}</extra>"),
                          **where)
        if not single:
            fig.update_yaxes(title_text=axis_title, row=row, col=1)
    if single:
        _style(fig, title=title, xaxis_title="point index", yaxis_title=panels[0][1])
    else:
        fig.update_xaxes(title_text="point index", row=len(panels), col=1)
        _style(fig, title=title, height=120 + PANEL_HEIGHT * len(panels))
    return figure_json(fig)

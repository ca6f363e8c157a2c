"""Plotly figures built server-side, returned as plain JSON (``{"data", "layout"}``).

One palette keyed by algorithm (:data:`METHOD_COLORS`) is used by every figure, so a method has
the same colour on the job page, in the comparison and in the ensemble's rounds. Per-point
figures use WebGL traces (``scattergl``) so sessions of 10k points stay fluid.
"""
from __future__ import annotations

import json

import numpy as np
import plotly.graph_objects as go
import plotly.io as pio
from plotly.subplots import make_subplots

from .models import CalibrationJob, CalibrationResult

# one colour per method (Tableau 10 + 3), in the registry's order; "before" is always grey
METHOD_COLORS = {
    "ekf": "#4e79a7", "lm": "#f28e2b", "pf": "#e15759", "svm": "#76b7b2", "ga": "#59a14f",
    "epf": "#edc948", "lmga": "#b07aa1", "sga": "#ff9da7", "em": "#9c755f", "ann": "#17becf",
    "bp": "#bcbd22", "ukf": "#1f3a93", "rbf": "#d62728", "phys": "#7f3c8d",
}
BEFORE_COLOR = "#9aa5b1"
FALLBACK_COLOR = "#555555"
COLORS = {"before": BEFORE_COLOR, "after": METHOD_COLORS["lm"]}   # kept for old callers
FONT = {"family": "system-ui, -apple-system, Segoe UI, Roboto, Helvetica, Arial, sans-serif", "size": 13}


def method_color(algorithm: str) -> str:
    """Colour of a method; an ensemble member "a+b" takes b's, a variant "phys3" its method's."""
    key = str(algorithm).split("+")[-1]
    return METHOD_COLORS.get(key, METHOD_COLORS.get(key.rstrip("0123456789"), FALLBACK_COLOR))


class NoData(LookupError):
    """The job has nothing to draw for this kind."""


def _style(fig: go.Figure, title: str | None = None, **layout) -> go.Figure:
    """The house style: white template, left-aligned title, legend on top (room for narrow screens)."""
    fig.update_layout(template="plotly_white", font=FONT, margin={"l": 64, "r": 24, "t": 80, "b": 56},
                      legend={"orientation": "h", "yanchor": "bottom", "y": 1.02, "x": 0},
                      title={"text": title, "x": 0.01, "xanchor": "left", "y": 0.98, "yanchor": "top",
                             "font": {"size": 15}}, **layout)
    return fig


def figure_json(fig: go.Figure) -> dict:
    """``fig`` as JSON-safe data: NaN -> null, numpy arrays -> plotly.js typed arrays
    (``{"dtype", "bdata"}``, base64)."""
    return json.loads(pio.to_json(fig, validate=False, engine="json"))


def _title(job: CalibrationJob, what: str) -> str:
    return f"job {job.id} ({job.algorithm}): {what}"


def _label(job: CalibrationJob) -> str:
    return f"{job.algorithm} (job {job.id})"


def point_columns(result: CalibrationResult) -> dict:
    """The stored per-point errors as typed columns: ``index`` (int32), ``split`` (str),
    ``before`` and ``after`` (float32, mm). Typed arrays travel as base64 ``bdata`` in the
    figure JSON, which plotly.js reads without parsing 10k decimal numbers."""
    points = result.data["points"]
    return {"index": np.fromiter((p["index"] for p in points), np.int32, len(points)),
            "split": np.array([p["split"] for p in points]),
            "before": np.fromiter((p["before"] for p in points), np.float32, len(points)),
            "after": np.fromiter((p["after"] for p in points), np.float32, len(points))}


def stage_traces(fig: go.Figure, job: CalibrationJob, cols: dict, values: dict, unit: str = "mm",
                 name: str = "", **where) -> None:
    """Markers of ``values[stage]`` (N,) per point (``cols`` of :func:`point_columns`), before in
    grey and after in the method's colour, one trace per split (test as open diamonds, WebGL);
    ``where`` places them in a subplot (the legend from the first row only)."""
    for stage in ("before", "after"):
        color = BEFORE_COLOR if stage == "before" else method_color(job.algorithm)
        for split, symbol in (("train", "circle"), ("test", "diamond-open")):
            mask = cols["split"] == split
            if mask.any():
                fig.add_trace(go.Scattergl(
                    x=cols["index"][mask], y=values[stage][mask], mode="markers", name=f"{stage} ({split})",
                    legendgroup=f"{stage}-{split}", showlegend=where.get("row", 1) == 1,
                    marker={"symbol": symbol, "color": color, "size": 6, "line": {"width": 1, "color": color}},
                    hovertemplate=f"{name}point %{{x}}<br>{stage}, {split}: %{{y:.4f}} {unit}<extra></extra>"),
                    **where)


def point_errors(job: CalibrationJob, result: CalibrationResult) -> dict:
    """Per-point errors before vs after (WebGL); test points drawn as open diamonds."""
    cols = point_columns(result)
    fig = go.Figure()
    stage_traces(fig, job, cols, cols)
    _style(fig, title=_title(job, "error per point (before vs after; ◇ test)"),
           xaxis_title="point index", yaxis_title="error [mm]")
    return figure_json(fig)


def _split_with_points(cols: dict) -> str:
    return "test" if np.any(cols["split"] == "test") else "train"


def histogram(job: CalibrationJob, result: CalibrationResult) -> dict:
    """Error histograms before and after on the test split (train when there is no test)."""
    cols = point_columns(result)
    split = _split_with_points(cols)
    fig = go.Figure()
    for stage in ("before", "after"):
        color = BEFORE_COLOR if stage == "before" else method_color(job.algorithm)
        fig.add_trace(go.Histogram(x=cols[stage][cols["split"] == split],
                                   name=stage, opacity=0.65, marker_color=color,
                                   hovertemplate="%{x} mm: %{y} points<extra>" + stage + "</extra>"))
    _style(fig, barmode="overlay", title=_title(job, f"error histogram ({split} points)"),
           xaxis_title="error [mm]", yaxis_title="points")
    return figure_json(fig)


def _ecdf(values):
    """Sorted |values| and their cumulative share, float32 (N,) each."""
    x = np.sort(np.abs(np.asarray(values, dtype=np.float32)))
    return x, (np.arange(1, len(x) + 1) / max(len(x), 1)).astype(np.float32)


def ecdf(job: CalibrationJob, result: CalibrationResult) -> dict:
    """Empirical CDF of the absolute error, before and after, train and test."""
    cols = point_columns(result)
    fig = go.Figure()
    for stage in ("before", "after"):
        color = BEFORE_COLOR if stage == "before" else method_color(job.algorithm)
        for split, dash in (("train", "dot"), ("test", "solid")):
            x, y = _ecdf(cols[stage][cols["split"] == split])
            if len(x):
                fig.add_trace(go.Scattergl(x=x, y=y, mode="lines", name=f"{stage} ({split})",
                                           line={"dash": dash, "color": color, "width": 2},
                                           hovertemplate="%{x:.4f} mm: %{y:.1%}<extra></extra>"))
    _style(fig, title=_title(job, "ECDF of |error|"), xaxis_title="|error| [mm]",
           yaxis_title="share of points", yaxis_range=[0, 1.02], yaxis_tickformat=".0%")
    return figure_json(fig)


def parameters(job: CalibrationJob, result: CalibrationResult) -> dict:
    """Identified deviations (estimate - nominal) with one standard deviation; mm and deg panels."""
    rows = [r for r in result.model_table if r["identified"]]
    fig = make_subplots(rows=2, cols=1, subplot_titles=("lengths: deviation [mm]", "angles: deviation [deg]"),
                        vertical_spacing=0.2)
    color = method_color(job.algorithm)
    for row, unit in ((1, "mm"), (2, "deg")):
        sel = [r for r in rows if r["unit"] == unit]
        fig.add_trace(go.Bar(x=[r["name"] for r in sel], y=[r["estimate"] - r["nominal"] for r in sel],
                             error_y={"type": "data", "array": [r["std"] for r in sel], "visible": True,
                                      "color": "#333"},
                             marker_color=color, name=f"deviation [{unit}]",
                             hovertemplate="%{x}: %{y:.4f} " + unit + "<extra></extra>"), row=row, col=1)
    fig.update_yaxes(title_text="deviation [mm]", row=1, col=1)
    fig.update_yaxes(title_text="deviation [deg]", row=2, col=1)
    _style(fig, title=_title(job, "identified parameter deviations (estimate − nominal) ± 1 sd"), showlegend=False,
           height=620)
    return figure_json(fig)


def _ensemble_rounds(job: CalibrationJob, result: CalibrationResult) -> list[dict]:
    table = result.data.get("ensemble_rounds")
    if not table or not isinstance(table, list) or not all(isinstance(r, dict) and "train" in r for r in table):
        raise NoData(f"job {job.id} ({job.algorithm}) records no ensemble rounds; the ensemble 'em' does")
    return table


def _members(result: CalibrationResult) -> list[dict] | None:
    """The stacking ensemble's member table (weight, out-of-fold RMSE) of a stored result, or None."""
    members = (result.data.get("extra") or {}).get("members")
    if isinstance(members, list) and members and all(isinstance(m, dict) and "weight" in m for m in members):
        return members
    return None


def _members_trace(fig: go.Figure, members: list[dict], name: str = "weight", **where) -> None:
    """Bars of the members' combination weights, labelled with their out-of-fold RMSE."""
    fig.add_trace(go.Bar(
        x=[m["member"] for m in members], y=[m["weight"] for m in members], name=name,
        marker_color=[method_color(m["member"]) for m in members],
        text=[f"{m['oof_rmse']:.3f}" for m in members], textposition="outside",
        customdata=[[m["oof_rmse"], m.get("fit_seconds") or 0.0] for m in members],
        hovertemplate="%{x}: weight %{y:.3f}, out-of-fold RMSE %{customdata[0]:.4f} mm, "
                      "fit %{customdata[1]:.2f} s<extra></extra>"), **where)


def _with_members(members):
    """A figure with the Fig. 2 curve, and beside it the member weights when there are any."""
    if not members:
        return go.Figure(), {}
    fig = make_subplots(rows=1, cols=2, column_widths=[0.6, 0.4], horizontal_spacing=0.1,
                        subplot_titles=("RMSE after each member / round",
                                        "member weights (label: out-of-fold RMSE, mm)"))
    fig.update_yaxes(title_text="weight", range=[0, 1.15], row=1, col=2)
    return fig, {"row": 1, "col": 1}


def _rounds_traces(fig: go.Figure, job: CalibrationJob, table: list[dict], prefix: str = "", **where) -> None:
    x = [r["round"] for r in table]
    methods = [str(r.get("method", "")) for r in table]
    for split, dash in (("train", "dot"), ("test", "solid")):
        y = [(r.get(split) or {}).get("rmse") for r in table]
        if all(v is None for v in y):
            continue
        fig.add_trace(go.Scatter(
            x=x, y=y, mode="lines+markers", name=f"{prefix}RMSE {split}", customdata=methods,
            line={"dash": dash, "color": method_color("em")},
            marker={"size": 11, "color": [method_color(m) for m in methods], "line": {"width": 1, "color": "#333"}},
            hovertemplate="round %{x} (+%{customdata}): %{y:.4f} mm<extra>" + split + "</extra>"), **where)


def rounds(job: CalibrationJob, result: CalibrationResult) -> dict:
    """The ensemble's RMSE after each round (paper Fig. 2), from ``result["ensemble_rounds"]``;
    markers in the colour of the round's base method."""
    table = _ensemble_rounds(job, result)
    members = _members(result)
    fig, where = _with_members(members)
    _rounds_traces(fig, job, table, **where)
    if members:
        _members_trace(fig, members, row=1, col=2)
    _style(fig, title=_title(job, "ensemble RMSE after each round"))
    if members:   # room for the legend above the two subplot titles
        fig.update_layout(margin={"t": 120}, legend={"y": 1.14})
    _rounds_axes(fig, table, where)
    return figure_json(fig)


def _rounds_axes(fig, table: list[dict], where: dict) -> None:
    """The Fig. 2 axes: one tick per round, named by the base method it added."""
    fig.update_xaxes(title_text="round (base method added)", tickmode="array",
                     tickvals=[r["round"] for r in table],
                     ticktext=[f"{r['round']}: {r.get('method', '')}" for r in table], **where)
    fig.update_yaxes(title_text="RMSE [mm]", **where)


# --- comparison ------------------------------------------------------------------------------

METRICS = (("rmse", "RMSE"), ("mean_abs", "Std (mean abs)"), ("max", "Max"))


def compare_bars(jobs: list[CalibrationJob]) -> dict:
    """RMSE / Std (mean abs) / Max after calibration on the test split (train when there is
    none), one bar per job in its method's colour; the before value as a grey tick."""
    names = [_label(j) for j in jobs]
    # short subplot titles (the unit is in the axis and figure titles): they fit side by side at 420 px
    fig = make_subplots(rows=1, cols=3, subplot_titles=[t for _, t in METRICS], horizontal_spacing=0.06)
    fig.update_annotations(font_size=12)
    for col, (key, title) in enumerate(METRICS, start=1):
        after, before = [], []
        for j in jobs:
            m = j.result.data["metrics"]
            split = "test" if (m["after"].get("test") or {}).get(key) is not None else "train"
            after.append(m["after"][split][key])
            before.append(m["before"][split][key])
        fig.add_trace(go.Bar(x=names, y=after, marker_color=[method_color(j.algorithm) for j in jobs],
                             name="after", showlegend=col == 1,
                             hovertemplate="%{x}: %{y:.4f} mm<extra>" + title + " after</extra>"), row=1, col=col)
        fig.add_trace(go.Scatter(x=names, y=before, mode="markers", name="before", showlegend=col == 1,
                                 marker={"symbol": "line-ew-open", "size": 22, "color": BEFORE_COLOR,
                                         "line": {"width": 3}},
                                 hovertemplate="%{x}: %{y:.4f} mm<extra>" + title + " before</extra>"),
                      row=1, col=col)
        fig.update_yaxes(title_text=f"{title} [mm]" if col == 1 else None, rangemode="tozero", row=1, col=col)
    fig.update_xaxes(tickangle=-45)
    _style(fig, title="comparison: RMSE / Std (mean abs) / Max after calibration (test), mm", bargap=0.25)
    fig.update_layout(margin={"t": 110}, legend={"y": 1.16, "x": 1, "xanchor": "right"})
    return figure_json(fig)


def _dashes(jobs: list[CalibrationJob]) -> list[str]:
    """Jobs of the same method share its colour; later ones get another dash."""
    seen: dict[str, int] = {}
    out = []
    for j in jobs:
        n = seen.get(j.algorithm, 0)
        seen[j.algorithm] = n + 1
        out.append(("solid", "dash", "dot", "dashdot")[n % 4])
    return out


def compare_ecdf(jobs: list[CalibrationJob]) -> dict:
    """ECDF of the test |error| after calibration, one line per job."""
    fig = go.Figure()
    for j, dash in zip(jobs, _dashes(jobs)):
        cols = point_columns(j.result)
        x, y = _ecdf(cols["after"][cols["split"] == _split_with_points(cols)])
        fig.add_trace(go.Scattergl(x=x, y=y, mode="lines", name=_label(j),
                                   line={"color": method_color(j.algorithm), "dash": dash, "width": 2},
                                   hovertemplate="%{x:.4f} mm: %{y:.1%}<extra>" + _label(j) + "</extra>"))
    _style(fig, title="comparison: ECDF of |error| after calibration (test)", xaxis_title="|error| [mm]",
           yaxis_title="share of points", yaxis_range=[0, 1.02], yaxis_tickformat=".0%")
    return figure_json(fig)


SMALL_MULTIPLES_FROM = 5    # more runs than this overlaid are a cloud: one panel per run instead


def compare_errors_panels(jobs: list[CalibrationJob], columns: int = 3) -> dict:
    """Per-point errors after calibration, one small panel per job (shared axes), test points as
    open diamonds; for comparisons of many runs, where an overlay cannot be read."""
    rows = -(-len(jobs) // columns)
    fig = make_subplots(rows=rows, cols=columns, shared_xaxes=True, shared_yaxes=True,
                        subplot_titles=[_label(j) for j in jobs], vertical_spacing=min(0.3 / rows, 0.08),
                        horizontal_spacing=0.04)
    for k, j in enumerate(jobs):
        cols = point_columns(j.result)
        color = method_color(j.algorithm)
        for split in ("train", "test"):
            mask = cols["split"] == split
            if mask.any():
                fig.add_trace(go.Scattergl(
                    x=cols["index"][mask], y=cols["after"][mask], mode="markers", name=f"{_label(j)} ({split})",
                    showlegend=False, marker={"color": color, "size": 4,
                                              "symbol": "diamond-open" if split == "test" else "circle"},
                    hovertemplate=f"point %{{x}} ({split}): %{{y:.4f}} mm<extra>{_label(j)}</extra>"),
                    row=k // columns + 1, col=k % columns + 1)
    fig.update_annotations(font_size=11)
    _style(fig, title="comparison: error per point after calibration, one panel per run (◇ test)",
           height=150 + 170 * rows)
    fig.update_yaxes(rangemode="tozero")
    fig.update_yaxes(title_text="error [mm]", col=1)
    return figure_json(fig)


def compare_errors(jobs: list[CalibrationJob]) -> dict:
    """Per-point errors after calibration of every chosen job overlaid (WebGL), test points as
    open diamonds, plus the first job's 'before' in grey; from SMALL_MULTIPLES_FROM runs on, one
    panel per run (:func:`compare_errors_panels`)."""
    if len(jobs) >= SMALL_MULTIPLES_FROM:
        return compare_errors_panels(jobs)
    fig = go.Figure()
    if jobs:
        first = point_columns(jobs[0].result)
        fig.add_trace(go.Scattergl(x=first["index"], y=first["before"], mode="markers",
                                   name=f"before ({_label(jobs[0])})", marker={"color": BEFORE_COLOR, "size": 5},
                                   hovertemplate="point %{x}: %{y:.4f} mm<extra>before</extra>"))
    for j in jobs:
        cols = point_columns(j.result)
        color = method_color(j.algorithm)
        # one trace per split (typed arrays, no per-point symbol list); the legend toggles both
        shown = [split for split in ("train", "test") if np.any(cols["split"] == split)]
        for split in shown:
            mask = cols["split"] == split
            fig.add_trace(go.Scattergl(
                x=cols["index"][mask], y=cols["after"][mask], mode="markers", name=_label(j),
                legendgroup=f"job{j.id}", showlegend=split == shown[0],
                marker={"color": color, "size": 6, "symbol": "diamond-open" if split == "test" else "circle",
                        "line": {"width": 1, "color": color}},
                hovertemplate=f"point %{{x}} ({split}): %{{y:.4f}} mm<extra>{_label(j)}</extra>"))
    _style(fig, title="comparison: error per point after calibration (◇ test)", xaxis_title="point index",
           yaxis_title="error [mm]")
    return figure_json(fig)


def compare_rounds(jobs: list[CalibrationJob]) -> dict:
    """Round-by-round accuracy (paper Fig. 2) of every chosen ensemble job, with the other chosen
    jobs' test RMSE as horizontal reference lines in their method's colour."""
    ensembles = [j for j in jobs if isinstance(j.result.data.get("ensemble_rounds"), list)]
    if not ensembles:
        raise NoData("no chosen job is an ensemble ('em') run; choose one to see its rounds")
    stacked = [(j, _members(j.result)) for j in ensembles if _members(j.result)]
    fig, where = _with_members(stacked)
    for j in ensembles:
        _rounds_traces(fig, j, j.result.data["ensemble_rounds"],
                       prefix=f"job {j.id}: " if len(ensembles) > 1 else "em ", **where)
    for j, members in stacked:
        _members_trace(fig, members, name=f"job {j.id} weights", row=1, col=2)
    table = ensembles[0].result.data["ensemble_rounds"]
    span = [table[0]["round"] - 0.3, table[-1]["round"] + 0.3]
    for j in jobs:
        if j in ensembles:
            continue
        m = j.result.data["metrics"]["after"]
        value = (m.get("test") or {}).get("rmse") or m["train"]["rmse"]
        if value is not None:   # a legend entry, not a text at the line: close values stay readable
            fig.add_trace(go.Scatter(x=span, y=[value, value], mode="lines", name=f"{_label(j)}: {value:.3f}",
                                     line={"color": method_color(j.algorithm), "dash": "dash", "width": 1},
                                     hovertemplate=f"{_label(j)}: %{{y:.4f}} mm<extra></extra>"), **where)
    _style(fig, title="ensemble RMSE after each round vs the other runs (test RMSE)")
    if stacked:
        fig.update_layout(margin={"t": 120}, legend={"y": 1.14})
    _rounds_axes(fig, table, where)
    return figure_json(fig)


def correlation(job: CalibrationJob, result: CalibrationResult) -> dict:
    """Heatmap of the correlation matrix of the estimates (diverging, -1 blue to +1 red); pairs
    beyond the flag limit are outlined."""
    diag = result.data.get("diagnostics") or {}
    names, R = diag.get("names") or [], diag.get("correlation") or []
    if not names:
        raise NoData("this result has no correlation matrix (no identified parameters, or stored "
                     "before diagnostics existed)")
    R = np.array([[np.nan if v is None else v for v in row] for row in R], dtype=float)
    fig = go.Figure(go.Heatmap(z=R, x=names, y=names, zmin=-1, zmax=1, colorscale="RdBu", reversescale=True,
                               colorbar={"title": {"text": "r"}},
                               hovertemplate="%{y} / %{x}: r = %{z:.3f}<extra></extra>"))
    limit = diag.get("correlation_limit", 0.9)
    for pair in diag.get("correlated_pairs", []):
        for a, b in ((pair["a"], pair["b"]), (pair["b"], pair["a"])):
            i, j = names.index(a), names.index(b)
            fig.add_shape(type="rect", x0=j - 0.5, x1=j + 0.5, y0=i - 0.5, y1=i + 0.5,
                          line={"color": "#111", "width": 2})
    side = max(420, 22 * len(names) + 160)
    _style(fig, title=_title(job, f"correlation of the estimates (outlined: |r| > {limit:g})"), height=side,
           yaxis={"autorange": "reversed", "scaleanchor": "x"})
    return figure_json(fig)


def truth_parameters(title: str, rows: list[dict]) -> dict:
    """Estimate minus truth with one reported sd, per comparable identified parameter; one panel
    per unit present (mm, deg)."""
    units = [u for u in ("mm", "deg") if any(r["unit"] == u and r["identified"] for r in rows)]
    if not units:
        raise NoData("no identified parameter is comparable with the truth")
    fig = make_subplots(rows=len(units), cols=1, vertical_spacing=0.2,
                        subplot_titles=[f"{'lengths' if u == 'mm' else 'angles'}: estimate − truth [{u}]"
                                        for u in units])
    for row, unit in enumerate(units, start=1):
        sel = [r for r in rows if r["unit"] == unit and r["identified"]]
        fig.add_trace(go.Bar(x=[r["name"] for r in sel], y=[r["error"] for r in sel],
                             error_y={"type": "data", "array": [r["std"] or 0 for r in sel], "visible": True,
                                      "color": "#333"}, marker_color=METHOD_COLORS["lm"], name=unit,
                             hovertemplate="%{x}: %{y:.4f} " + unit + "<extra></extra>"), row=row, col=1)
    _style(fig, title=title, showlegend=False, height=300 + 260 * (len(units) - 1))
    return figure_json(fig)


JOB_PLOTS = {"errors": point_errors, "histogram": histogram, "ecdf": ecdf, "parameters": parameters,
             "rounds": rounds, "correlation": correlation}
COMPARE_PLOTS = {"bars": compare_bars, "errors": compare_errors, "ecdf": compare_ecdf, "rounds": compare_rounds}


# --- errors over the workspace, validations ---------------------------------------------------

def workspace_figure(title: str, xyz: np.ndarray, errors: np.ndarray, split: list | None,
                     vectors: np.ndarray | None) -> dict:
    """3-D scatter of the calibrated tool points (base frame, mm) coloured by the error after
    calibration (mm); test points as diamonds; dx, dy, dz in the hover for 3-D data."""
    fig = go.Figure()
    idx = np.arange(len(xyz))
    err = np.abs(np.asarray(errors, dtype=float))
    hover = "point %{customdata[0]}<br>error %{customdata[1]:.4f} mm"
    custom = [idx, err]
    if vectors is not None:
        custom += [vectors[:, 0], vectors[:, 1], vectors[:, 2]]
        hover += "<br>dx %{customdata[2]:.4f}, dy %{customdata[3]:.4f}, dz %{customdata[4]:.4f} mm"
    custom = np.column_stack(custom)
    groups = [("all", np.ones(len(xyz), bool))] if split is None else \
        [(s, np.array([v == s for v in split])) for s in ("train", "test")]
    top = float(np.quantile(err, 0.98)) if len(err) else 1.0
    first = True
    for name, sel in groups:
        if not sel.any():
            continue
        fig.add_trace(go.Scatter3d(
            x=xyz[sel, 0], y=xyz[sel, 1], z=xyz[sel, 2], mode="markers", name=name, customdata=custom[sel],
            marker={"size": 4 if name != "test" else 5, "symbol": "diamond" if name == "test" else "circle",
                    "color": err[sel], "colorscale": "Turbo", "cmin": 0.0, "cmax": top or 1.0,
                    "showscale": first, "colorbar": {"title": {"text": "error [mm]"}, "thickness": 12}},
            hovertemplate=hover + "<extra>" + name + "</extra>"))
        first = False
    _style(fig, title=title, scene={"xaxis_title": "x [mm]", "yaxis_title": "y [mm]", "zaxis_title": "z [mm]",
                                    "aspectmode": "data"})
    fig.update_layout(margin={"l": 10, "r": 10, "t": 40, "b": 10}, scene_camera={"eye": {"x": 1.5, "y": 1.5, "z": 1.1}})
    return figure_json(fig)


def workspace(job: CalibrationJob, result: CalibrationResult, positions: np.ndarray | None) -> dict:
    """A job's errors after calibration over the workspace; ``positions`` (N, 3) mm are the
    calibrated tool points of the session's poses in the base frame (``crud.workspace_points``),
    None when the job stored no model file."""
    if positions is None:
        raise NoData(f"job {job.id} has no stored model file to place its points")
    points = result.data["points"]
    vectors = np.array([[p["dx"], p["dy"], p["dz"]] for p in points]) if points and "dx" in points[0] else None
    return workspace_figure(_title(job, "error after calibration over the workspace (◆ test)"), positions,
                            np.array([p["after"] for p in points]), [p["split"] for p in points], vectors)


def validation_errors(validation) -> dict:
    """A validation's error per point: the nominal robot (its set-up registered on the session), the
    model's geometric part alone and the whole model."""
    points = validation.data["points"]
    idx = np.array([p["index"] for p in points], np.int32)
    fig = go.Figure()
    algorithm = validation.data.get("algorithm") or ""
    traces = [("geometric", "geometric part", FALLBACK_COLOR), ("after", "model", method_color(algorithm))]
    if points and "nominal" in points[0]:          # validations stored before the nominal baseline have none
        traces.insert(0, ("nominal", "nominal robot", BEFORE_COLOR))
    for key, name, color in traces:
        fig.add_trace(go.Scattergl(x=idx, y=np.array([p[key] for p in points], np.float32), mode="markers",
                                   name=name, marker={"size": 5, "color": color},
                                   hovertemplate="point %{x}: %{y:.4f} mm<extra>" + name + "</extra>"))
    _style(fig, title=f"validation {validation.id} of job {validation.job_id} on session "
                      f"{validation.session_id}: error per point", xaxis_title="point index",
           yaxis_title="error [mm]")
    return figure_json(fig)


def validation_workspace(validation, positions: np.ndarray | None) -> dict:
    """A validation's errors over the workspace; ``positions`` as for :func:`workspace` (the
    validated session's poses through the job's model)."""
    if positions is None:
        raise NoData(f"job {validation.job_id} has no stored model file to place its points")
    points = validation.data["points"]
    vectors = np.array([[p["dx"], p["dy"], p["dz"]] for p in points]) if points and "dx" in points[0] else None
    split = None if points[0]["split"] is None else [p["split"] for p in points]
    return workspace_figure(f"validation {validation.id}: error over the workspace", positions,
                            np.array([p["after"] for p in points]), split, vectors)


# figures that also take the calibrated tool points of the session's poses (crud.workspace_points)
JOB_POSITION_PLOTS = {"workspace": workspace}
VALIDATION_PLOTS = {"errors": validation_errors}
VALIDATION_POSITION_PLOTS = {"workspace": validation_workspace}

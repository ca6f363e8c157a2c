"""The ISO 9283 report as one printable HTML page: tables and inline SVG figures, no script.

:func:`report_html` takes the :func:`calib_core.robot.iso9283.iso_report` dictionary and returns a
self-contained document (styles inline, figures as SVG, nothing loaded from elsewhere), so it
prints and archives as it is and passes a Content-Security-Policy that forbids scripts.
Figures: AP_p and RP_l per pose, before and after, as grouped bars; the attained positions of
each pose around the commanded one in two projections (x-y and x-z, mm), with the barycentre
and the RP_l circle.
"""
from __future__ import annotations

from html import escape

import numpy as np

SERIES = (("before", "measured", "#7b8794"), ("after_predicted", "after, predicted", "#e8822d"),
          ("after_measured", "after, measured", "#2f7ed8"))
POSITION_KEYS = ("AP_p", "AP_x", "AP_y", "AP_z", "l_mean", "S_l", "RP_l")
ORIENTATION_KEYS = ("AP_a", "AP_b", "AP_c", "RP_a", "RP_b", "RP_c")

_STYLE = """
body { font: 13px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, Helvetica, Arial, sans-serif; color: #1f2933;
       margin: 2rem auto; max-width: 1050px; padding: 0 1rem; }
h1 { font-size: 1.5rem; margin: 0 0 .2rem; } h2 { font-size: 1.1rem; margin: 1.6rem 0 .5rem; border-bottom: 1px solid #cbd2d9; }
table { border-collapse: collapse; width: 100%; margin: .4rem 0 1rem; }
th, td { border: 1px solid #d9dee3; padding: .25rem .45rem; text-align: right; font-variant-numeric: tabular-nums; }
th:first-child, td:first-child { text-align: left; } thead th { background: #f0f3f6; }
.muted { color: #616e7c; } .figs { display: flex; flex-wrap: wrap; gap: .8rem; }
.pose { display: inline-flex; gap: .3rem; border: 1px solid #e4e7eb; border-radius: 4px; padding: .2rem; }
.legend span { display: inline-block; margin-right: 1rem; } .swatch { display: inline-block; width: .8rem; height: .8rem;
       margin-right: .3rem; vertical-align: -1px; }
svg text { font: 11px system-ui, sans-serif; fill: #3e4c59; }
@media print { body { margin: 0; max-width: none; } h2 { break-after: avoid; } .pose { break-inside: avoid; } }
"""


def _fmt(v, digits=4) -> str:
    return "—" if v is None else f"{v:.{digits}f}"


def _bars(report: dict, key: str, title: str) -> str:
    """Grouped bars of ``key`` per pose, one bar per series present (SVG)."""
    series = [(k, label, colour) for k, label, colour in SERIES if report.get(k)]
    poses = [s["pose"] for s in report["before"]["poses"]]
    values = {k: [s[key] for s in report[k]["poses"]] for k, _, _ in series}
    top = max(max(abs(v) for v in vals) for vals in values.values()) or 1.0
    w, h, left, bottom = 480, 220, 48, 28
    group = (w - left - 10) / len(poses)
    bar = group * 0.8 / len(series)
    parts = [f'<svg width="{w}" height="{h}" viewBox="0 0 {w} {h}" role="img" aria-label="{escape(title)}">',
             f'<text x="{left}" y="12">{escape(title)} [mm]</text>']
    for t in np.linspace(0, top, 5):
        y = h - bottom - (h - bottom - 24) * t / top
        parts.append(f'<line x1="{left}" x2="{w - 10}" y1="{y:.1f}" y2="{y:.1f}" stroke="#e4e7eb"/>'
                     f'<text x="{left - 4}" y="{y + 4:.1f}" text-anchor="end">{t:.3g}</text>')
    for i, p in enumerate(poses):
        x0 = left + i * group + group * 0.1
        for j, (k, _, colour) in enumerate(series):
            v = abs(values[k][i])
            hh = (h - bottom - 24) * v / top
            parts.append(f'<rect x="{x0 + j * bar:.1f}" y="{h - bottom - hh:.1f}" width="{bar * 0.92:.1f}" '
                         f'height="{hh:.1f}" fill="{colour}"><title>P{p} {escape(k)}: {v:.4f} mm</title></rect>')
        parts.append(f'<text x="{left + (i + 0.5) * group:.1f}" y="{h - 10}" text-anchor="middle">P{p}</text>')
    parts.append("</svg>")
    return "".join(parts)


def _cloud(report: dict, index: int, axes: tuple[int, int]) -> str:
    """Attained positions of one pose around the commanded one, one projection (SVG)."""
    names = "xyz"
    series = [(k, colour) for k, _, colour in SERIES if report.get(k)]
    pts = {k: np.array(report[k]["poses"][index]["deviations"])[:, axes] for k, _ in series}
    span = max(max(np.abs(v).max() for v in pts.values()), 1e-3) * 1.15
    size, pad = 210, 26
    scale = (size - 2 * pad) / (2 * span)

    def xy(v):
        return pad + (v[0] + span) * scale, size - pad - (v[1] + span) * scale
    pose = report["before"]["poses"][index]["pose"]
    parts = [f'<svg width="{size}" height="{size}" viewBox="0 0 {size} {size}" role="img" '
             f'aria-label="P{pose} attained positions, {names[axes[0]]}-{names[axes[1]]}">',
             f'<rect x="{pad}" y="{pad}" width="{size - 2 * pad}" height="{size - 2 * pad}" fill="none" stroke="#cbd2d9"/>',
             f'<text x="{pad}" y="14">P{pose}: d{names[axes[0]]}, d{names[axes[1]]} [mm]</text>',
             f'<text x="{size - pad}" y="{size - 8}" text-anchor="end">±{span:.3g}</text>']
    cx, cy = xy((0.0, 0.0))
    parts.append(f'<path d="M{cx - 6:.1f},{cy:.1f}h12M{cx:.1f},{cy - 6:.1f}v12" stroke="#1f2933" stroke-width="1.5">'
                 '<title>commanded</title></path>')
    for k, colour in series:
        for v in pts[k]:
            x, y = xy(v)
            parts.append(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="2.2" fill="{colour}" fill-opacity="0.75"/>')
        s = report[k]["poses"][index]
        bary = np.array(s["barycentre"]) - np.array(s["commanded"])
        bx, by = xy(bary[list(axes)])
        parts.append(f'<circle cx="{bx:.1f}" cy="{by:.1f}" r="{max(s["RP_l"] * scale, 1.0):.1f}" fill="none" '
                     f'stroke="{colour}" stroke-dasharray="3,2"><title>{escape(k)}: barycentre and RP_l '
                     f'{s["RP_l"]:.4f} mm</title></circle>')
    parts.append("</svg>")
    return "".join(parts)


def _table(report: dict) -> str:
    keys = POSITION_KEYS + (ORIENTATION_KEYS if report["orientation"] else ())
    head = "".join(f"<th>{k}</th>" for k in keys)
    rows = []
    for k, label, _ in SERIES:
        part = report.get(k)
        if not part:
            continue
        for s in part["poses"]:
            rows.append(f"<tr><td>P{s['pose']} {escape(label)}</td><td>{s['n']}</td>" +
                        "".join(f"<td>{_fmt(s[c])}</td>" for c in keys) + "</tr>")
    return (f"<table><thead><tr><th>pose</th><th>n</th>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>")


def report_html(report: dict, title: str = "") -> str:
    """The printable report (see the module docstring)."""
    series = [(k, label, colour) for k, label, colour in SERIES if report.get(k)]
    legend = "".join(f'<span><i class="swatch" style="background:{c}"></i>{escape(label)}</span>'
                     for _, label, c in series)
    summary = "".join(f"<tr><td>{escape(label)}</td>" + "".join(
        f"<td>{_fmt(report[k]['summary'].get(c))}</td>" for c in ("AP_p", "RP_l")) + "</tr>"
        for k, label, _ in series)
    model = report.get("model")
    clouds = "".join(f'<div class="pose">{_cloud(report, i, (0, 1))}{_cloud(report, i, (0, 2))}</div>'
                     for i in range(len(report["before"]["poses"])))
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>ISO 9283 report {escape(title)}</title>
<style>{_STYLE}</style></head>
<body>
<h1>ISO 9283 pose accuracy and repeatability</h1>
<p class="muted">{escape(title)} · {report['standard']} · {report['n_poses']} poses, {report['n_cycles']} cycles ·
positions in mm in the robot base frame, angles in degrees{' · model: ' + escape(str(model['algorithm'])) + ' on ' + escape(model['robot']) if model else ''}</p>
<h2>Summary (largest over the poses)</h2>
<table><thead><tr><th>campaign</th><th>AP_p</th><th>RP_l</th></tr></thead><tbody>{summary}</tbody></table>
<p class="legend">{legend}</p>
<div class="figs">{_bars(report, 'AP_p', 'Pose accuracy AP_p')}{_bars(report, 'RP_l', 'Pose repeatability RP_l')}</div>
<h2>Per pose</h2>
{_table(report)}
<h2>Attained positions around the commanded pose</h2>
<p class="muted">Deviations from the commanded position (cross), the barycentre and the RP_l circle (dashed) of each campaign.</p>
<div class="figs">{clouds}</div>
<h2>Definitions</h2>
<p>Clause 7.2.1: AP_x = x̄ − x_c (y, z alike), AP_p = |AP|, barycentre x̄ = mean of the n attained positions;
AP_a = ā − a_c (b, c alike). Clause 7.2.2: l_j = |x_j − x̄|, RP_l = l̄ + 3 S_l with S_l = √(Σ(l_j − l̄)² / (n − 1));
RP_a = ±3 S_a. “After, predicted”: each reading moved by the correction the model predicts at its commanded joints
(RP unchanged); “after, measured”: the campaign run again with the compensated commands.</p>
<p class="muted">Generated by ArmCal.</p>
</body></html>
"""


__all__ = ["report_html"]

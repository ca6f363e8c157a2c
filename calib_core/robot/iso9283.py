"""ISO 9283 pose accuracy (AP) and pose repeatability (RP) from a measurement campaign.

ISO 9283:1998 (manipulating industrial robots, performance criteria), clause 7.2: each test
pose is approached ``n`` times (30 cycles, clause 6); per pose, with ``x_j`` the attained and
``x_c`` the commanded positions (mm, base frame):

* barycentre ``x̄ = mean_j x_j`` (and ``ȳ``, ``z̄``);
* pose accuracy (7.2.1): ``AP_x = x̄ - x_c`` (likewise y, z) and ``AP_p = |(AP_x, AP_y, AP_z)|``;
  for orientation ``AP_a = ā - a_c`` (likewise b, c);
* pose repeatability (7.2.2): ``l_j = |x_j - x̄|``, ``RP_l = l̄ + 3 S_l`` with
  ``S_l = sqrt(sum (l_j - l̄)^2 / (n - 1))``; for orientation ``RP_a = 3 S_a`` with
  ``S_a = sqrt(sum (a_j - ā)^2 / (n - 1))`` (the standard writes it as ``± 3 S_a``).

Orientation is given by the angles ``a, b, c`` (deg) about the base frame's x, y, z axes,
``R = Rz(c) Ry(b) Rx(a)``; an angle's deviations are taken from its commanded value and wrapped
into (-180, 180] before averaging, so that a pose near +-180 deg does not split.

The measurement file (CSV) has ``pose, cycle, x_c, y_c, z_c, x, y, z`` (commanded and attained,
mm, robot base frame), optionally ``a_c, b_c, c_c, a, b, c`` (deg) and ``q1..qn`` (the
commanded joints, deg, as in the plan file). With a calibrated model, :func:`predicted_after`
gives what the same campaign would attain with the commands compensated by that model (first
order: each reading moves by the correction the model predicts at its commanded joints, which is
the same for every cycle of a pose, so RP does not change); a second measured campaign (the
compensated program run on the robot) gives the measured after.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from calib_core.models.frames import abc_to_matrix, matrix_to_abc
from calib_core.io.errors import DatasetError
from calib_core.io.table import read_number_table
from calib_core.use.model_file import CalibratedModel
from calib_core.use.pose_compensate import default_tcp, model_pose_function

POSITION = ("x_c", "y_c", "z_c", "x", "y", "z")
ORIENTATION = ("a_c", "b_c", "c_c", "a", "b", "c")
STANDARD = "ISO 9283:1998"


@dataclass
class Measurements:
    """One ISO 9283 campaign's readings.

    Attributes
    ----------
    pose, cycle : ndarray (N,) int
    commanded, attained : ndarray (N, 3) mm
    commanded_abc, attained_abc : ndarray (N, 3) deg or None
    joints : ndarray (N, nj) rad or None
        Commanded joints (columns q1..qn in degrees).
    lines : ndarray (N,) int
        File line of each row (for messages).
    """

    pose: np.ndarray
    cycle: np.ndarray
    commanded: np.ndarray
    attained: np.ndarray
    commanded_abc: np.ndarray | None = None
    attained_abc: np.ndarray | None = None
    joints: np.ndarray | None = None
    lines: np.ndarray | None = None

    @property
    def has_orientation(self) -> bool:
        return self.attained_abc is not None


def read_measurements(text: str, n_joints: int = 6) -> Measurements:
    """An ISO 9283 measurement file (see the module docstring); errors name the row, line and column.

    Checks: every needed column is there and numeric, pose and cycle are positive integers, no
    (pose, cycle) repeats, every pose has the same commanded pose in all its cycles and at least
    two cycles.
    """
    table = read_number_table(text)
    need = ["pose", "cycle", *POSITION]
    missing = table.missing(need)
    if missing:
        raise DatasetError(f"header: an ISO 9283 measurement file needs {', '.join(need)}; missing "
                           f"{', '.join(missing)}", line=table.header_line)
    partial = [c for c in ORIENTATION if c in table.header]
    if partial and len(partial) != len(ORIENTATION):
        raise DatasetError(f"header: orientation needs all of {', '.join(ORIENTATION)}; got {', '.join(partial)}",
                           line=table.header_line)
    qcols = [f"q{j + 1}" for j in range(n_joints)]
    has_q = table.has(qcols)
    wanted = need + (list(ORIENTATION) if partial else []) + (qcols if has_q else [])
    a = table.values(wanted, positive=["pose", "cycle"])
    col = {c: a[:, i] for i, c in enumerate(wanted)}
    m = Measurements(col["pose"].astype(int), col["cycle"].astype(int),
                     np.column_stack([col[c] for c in POSITION[:3]]), np.column_stack([col[c] for c in POSITION[3:]]),
                     np.column_stack([col[c] for c in ORIENTATION[:3]]) if partial else None,
                     np.column_stack([col[c] for c in ORIENTATION[3:]]) if partial else None,
                     np.radians(np.column_stack([col[c] for c in qcols])) if has_q else None, table.lines)
    _check(m)
    return m


def _check(m: Measurements) -> None:
    seen = {}
    for i, key in enumerate(zip(m.pose, m.cycle)):
        if key in seen:
            raise DatasetError(f"pose {key[0]}, cycle {key[1]} is already on line {seen[key]}", row=i + 1,
                               line=int(m.lines[i]))
        seen[key] = int(m.lines[i])
    for p in np.unique(m.pose):
        rows = np.flatnonzero(m.pose == p)
        if len(rows) < 2:
            raise DatasetError(f"pose {p} has {len(rows)} cycle; repeatability needs at least 2", row=int(rows[0]) + 1,
                               line=int(m.lines[rows[0]]))
        for name, arr, tol in (("x_c, y_c, z_c", m.commanded, 1e-6), ("a_c, b_c, c_c", m.commanded_abc, 1e-6),
                               ("q1..", m.joints, 1e-9)):
            if arr is None:
                continue
            off = np.flatnonzero(np.abs(arr[rows] - arr[rows[0]]).max(axis=1) > tol)
            if len(off):
                i = rows[off[0]]
                raise DatasetError(f"pose {p}: the commanded {name} differ from its first cycle's (line "
                                   f"{int(m.lines[rows[0]])})", row=i + 1, line=int(m.lines[i]), column=name.split(",")[0])


def _wrap(deg: np.ndarray) -> np.ndarray:
    return (np.asarray(deg) + 180.0) % 360.0 - 180.0


def pose_statistics(m: Measurements) -> list[dict]:
    """Per pose (in pose order): ``pose, n, commanded, barycentre, AP_p, AP_x, AP_y, AP_z,
    l_mean, S_l, RP_l`` (mm) and, with orientation, ``commanded_abc, mean_abc, AP_a, AP_b, AP_c,
    S_a, S_b, S_c, RP_a, RP_b, RP_c`` (deg); also the attained deviations from the commanded
    position (``deviations``, mm) for the figures."""
    out = []
    for p in np.unique(m.pose):
        rows = np.flatnonzero(m.pose == p)
        att, cmd = m.attained[rows], m.commanded[rows[0]]
        n = len(rows)
        bary = att.mean(axis=0)
        ap = bary - cmd
        l = np.linalg.norm(att - bary, axis=1)
        s_l = float(np.sqrt(np.sum((l - l.mean()) ** 2) / (n - 1)))
        row = {"pose": int(p), "n": int(n), "commanded": cmd.tolist(), "barycentre": bary.tolist(),
               "AP_p": float(np.linalg.norm(ap)), "AP_x": float(ap[0]), "AP_y": float(ap[1]), "AP_z": float(ap[2]),
               "l_mean": float(l.mean()), "S_l": s_l, "RP_l": float(l.mean() + 3.0 * s_l),
               "deviations": (att - cmd).tolist()}
        if m.has_orientation:
            c_abc = m.commanded_abc[rows[0]]
            d = _wrap(m.attained_abc[rows] - c_abc)
            mean = d.mean(axis=0)
            s = np.sqrt(np.sum((d - mean) ** 2, axis=0) / (n - 1))
            row.update({"commanded_abc": c_abc.tolist(), "mean_abc": (c_abc + mean).tolist(),
                        "AP_a": float(mean[0]), "AP_b": float(mean[1]), "AP_c": float(mean[2]),
                        "S_a": float(s[0]), "S_b": float(s[1]), "S_c": float(s[2]),
                        "RP_a": float(3 * s[0]), "RP_b": float(3 * s[1]), "RP_c": float(3 * s[2])})
        out.append(row)
    return out


def summary(stats: list[dict]) -> dict:
    """The largest AP_p and RP_l over the poses (mm), and AP_a/b/c, RP_a/b/c (deg) when present."""
    keys = ["AP_p", "RP_l"] + (["AP_a", "AP_b", "AP_c", "RP_a", "RP_b", "RP_c"] if "AP_a" in stats[0] else [])
    return {k: float(max(abs(s[k]) for s in stats)) for k in keys}


def predicted_after(m: Measurements, model: CalibratedModel, tcp: np.ndarray | None = None) -> Measurements:
    """The campaign as the model predicts it with compensated commands (see the module docstring).

    Each reading moves by ``x_c - p_model(q)`` (and turns by ``R_c R_model(q)^T``), with ``q`` the
    row's commanded joints; needs the ``q1..qn`` columns.
    """
    if m.joints is None:
        raise ValueError(f"model: a prediction after compensation needs the commanded joints, columns "
                         f"q1..q{model.robot.n_joints} (as in the plan file)")
    if m.joints.shape[1] != model.robot.n_joints:
        raise ValueError(f"model: the file has {m.joints.shape[1]} joints, the model's robot {model.robot.n_joints}")
    tcp = default_tcp(model) if tcp is None else tcp
    R, p, _ = model_pose_function(model, tcp)(m.joints)
    attained = m.attained + (m.commanded - p)
    abc = None
    if m.has_orientation:
        turn = abc_to_matrix(m.commanded_abc) @ np.swapaxes(R, 1, 2)
        abc = matrix_to_abc(turn @ abc_to_matrix(m.attained_abc))
        abc = m.commanded_abc + _wrap(abc - m.commanded_abc)
    return replace(m, attained=attained, attained_abc=abc)


def iso_report(before: Measurements, *, model: CalibratedModel | None = None, after: Measurements | None = None,
               tcp: np.ndarray | None = None) -> dict:
    """The ISO 9283 report: ``before`` (the measured campaign), ``after_predicted`` (with a model)
    and ``after_measured`` (with a second campaign of the same poses), each ``{"poses": [...],
    "summary": {...}}``."""
    if after is not None:
        a, b = sorted(set(after.pose)), sorted(set(before.pose))
        if a != b:
            raise ValueError(f"after: poses {a} do not match the first campaign's {b}")
        for p in b:
            if np.abs(after.commanded[after.pose == p][0] - before.commanded[before.pose == p][0]).max() > 1e-3:
                raise ValueError(f"after: pose {p} is commanded elsewhere than in the first campaign")
    out = {"standard": STANDARD, "clauses": {"AP": "7.2.1", "RP": "7.2.2"},
           "units": {"position": "mm", "orientation": "deg"},
           "n_poses": int(len(np.unique(before.pose))), "n_cycles": int(len(np.unique(before.cycle))),
           "orientation": before.has_orientation}
    for key, m in (("before", before), ("after_predicted", predicted_after(before, model, tcp) if model else None),
                   ("after_measured", after)):
        if m is None:
            out[key] = None
            continue
        stats = pose_statistics(m)
        out[key] = {"poses": stats, "summary": summary(stats)}
    if model is not None:
        out["model"] = {"robot": model.robot.key, "algorithm": model.document.get("algorithm"),
                        "prediction": model.tool_prediction}
    return out


def format_report(report: dict) -> str:
    """A readable table of :func:`iso_report`."""
    lines = [f"{report['standard']}: {report['n_poses']} poses, {report['n_cycles']} cycles "
             f"(AP clause {report['clauses']['AP']}, RP clause {report['clauses']['RP']}; mm, deg)"]
    for key, title in (("before", "measured"), ("after_predicted", "after compensation, predicted by the model"),
                       ("after_measured", "after compensation, measured")):
        part = report.get(key)
        if not part:
            continue
        lines += ["", title, f"{'pose':>4}{'n':>4}{'AP_p':>9}{'AP_x':>9}{'AP_y':>9}{'AP_z':>9}{'RP_l':>9}"
                  + ("".join(f"{k:>8}" for k in ("AP_a", "AP_b", "AP_c", "RP_a", "RP_b", "RP_c"))
                     if report["orientation"] else "")]
        for s in part["poses"]:
            lines.append(f"{'P' + str(s['pose']):>4}{s['n']:>4}" + "".join(f"{s[k]:>9.4f}" for k in
                         ("AP_p", "AP_x", "AP_y", "AP_z", "RP_l"))
                         + ("".join(f"{s[k]:>8.4f}" for k in ("AP_a", "AP_b", "AP_c", "RP_a", "RP_b", "RP_c"))
                            if report["orientation"] else ""))
        lines.append("largest: " + ", ".join(f"{k} {v:.4f}" for k, v in part["summary"].items()))
    return "\n".join(lines)


__all__ = ["Measurements", "read_measurements", "pose_statistics", "summary", "predicted_after", "iso_report",
           "format_report", "STANDARD"]

"""A measurement campaign as a robot program: joint-angle tables in, joint moves out.

The table is CSV with ``q1..qn`` (degrees, or radians with ``angle_unit='rad'``): the poses of
``armcal plan``, the ISO 9283 plan (``pose, cycle`` columns too) or the commands of ``armcal
compensate`` (``x, y, z`` too). Each row becomes a measurement pose: an optional approach pose
(every joint ``approach`` degrees below, clipped to the limits, so that each joint arrives from
the same side, as ISO 9283 asks), the pose, and a dwell for the tracker reading. The comment
before each move names the pose (``pose 7 (row 7)``, ``ISO 9283 cycle 3, P5 (row 12)``) so that
the tracker's file can be matched back to the rows.
"""
from __future__ import annotations

import csv
import io
from dataclasses import dataclass

import numpy as np

from calib_core.io.errors import DatasetError
from calib_core.io.table import read_number_table
from calib_core.robot.programs import CampaignMove, CampaignOptions
from calib_core.robot.programs.base import fmt
from calib_core.models.robots import RobotModel


@dataclass
class CampaignTable:
    """Rows of a campaign table.

    Attributes
    ----------
    joints : ndarray (N, nj) deg
    pose, cycle : ndarray (N,) int or None
        ISO 9283 pose number (1-5) and cycle, when the table has them.
    targets : ndarray (N, 3) mm or None
        Target points of a compensated command list (``x, y, z``).
    """

    joints: np.ndarray
    pose: np.ndarray | None = None
    cycle: np.ndarray | None = None
    targets: np.ndarray | None = None


def read_campaign(text: str, robot: RobotModel, angle_unit: str = "deg") -> CampaignTable:
    """The rows of a campaign table, checked against the robot's joint limits (errors name the
    row, line and column)."""
    if angle_unit not in ("deg", "rad"):
        raise ValueError(f"angle_unit: expected deg or rad, got {angle_unit!r}")
    table = read_number_table(text)
    qcols = [f"q{j + 1}" for j in range(robot.n_joints)]
    missing = table.missing(qcols)
    if missing:
        raise DatasetError(f"header: a campaign needs columns {', '.join(qcols)}; missing {', '.join(missing)}",
                           line=table.header_line)
    iso = table.has(["pose", "cycle"])
    comp = table.has(list("xyz"))
    joints, pose, cycle, targets = [], [], [], []
    scale = 1.0 if angle_unit == "deg" else 180.0 / np.pi
    lo, hi = np.degrees(robot.joint_limits.T)
    for row in table.rows():
        q = np.array(row.numbers(qcols)) * scale
        outside = np.flatnonzero((q < lo - 1e-9) | (q > hi + 1e-9))
        if len(outside):
            j = outside[0]
            raise DatasetError(f"{q[j]:.4f} deg is outside the joint limits [{lo[j]:.1f}, {hi[j]:.1f}]",
                               row=row.row, line=row.line, column=qcols[j])
        joints.append(q)
        if iso:
            p, c = row.numbers(["pose", "cycle"], integer=["pose", "cycle"])
            pose.append(int(p))
            cycle.append(int(c))
        if comp:
            targets.append(row.numbers(list("xyz")))
    if not joints:
        raise DatasetError("the file has a header but no rows")
    return CampaignTable(np.array(joints), np.array(pose) if iso else None, np.array(cycle) if iso else None,
                         np.array(targets) if comp else None)


def campaign_moves(table: CampaignTable, robot: RobotModel, approach_deg: float = 0.0) -> list[CampaignMove]:
    """The moves of a campaign: per row an approach (when ``approach_deg`` > 0) and the pose."""
    if not (np.isfinite(approach_deg) and 0 <= approach_deg <= 30):
        raise ValueError(f"approach: expected 0 to 30 deg, got {approach_deg!r}")
    lo, hi = np.degrees(robot.joint_limits.T)
    moves = []
    for i, q in enumerate(table.joints):
        row = i + 1
        if table.pose is not None:
            name, what = f"iso_p{table.pose[i]}", f"ISO 9283 cycle {table.cycle[i]}, P{table.pose[i]} (row {row})"
        else:
            name, what = f"armcal_p{row}", f"pose {row} (row {row})"
            if table.targets is not None:
                what += ", target " + ", ".join(f"{v:.3f}" for v in table.targets[i]) + " mm"
        if approach_deg > 0:
            moves.append(CampaignMove(name + "a", np.clip(q - approach_deg, lo, hi), f"{what}: approach", False))
        moves.append(CampaignMove(name, q, what, True))
    return moves


def write_program(language, table: CampaignTable, robot: RobotModel, options: CampaignOptions,
                  approach_deg: float = 0.0) -> str:
    """The campaign as a program in ``language`` (a :data:`robot_programs.LANGUAGES` module)."""
    if not (np.isfinite(options.dwell) and 0 <= options.dwell <= 600):
        raise ValueError(f"dwell: expected 0 to 600 s, got {options.dwell!r}")
    return language.write_campaign(campaign_moves(table, robot, approach_deg), options)


def table_csv(joints_deg: np.ndarray, **columns) -> str:
    """CSV of extra ``columns`` (name -> (N,) values) then ``q1..qn`` (deg)."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    names = list(columns)
    w.writerow(names + [f"q{j + 1}" for j in range(joints_deg.shape[1])])
    for i, q in enumerate(joints_deg):
        w.writerow([columns[n][i] for n in names] + [fmt(v, 6) for v in q])
    return out.getvalue()


__all__ = ["CampaignTable", "read_campaign", "campaign_moves", "write_program", "table_csv"]

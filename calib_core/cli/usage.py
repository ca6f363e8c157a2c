"""``armcal`` commands that use a calibrated model file: export, predict, compensate, validate.

:func:`add_commands` registers them on the core parser (``calib_core.cli.main``); every command
reads a model file written by ``armcal calibrate ... --save-model MODEL.json``.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from calib_core.use.compensate import compensate, predict_table, read_table
from calib_core.use.export import export, export_summary
from calib_core.io.lasertracker import read_lasertracker
from calib_core.io.read import read_dataset
from calib_core.use.model_file import CalibratedModel, each_once
from calib_core.io.table import read_number_table
from calib_core.use.orientation import has_orientation
from calib_core.use.pose_compensate import compensate_frames
from calib_core.use.pose_table import predict_targets_table, read_target_frames
from calib_core.use.validate import format_validation, validate


def _write(text: str, out: str | None) -> None:
    if out:
        Path(out).write_text(text)
        print(f"wrote {out}", file=sys.stderr)
    else:
        sys.stdout.write(text)


def _read(path: str) -> str:
    return Path(path).read_text()


def cmd_export(args) -> int:
    model = CalibratedModel.load(args.model)
    template = _read(args.template) if args.template else None
    _write(export(model, args.format, template), args.out)
    summary = export_summary(model)
    if args.format != "json" and summary["note"]:
        print(f"note: {summary['note']}", file=sys.stderr)
    return 0


def _tool(text: str | None):
    """``--tool X,Y,Z`` (mm, flange frame) -> (3,) or None."""
    if text is None:
        return None
    try:
        values = np.array([float(v) for v in text.split(",")])
    except ValueError:
        values = np.array([])
    if values.shape != (3,) or not np.all(np.isfinite(values)):
        raise ValueError(f"--tool: expected X,Y,Z in mm (flange frame), got {text!r}")
    return values


def _notes(model: CalibratedModel, joints: np.ndarray, tool) -> None:
    """Standard error: what a prediction for another tool leaves out, and poses out of region."""
    if tool is not None:
        moved = [f"{t['name']}: {t['transfer']}" for t in model.transfer]
        print("note: another tool point: the geometry moves with it" + (f"; {each_once(moved)}" if moved else ""),
              file=sys.stderr)
    elif model.tool_prediction != "full":
        print("note: a cable model's non-geometric correction acts on lengths; the points are its "
              "calibrated geometry's", file=sys.stderr)
    inside = model.in_region(joints)
    if inside is None:
        print("note: the model file has no calibrated region (written before ArmCal stored it)", file=sys.stderr)
    elif not inside.all():
        print(f"note: {int((~inside).sum())} of {len(inside)} poses lie outside the calibrated region "
              "(in_region 0): the calibration was not measured there", file=sys.stderr)


def cmd_predict(args) -> int:
    model = CalibratedModel.load(args.model)
    joints, _ = read_table(_read(args.poses), model.robot.n_joints, targets=False, angle_unit=args.angle_unit)
    tool = _tool(args.tool)
    several = tool is None and (len(model.targets) > 1 or model.measurement == "pose")
    _write(predict_targets_table(model, joints) if several else predict_table(model, joints, tool), args.out)
    _notes(model, joints, tool)
    return 0


def cmd_compensate(args) -> int:
    model = CalibratedModel.load(args.model)
    text = _read(args.targets)
    frames = has_orientation(read_number_table(text))
    units = {"angle_unit": args.angle_unit, "length_unit": args.length_unit}
    if frames:
        start, targets = read_target_frames(text, model.robot.n_joints, **units)
    else:
        start, targets = read_table(text, model.robot.n_joints, targets=True, **units)
    start_pose = None if args.start is None else _pose(args.start, model.robot.n_joints, args.angle_unit)
    if start_pose is not None and start is not None:
        raise ValueError("--start: the targets file gives nominal solutions (q1..qn); --start is for the "
                         "nominal inverse kinematics without them")
    tool = _tool(args.tool)
    try:
        model.target_index(args.target)
    except ValueError as exc:
        raise ValueError(f"--{exc}") from None
    if frames and tool is not None:
        raise ValueError("--tool: target frames are for a calibrated target (--target), not another tool point")
    options = {"start_pose": start_pose, "max_change_deg": args.max_change,
               "nominal_tolerance_mm": args.nominal_tolerance, "target": args.target}
    result = compensate_frames(model, targets, start, **options) if frames else \
        compensate(model, targets, start, damping=args.damping, tool=tool, **options)
    _write(json.dumps(result.to_dict()) + "\n" if args.json else result.to_csv(), args.out)
    print(result.summary_line(), file=sys.stderr)
    if tool is not None:
        _notes(model, result.joints[:0], tool)
    return 0


def _pose(text: str, n_joints: int, angle_unit: str):
    """``--start q1,...,qn`` in the file's angle unit -> (n,) rad."""
    try:
        values = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise ValueError(f"--start: expected {n_joints} comma-separated joint angles, got {text!r}") from None
    if values.shape != (n_joints,):
        raise ValueError(f"--start: expected {n_joints} joint angles, got {len(values)}")
    return np.radians(values) if angle_unit == "deg" else values


def cmd_validate(args) -> int:
    model = CalibratedModel.load(args.model)
    if Path(args.data).is_dir():
        smr = args.smr if args.smr is not None else ("all" if len(model.targets) > 1 else 1)
        data = read_lasertracker(args.data, smr=smr)
    else:
        data = read_dataset(args.data, measurement=model.measurement, angle_unit=args.angle_unit,
                            length_unit=args.length_unit, n_joints=model.robot.n_joints)
    report = validate(model, data, keep_frame=args.keep_frame, sensor_moved=args.sensor_moved)
    print(json.dumps(report) if args.json else format_validation(report))
    for warning in report["warnings"] if args.json else []:
        print(f"warning: {warning}", file=sys.stderr)
    return 0


def _unit_arguments(parser, lengths: bool = True) -> None:
    """The file's units: --angle-unit (deg, rad) and, with ``lengths``, --length-unit (mm, m)."""
    parser.add_argument("--angle-unit", choices=["deg", "rad"], default="deg")
    if lengths:
        parser.add_argument("--length-unit", choices=["mm", "m"], default="mm")


def add_commands(sub) -> None:
    """Register export, predict, compensate and validate on the ``armcal`` subparsers."""
    exp = sub.add_parser("export", help="export a model file as URDF, a DH/MDH table or ArmCal JSON")
    exp.add_argument("model", help="model file (armcal calibrate ... --save-model)")
    exp.add_argument("--format", choices=["urdf", "dh-csv", "json"], default="urdf")
    exp.add_argument("--template", help="your URDF: keep its links, update its joints (urdf only)")
    exp.add_argument("--out", help="output file (default: standard output)")
    exp.set_defaults(func=cmd_export)

    pre = sub.add_parser("predict", help="calibrated tool points (base frame) for joint angles; for a "
                         "multi-target or pose model every target's point and the flange pose")
    pre.add_argument("model")
    pre.add_argument("poses", help="CSV with q1..q6")
    _unit_arguments(pre, lengths=False)
    pre.add_argument("--tool", metavar="X,Y,Z", help="another tool point (mm, flange frame): predict it from "
                     "what transfers (the note on standard error says what)")
    pre.add_argument("--out")
    pre.set_defaults(func=cmd_predict)

    com = sub.add_parser("compensate", help="joint commands that reach target points (or tool frames) on the "
                         "calibrated robot")
    com.add_argument("model")
    com.add_argument("targets", help="CSV with x,y,z (base frame), for tool frames also qw,qx,qy,qz or rx,ry,rz "
                     "(deg, XYZ fixed axes), and optional q1..q6 nominal solutions")
    com.add_argument("--target", metavar="NAME", help="a multi-target model: the target the TCP is "
                     "(default the first); a pose model's tool frame is its measured frame")
    _unit_arguments(com)
    com.add_argument("--damping", type=float, default=1.0, help="damped least squares lambda, mm (default 1; "
                     "point targets)")
    com.add_argument("--start", metavar="Q1,...,Q6", default=None,
                     help="without nominal solutions in the file: the pose the nominal inverse kinematics "
                          "starts from and prefers (angle unit of --angle-unit; default the zero pose)")
    com.add_argument("--max-change", type=float, default=1.0, metavar="DEG",
                     help="flag a command that changes a joint by more than this from nominal (default 1 deg)")
    com.add_argument("--nominal-tolerance", type=float, default=3.0, metavar="MM",
                     help="flag a nominal solution whose nominal tool point misses its target by more "
                          "(default 3 mm)")
    com.add_argument("--tool", metavar="X,Y,Z", help="the targets are for another tool point (mm, flange "
                     "frame); the prediction uses what transfers")
    com.add_argument("--json", action="store_true")
    com.add_argument("--out")
    com.set_defaults(func=cmd_compensate)

    val = sub.add_parser("validate", help="score a model file on another measurement session")
    val.add_argument("model")
    val.add_argument("data", help="data file (as for calibrate) or a laser-tracker folder")
    _unit_arguments(val)
    val.add_argument("--smr", default=None, help="laser-tracker folder: the reflector (1), 'all' or a list "
                     "'1,3' (default: 'all' for a multi-target model, else 1)")
    val.add_argument("--keep-frame", action="store_true",
                     help="3-D data: keep the stored tracker frame (default: register it on this session)")
    val.add_argument("--sensor-moved", action="store_true",
                     help="cable data: register the anchor and cable offset on this session (default: keep them)")
    val.add_argument("--json", action="store_true")
    val.set_defaults(func=cmd_validate)

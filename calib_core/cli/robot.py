"""``armcal`` commands on the robot side: ``program`` (a campaign as a robot program), ``filter``
(a robot program through a calibrated model) and ``iso9283 plan|report``.

:func:`add_robot_commands` registers them on the core parser (``calib_core.cli.main``).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from calib_core.robot.campaign_program import read_campaign, write_program
from calib_core.cli.help import NESTED_EXAMPLES, example
from calib_core.models.frames import parse_frame
from calib_core.robot.iso9283 import format_report, iso_report, read_measurements
from calib_core.robot.iso9283_html import report_html
from calib_core.robot.iso9283_plan import PLANES, plan_iso
from calib_core.use.model_file import CalibratedModel
from calib_core.robot.program_filter import FilterOptions, decode, filter_program, format_summary
from calib_core.robot.programs import LANGUAGES, CampaignOptions, language_for
from calib_core.models.robots import list_robots, load_robot

FORMATS = list(LANGUAGES)


def _frame(name: str):
    def parse(text: str):
        try:
            return parse_frame(text, name)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc).removeprefix(f"{name}: ")) from None
    return parse


def _joints(text: str) -> np.ndarray:
    try:
        values = np.radians([float(v) for v in text.split(",")])
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected joint angles in degrees separated by commas, got {text!r}") from None
    return values


def _write(text: str, out: str | None, encoding: str = "utf-8") -> None:
    if out:
        Path(out).write_bytes(text.encode(encoding))
        print(f"wrote {out}", file=sys.stderr)
    else:
        sys.stdout.write(text)


def campaign_options(args) -> CampaignOptions:
    return CampaignOptions(speed=args.speed, dwell=args.dwell, tool=args.tool, wobj=args.wobj, name=args.name,
                           source=Path(args.source).name if getattr(args, "source", None) else "")


def cmd_program(args) -> int:
    robot = load_robot(args.robot)
    table = read_campaign(Path(args.poses).read_text(), robot, args.angle_unit)
    args.source = args.poses
    text = write_program(LANGUAGES[args.format], table, robot, campaign_options(args), args.approach)
    _write(text, args.out)
    print(f"{len(table.joints)} poses as {LANGUAGES[args.format].TITLE}", file=sys.stderr)
    return 0


def cmd_filter(args) -> int:
    model = CalibratedModel.load(args.model)
    text, encoding = decode(Path(args.program).read_bytes())
    language = language_for(args.format, args.program)
    if args.start_joints is not None and len(args.start_joints) != model.robot.n_joints:
        raise ValueError(f"--start-joints: expected {model.robot.n_joints} angles, got {len(args.start_joints)}")
    options = FilterOptions(tcp=args.tcp, frame=args.frame, threshold_mm=args.threshold_mm,
                            threshold_deg=args.threshold_deg, limit_margin_deg=args.limit_margin,
                            branch=args.branch, start_joints=args.start_joints)
    result = filter_program(model, text, language, options)
    out = args.out or str(Path(args.program).with_name(Path(args.program).stem + "-filtered" +
                                                       Path(args.program).suffix))
    Path(out).write_bytes(result.text.encode(encoding))
    if args.json:
        print(json.dumps({**result.to_dict(), "out": out}))
    else:
        print(format_summary(result))
        print(f"wrote {out}")
    return 0


def cmd_iso_plan(args) -> int:
    robot = load_robot(args.robot)
    orientation = None if args.orientation is None else args.orientation[:3, :3]
    plan = plan_iso(robot, tcp=args.tcp, orientation=orientation, size=args.cube_size, plane=args.plane,
                    cycles=args.cycles, limit_share=args.limit_share, floor=args.floor)
    Path(args.out).write_text(plan.to_csv())
    if args.program:
        args.source = args.out
        table = read_campaign(plan.to_csv(), robot)
        text = write_program(LANGUAGES[args.program], table, robot, campaign_options(args), args.approach)
        target = args.program_out or str(Path(args.out).with_suffix(LANGUAGES[args.program].SUFFIX))
        Path(target).write_text(text)
    if args.json:
        print(json.dumps({**plan.to_dict(), "out": args.out}))
    else:
        print(f"ISO 9283 cube of {plan.size:.1f} mm (largest found {plan.largest:.1f} mm) around "
              f"{np.round(plan.centre, 1).tolist()} mm, plane {plan.plane}, {len(plan.grid_points)} points checked "
              f"inside {args.limit_share:g} of the joint ranges")
        for i, (p, q) in enumerate(zip(plan.points, plan.joints)):
            print(f"  P{i + 1}: {np.round(p, 2).tolist()} mm   joints {np.round(np.degrees(q), 3).tolist()} deg")
        print(f"wrote {args.out} ({len(plan.rows())} moves: {plan.cycles} cycles of P1, P5, P4, P3, P2)")
        if args.program:
            print(f"wrote {target}")
    return 0


def cmd_iso_report(args) -> int:
    model = CalibratedModel.load(args.model) if args.model else None
    nj = model.robot.n_joints if model else 6
    before = read_measurements(Path(args.measurements).read_text(), nj)
    after = read_measurements(Path(args.after).read_text(), nj) if args.after else None
    report = iso_report(before, model=model, after=after, tcp=args.tcp)
    if args.html:
        Path(args.html).write_text(report_html(report, title=Path(args.measurements).name))
        print(f"wrote {args.html}", file=sys.stderr)
    print(json.dumps(report) if args.json else format_report(report))
    return 0


def _campaign_arguments(parser) -> None:
    parser.add_argument("--approach", type=float, default=0.0,
                        help="approach each pose from this many degrees below on every joint (0: none)")
    parser.add_argument("--dwell", type=float, default=2.0, help="seconds to wait at a pose for the reading")
    parser.add_argument("--speed", default=None,
                        help="RAPID: speeddata name (v100); URScript: joint speed deg/s (30); KRL: percent (20)")
    parser.add_argument("--tool", default=None, help="RAPID tooldata (tool0) / KRL $TOOL (TOOL_DATA[1])")
    parser.add_argument("--wobj", default=None, help="RAPID wobjdata (wobj0) / KRL $BASE (BASE_DATA[1])")
    parser.add_argument("--name", default="ArmCalCampaign", help="module / program name")


def add_robot_commands(sub) -> None:
    """Register ``program``, ``filter`` and ``iso9283`` on the ``armcal`` subparsers."""
    robots = f"shipped model ({', '.join(list_robots())}) or a model file"
    pro = sub.add_parser("program", help="a measurement campaign (joint table) as a RAPID, URScript or KRL program")
    pro.add_argument("poses", help="CSV with q1..q6 (armcal plan, armcal iso9283 plan, or armcal compensate's output)")
    pro.add_argument("--format", choices=FORMATS, required=True)
    pro.add_argument("--robot", default="irb120", help=robots)
    pro.add_argument("--angle-unit", choices=["deg", "rad"], default="deg")
    _campaign_arguments(pro)
    pro.add_argument("--out", help="program file (default: standard output)")
    pro.set_defaults(func=cmd_program)

    fil = sub.add_parser("filter", help="rewrite a robot program's Cartesian targets through a calibrated model")
    fil.add_argument("model", help="model file (armcal calibrate ... --save-model)")
    fil.add_argument("program", help="RAPID (.mod, .prg, .sys), URScript (.script) or KRL (.src, .dat)")
    fil.add_argument("--format", choices=FORMATS, default=None, help="default: from the file's extension")
    fil.add_argument("--out", help="filtered program (default: NAME-filtered.EXT beside it)")
    fil.add_argument("--tcp", type=_frame("--tcp"), default=None,
                     help="the controller's tool X,Y,Z[,A,B,C] in the flange frame (mm, deg ZYX); "
                          "default the model's calibrated tool point")
    fil.add_argument("--frame", type=_frame("--frame"), default=None,
                     help="the work object / base the targets are written in, X,Y,Z[,A,B,C] in the robot base "
                          "frame (default the base frame)")
    fil.add_argument("--threshold-mm", type=float, default=2.0, help="flag corrections larger than this")
    fil.add_argument("--threshold-deg", type=float, default=0.5, help="flag orientation corrections larger than this")
    fil.add_argument("--limit-margin", type=float, default=2.0, help="flag joints this close to a limit (deg)")
    fil.add_argument("--branch", choices=["program", "nearest"], default="program",
                     help="the IK branch: the one the configuration data names (default) or the nearest")
    fil.add_argument("--start-joints", type=_joints, default=None,
                     help="joints (deg, comma-separated) before the first target: the reference of a nearest "
                          "choice (default the zero pose)")
    fil.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    fil.set_defaults(func=cmd_filter)

    iso = sub.add_parser("iso9283", help="ISO 9283 pose accuracy and repeatability: plan the test, report it")
    iso_sub = iso.add_subparsers(dest="iso_command", required=True)
    pl = iso_sub.add_parser("plan", epilog=example(NESTED_EXAMPLES["iso9283 plan"]), help="the ISO cube, P1-P5 and 30 cycles as joint angles (and a program)")
    pl.add_argument("--robot", default="irb120", help=robots)
    pl.add_argument("--cube-size", type=float, default=None, help="edge of the cube, mm (default: the largest)")
    pl.add_argument("--plane", choices=list(PLANES), default="C1-C2-C7-C8", help="the measuring plane")
    pl.add_argument("--tcp", type=_frame("--tcp"), default=None,
                    help="the test tool X,Y,Z[,A,B,C] in the flange frame (default the robot file's tool)")
    pl.add_argument("--orientation", type=_frame("--orientation"), default=None, metavar="0,0,0,A,B,C",
                    help="held tool orientation as a frame's A,B,C (deg, ZYX; default tool z down: 0,0,0,0,180,0)")
    pl.add_argument("--cycles", type=int, default=30)
    pl.add_argument("--limit-share", type=float, default=0.95, help="share of each joint range the cube may use")
    pl.add_argument("--floor", type=float, default=80.0, help="lowest tool height in the base frame, mm")
    pl.add_argument("--out", required=True, help="plan CSV: cycle, pose, x_c..c_c, q1..q6")
    pl.add_argument("--program", choices=FORMATS, default=None, help="also write the plan as a robot program")
    pl.add_argument("--program-out", default=None, help="program file (default beside --out)")
    _campaign_arguments(pl)
    pl.add_argument("--json", action="store_true")
    pl.set_defaults(func=cmd_iso_plan)

    rep = iso_sub.add_parser("report", epilog=example(NESTED_EXAMPLES["iso9283 report"]), help="AP and RP per pose from a measurement file")
    rep.add_argument("measurements", help="CSV: pose, cycle, x_c, y_c, z_c, x, y, z [, a_c, b_c, c_c, a, b, c] "
                                          "[, q1..q6]")
    rep.add_argument("--model", default=None, help="a model file: also AP and RP with the commands it compensates")
    rep.add_argument("--after", default=None, help="the same campaign measured with compensated commands")
    rep.add_argument("--tcp", type=_frame("--tcp"), default=None,
                     help="the measured tool in the flange frame for --model (default the model's tool point)")
    rep.add_argument("--html", default=None, help="write a printable HTML report")
    rep.add_argument("--json", action="store_true")
    rep.set_defaults(func=cmd_iso_report)


__all__ = ["add_robot_commands"]

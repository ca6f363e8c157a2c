"""``armcal plan``: propose the next poses to measure (see :mod:`calib_core.planning.optimal_poses`)."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from calib_core.io.lasertracker import read_lasertracker
from calib_core.io.read import read_dataset
from calib_core.planning.design import CRITERIA
from calib_core.planning.optimal_poses import (DEFAULT_CABLE_RANGE, MEASUREMENTS, MODELS, PlanSetup, format_plan,
    plan_poses)
from calib_core.cli.help import ROBOT_HELP
from calib_core.cli.tool_option import TOOL_HELP, tool_fields
from calib_core.models.robots import list_robots, load_robot
from calib_core.runspec import Setup


def _pair(text: str) -> tuple:
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected SHORTEST,LONGEST in mm, got {text!r}") from None
    return lo, hi


def poses_csv(joints_deg: np.ndarray) -> str:
    """The plan as CSV: header q1..qn, one pose a row, degrees."""
    header = ",".join(f"q{j + 1}" for j in range(joints_deg.shape[1]))
    return header + "\n" + "".join(",".join(f"{v:.6f}" for v in row) + "\n" for row in joints_deg)


def cmd_plan(args) -> int:
    if not args.out and not args.json:
        raise ValueError("plan: give --out FILE for the poses' CSV, or --json to print everything "
                         "(the poses in joints_deg) on standard output")
    robot = load_robot(args.robot)
    given = Setup.parse({"anchor": args.anchor, "fix_anchor": args.fix_anchor, **tool_fields(args.tool),
                         "fix_tool": args.fix_tool, "fit_offset": not args.no_cable_offset,
                         "orientation_weight": args.orientation_weight})
    existing = None
    if args.existing and Path(args.existing).is_dir():
        existing = read_lasertracker(args.existing, smr=args.smr)
    elif args.existing:
        existing = read_dataset(args.existing, measurement=args.measurement, angle_unit=args.angle_unit,
                                n_joints=robot.n_joints)
    setup = PlanSetup(measurement=args.measurement, setup=given, floor=args.floor, cable_range=args.cable_range,
                      limit_share=args.limit_share, model=args.model)
    plan = plan_poses(robot, setup, args.n, existing=existing, seed=args.seed,
                      n_candidates=args.candidates, criterion=args.criterion, refine=not args.no_refine)
    if args.out:
        Path(args.out).write_text(poses_csv(np.degrees(plan.joints)))
    if args.json:
        print(json.dumps({**plan.to_dict(), "out": args.out}))
    else:
        print(format_plan(plan))
        print(f"wrote {args.out} ({len(plan.joints)} poses, degrees)")
    return 0


def add_plan_parser(sub, triple) -> None:
    """Register ``plan`` on the ``armcal`` subparsers; ``triple`` parses X,Y,Z."""
    pl = sub.add_parser("plan", help="propose poses that determine the parameters well (D-optimal)")
    pl.add_argument("--robot", default="irb120", help=ROBOT_HELP.format(", ".join(list_robots())))
    pl.add_argument("--measurement", choices=MEASUREMENTS, required=True,
                    help="cable lengths, positions of one or several targets, or poses (6-DoF: position "
                         "and orientation)")
    pl.add_argument("--anchor", type=triple, default=None,
                    help="cable exit point X,Y,Z in the base frame, mm (cable; default: from --existing)")
    pl.add_argument("--tool", default=None, action="append", help=TOOL_HELP + "; the plan measures every "
                    "target named (position) and keeps each above the floor")
    pl.add_argument("--orientation-weight", default=None, metavar="MM_PER_DEG|auto",
                    help="pose data: mm of position reading worth one degree of orientation (default auto: "
                         "estimated from --existing pose data, else 1)")
    pl.add_argument("--n", type=int, required=True, help="number of new poses")
    pl.add_argument("--existing", default=None,
                    help="a session's data file or laser-tracker folder: add to its poses (its targets)")
    pl.add_argument("--smr", default="1", help="reflector(s) of a laser-tracker folder --existing: a number, "
                    "a list such as 1,3, or all")
    pl.add_argument("--angle-unit", choices=["deg", "rad"], default="deg", help="of --existing")
    pl.add_argument("--seed", type=int, default=0, help="candidate poses and restarts")
    pl.add_argument("--floor", type=float, default=80.0, help="lowest tool height in the base frame, mm")
    pl.add_argument("--cable-range", type=_pair, default=DEFAULT_CABLE_RANGE,
                    help="shortest,longest cable length the sensor reads, mm")
    pl.add_argument("--limit-share", type=float, default=0.9, help="share of each joint range to use")
    pl.add_argument("--criterion", choices=CRITERIA, default="D",
                    help="D-optimality (log det, same plan as O1) or A-optimality (mean variance)")
    pl.add_argument("--model", choices=MODELS, default="physical",
                    help="the fit the plan is for: physical (default; phys and em: the geometry, gravity "
                         "compliance and joint harmonics) or geometric (lm and the other geometric methods)")
    pl.add_argument("--candidates", type=int, default=3000, help="random feasible candidate poses")
    pl.add_argument("--no-refine", action="store_true",
                    help="keep the chosen candidates as they are (no continuous refinement of their angles)")
    pl.add_argument("--fix-anchor", action="store_true", help="the anchor will be taken as exact")
    pl.add_argument("--fix-tool", action="store_true", help="the tool point will be taken as exact")
    pl.add_argument("--no-cable-offset", action="store_true", help="the cable's zero offset is 0")
    pl.add_argument("--out", default=None, help="CSV of the proposed poses (q1..q6, degrees); "
                                                "needed unless --json")
    pl.add_argument("--json", action="store_true",
                    help="print the poses (joints_deg) and the indices as one JSON object")
    pl.set_defaults(func=cmd_plan)

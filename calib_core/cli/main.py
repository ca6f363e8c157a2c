"""The ``armcal`` command line (core commands: calibrate, simulate, benchmark, robots).

``build_parser()`` returns the parser and its subparsers so that the service
(``app.cli``) can add ``serve``, ``worker`` and ``db`` without the core
importing it. Every subcommand sets ``func(args) -> int``.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from calib_core.methods import algorithm_keys
from calib_core.analysis.benchmark import benchmark, cv_units, format_table
from calib_core.calibrate import run_calibration
from calib_core.cli.help import ROBOT_HELP, CommandParser
from calib_core.use.export import export_line
from calib_core.io.errors import DatasetError
from calib_core.io.lasertracker import read_lasertracker
from calib_core.io.read import read_dataset
from calib_core.use.model_file import CalibratedModel, save_model
from calib_core.cli.plan import add_plan_parser
from calib_core.simulate.presets import PRESETS
from calib_core.cli.progress import ProgressBar, line_printer
from calib_core.cli.robot import add_robot_commands
from calib_core.models.robots import RobotModelError, list_robots, load_robot
from calib_core.runspec import RunSpec, SpecError, parse_triple
from calib_core.cli.tool_option import TOOL_HELP, tool_fields
from calib_core.simulate.session import simulate, write_simulation
from calib_core.cli.usage import add_commands as add_usage_commands


WARNINGS_EXIT = 3     # calibrate: the run succeeded with warnings (implausible or not converged)


def _triple(text: str) -> tuple:
    """An argparse type: X,Y,Z in mm (the run specification's check)."""
    try:
        return parse_triple("X,Y,Z", text)
    except SpecError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("X,Y,Z: ")) from None


def _noise(text: str):
    if text in ("auto", "off"):
        return text
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (np.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive noise in mm, 'auto' or 'off', got {text!r}")
    return value


def _fmt(value, digits: int = 4) -> str:
    return "-" if value is None or (isinstance(value, float) and not np.isfinite(value)) \
        else f"{value:.{digits}f}"


def format_duration(seconds: float) -> str:
    """A duration as people read it: 0.0412 -> '41 ms', 66.4165 -> '66.4 s', 4000 -> '1 h 07 min'."""
    if seconds < 1:
        ms = seconds * 1000
        return f"{ms:.0f} ms" if ms >= 10 else f"{ms:.1f} ms"
    if seconds < 120:
        return f"{seconds:.1f} s"
    if seconds < 3570:
        minutes, rest = divmod(round(seconds), 60)
        return f"{minutes} min {rest:02d} s"
    hours, minutes = divmod(round(seconds / 60), 60)
    return f"{hours} h {minutes:02d} min"


def format_report(report: dict) -> str:
    """Readable table of a ``calibrate --json`` object."""
    lines = [f"{report['algorithm']} on {report['robot']} ({report['measurement']}): "
             f"{report['n_train']} train / {report['n_test']} test {'poses' if report.get('targets') else 'points'}, "
             f"fit {format_duration(report['fit_seconds'])}, {report['iterations']} iterations, "
             f"{report['message']}", "",
             f"{'stage':<8}{'split':<7}{'RMSE':>9}{'Std*':>9}{'Max':>9}{'sd':>9}   (mm)"]
    for stage in ("before", "after"):
        for split in ("train", "test"):
            m = report["metrics"][stage][split]
            lines.append(f"{stage:<8}{split:<7}" + "".join(f"{_fmt(m[k]):>9}" for k in
                                                          ("rmse", "mean_abs", "max", "sd")))
    if report.get("targets"):
        lines.append("(pooled over every target's readings)")
        lines.append(f"\n{'target':<14}{'before test':>12}{'after test':>12}{'after train':>12}   (RMSE, mm)")
        for name, m in report["targets"].items():
            lines.append(f"{name:<14}{_fmt(m['before']['test']['rmse']):>12}{_fmt(m['after']['test']['rmse']):>12}"
                         f"{_fmt(m['after']['train']['rmse']):>12}")
    if report.get("orientation"):
        o = report["orientation"]
        lines.append("\nflange orientation error (deg): " + ", ".join(
            f"{stage} {split} RMSE {_fmt(o[stage][split]['rmse'])} max {_fmt(o[stage][split]['max'])}"
            for stage in ("before", "after") for split in ("train", "test")))
    tilt = report.get("tool_tilt")
    if tilt:
        values, std = np.reshape(tilt["values"], (3, 3)), np.reshape(tilt["std"], (3, 3))
        lines.append("\ntool tilt under its weight, w = A g_f (deg per unit of gravity along flange x, y, z; sd):")
        lines += [f"  about flange {axis}: " + "  ".join(f"{v:+.4f} ({s:.4f})" for v, s in zip(values[i], std[i]))
                  for i, axis in enumerate("xyz")]
    lines += ["* Std is the paper's name for the mean absolute error; sd is the standard deviation.", "",
              f"{'parameter':<14}{'unit':<6}{'nominal':>12}{'estimate':>12}{'change':>11}{'std':>10}"]
    for p in report["parameters"]:
        base = p["nominal"] if p.get("nominal") is not None else p.get("start")
        note = "" if p.get("nominal") is not None else "   (start, fitted)"
        lines.append(f"{p['name']:<14}{p['unit']:<6}{base:>12.4f}{p['estimate']:>12.4f}"
                     f"{p['estimate'] - base:>11.4f}{_fmt(p['std']):>10}{note}")
    lines.append(f"\ncondition number before the fit (unit columns, at the start; decides what is dropped): "
                 f"{report['condition_number']:.3g}")
    after = report.get("diagnostics", {}).get("indices", {}).get("condition_number_unit_columns")
    if after is not None:
        lines.append(f"condition number at the estimate (unit columns; the warnings'): {after:.3g}")
    for d in report["dropped"]:
        lines.append(f"dropped {d['name']}: {d['reason']}")
    for warning in report.get("diagnostics", {}).get("warnings", []):
        lines.append(f"warning: {warning}")
    lines.append(f"\nstatus: {report['status']}")
    for warning in report.get("warnings", []):
        lines.append(f"  {warning['check']}: {warning['message']}")
    return "\n".join(lines)


def load_data(args, robot):
    """A data file, or a folder in the laser-tracker layout (joints_deg.txt, smr1_mm.txt)."""
    if Path(args.data).is_dir():
        try:
            return read_lasertracker(args.data, smr=args.smr)
        except ValueError as exc:
            raise SpecError(str(exc)) from None
    return read_dataset(args.data, measurement=args.measurement, angle_unit=args.angle_unit,
                        length_unit=args.length_unit, n_joints=robot.n_joints)


def run_spec(args, seed: int, algorithm: str = "lm") -> RunSpec:
    """The flags as a validated run specification (the same checks as the upload and POST /jobs)."""
    options = {}
    if getattr(args, "options", None):
        try:
            options = json.loads(args.options)
        except json.JSONDecodeError as exc:
            raise SpecError(f"options: not valid JSON ({exc})") from None
    return RunSpec.parse({
        "setup": {"anchor": args.anchor, "fix_anchor": args.fix_anchor, **tool_fields(args.tool),
                  "fix_tool": args.fix_tool, "fit_offset": not args.no_cable_offset,
                  "orientation_weight": getattr(args, "orientation_weight", None)},
        "split": {"seed": seed, "test_fraction": args.test_fraction},
        "method": {"key": algorithm, "options": options},
        "identify": {"drop_near_degenerate": getattr(args, "drop_near_degenerate", None)},
        "checks": {"max_change_mm": getattr(args, "max_change_mm", None),
                   "max_change_deg": getattr(args, "max_change_deg", None),
                   "max_guess_change_mm": getattr(args, "max_guess_change_mm", None)}})


def cmd_calibrate(args) -> int:
    spec = run_spec(args, args.seed, args.algorithm)      # flags checked before the file is read
    robot = load_robot(args.robot)
    dataset = load_data(args, robot)
    with ProgressBar(1, spec.method.key, enabled=not args.quiet) as bar:
        run = run_calibration(dataset, robot, spec, progress=bar.step(0, ""))
    report = run.to_dict()
    if args.save_model:
        line = export_line(CalibratedModel(save_model(run, args.save_model)))
        print(f"wrote {args.save_model}" + (f"; {line}" if line else ""), file=sys.stderr)
    print(json.dumps(report) if args.json else format_report(report))
    if run.warnings:
        print(f"armcal: {len(run.warnings)} warning(s): {run.warnings[0]['message']}"
              + (" ..." if len(run.warnings) > 1 else ""), file=sys.stderr)
        return WARNINGS_EXIT
    return 0


def cmd_simulate(args) -> int:
    dataset, truth = simulate(args.preset, seed=args.seed, nongeometric=not args.no_nongeometric)
    csv_path, truth_path = write_simulation(dataset, truth, args.out)
    targets = f", targets {', '.join(dataset.targets)}" if dataset.n_targets > 1 else ""
    print(f"wrote {csv_path} ({len(dataset)} poses, {dataset.measurement}{targets}) and {truth_path}")
    if args.calibrate:
        run = run_calibration(dataset, truth.robot, truth.run_spec.with_method(args.algorithm))
        print(format_report(run.to_dict()))
    return 0


def cmd_benchmark(args) -> int:
    methods = algorithm_keys() if args.methods == "all" else args.methods.split(",")
    for m in methods:
        if m not in algorithm_keys():
            raise ValueError(f"--methods: unknown {m!r}; known: {', '.join(algorithm_keys())}")
    baseline = args.baseline or None
    if baseline and baseline not in algorithm_keys():
        raise ValueError(f"--baseline: unknown {baseline!r}; known: {', '.join(algorithm_keys())}")
    if baseline and baseline not in methods:
        methods = [baseline] + methods   # as benchmark() would, so the progress bar counts its fits too
    units = sessions = None
    if args.cv:
        if args.preset:
            raise ValueError("--cv: cross-validates a data file or folder, not a --preset")
        robot = load_robot(args.robot)
        dataset = load_data(args, robot)
        spec = run_spec(args, 0)
        spec.split.fraction_for(dataset.split is not None)    # --test-fraction refused for a split column
        units = list(cv_units(dataset, robot, spec, args.cv, args.repeats, args.first_seed))
    elif args.preset:
        def sessions(seed):
            data, truth = simulate(args.preset, seed=seed)
            return data, truth.robot, truth.run_spec
    else:
        robot = load_robot(args.robot)
        dataset = load_data(args, robot)

        def sessions(seed):
            return dataset, robot, run_spec(args, seed)
    fits = (len(units) if units is not None else args.seeds) * len(methods)
    with ProgressBar(fits, "benchmark", enabled=not args.quiet) as bar:
        say = line_printer(bar, quiet=args.quiet or (args.json and not bar.shown))
        done = iter(range(1, fits + 1))

        def fit_done(line: str) -> None:
            bar.move(next(done), line)
            if say:
                say(line)
        common = dict(methods=methods, baseline=baseline, test=args.test, progress=fit_done)
        if units is not None:
            report = benchmark(units=units, design="cv", **common)
        else:
            report = benchmark(sessions, seeds=args.seeds, first_seed=args.first_seed,
                               design="independent" if args.preset else "splits", **common)
    print(json.dumps(report) if args.json else format_table(report))
    return 0


def cmd_robots(args) -> int:
    for key in list_robots():
        robot = load_robot(key)
        print(f"{key:<12}{robot.convention:<5}{robot.n_joints} joints  {robot.name}")
    return 0


def _add_session_arguments(cal) -> None:
    """Flags that describe a session and its setup, shared by calibrate and benchmark."""
    cal.add_argument("--measurement", choices=["cable", "position", "pose"], default=None,
                     help="default: inferred from the columns")
    cal.add_argument("--robot", default="irb120", help=ROBOT_HELP.format(", ".join(list_robots())))
    cal.add_argument("--anchor", default=None,
                     help="cable exit point X,Y,Z in the robot base frame, mm (a guess unless --fix-anchor)")
    cal.add_argument("--fix-anchor", action="store_true", help="take --anchor as exact")
    cal.add_argument("--tool", default=None, action="append", help=TOOL_HELP)
    cal.add_argument("--fix-tool", action="store_true", help="take --tool as exact")
    cal.add_argument("--orientation-weight", default=None, metavar="MM_PER_DEG|auto",
                     help="pose data: mm of position residual worth one degree of orientation residual "
                          "(default auto: the ratio of a first fit's residuals)")
    cal.add_argument("--no-cable-offset", action="store_true", help="the cable's zero offset L0 is 0")
    cal.add_argument("--angle-unit", choices=["deg", "rad"], default="deg")
    cal.add_argument("--length-unit", choices=["mm", "m"], default="mm")
    cal.add_argument("--test-fraction", type=float, default=None,
                     help="held-out share of a random split (default 0.2); refused for a file "
                          "with a split column")
    cal.add_argument("--drop-near-degenerate", nargs="?", const="auto", default="auto", type=_noise,
                     metavar="NOISE_MM|auto|off", help="also drop parameters whose sd at this reading noise "
                     "would exceed their typical error (default 'auto': the noise is the residual of a "
                     "first fit; 'off': drop only exact dependencies)")
    cal.add_argument("--max-change-mm", type=float, default=None,
                     help="plausible change of a length from the data sheet (default 5); beyond it, or an "
                          "sd beyond it, the run succeeds with warnings (exit code 3)")
    cal.add_argument("--max-change-deg", type=float, default=None,
                     help="plausible change of an angle from the data sheet (default 1)")
    cal.add_argument("--max-guess-change-mm", type=float, default=None,
                     help="plausible change of a guessed tool point or anchor (default 25)")
    cal.add_argument("--smr", default="1", help="reflector(s) of a laser-tracker folder: a number, a list "
                     "such as 1,3, or all (one target SMR<k> per reflector, fitted together)")


def build_parser():
    """The ``armcal`` parser and its subparsers (for extension by the service)."""
    parser = argparse.ArgumentParser(prog="armcal", description="Robot arm kinematic calibration.",
                                     epilog="armcal COMMAND --help gives each command's options, defaults and an example.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=CommandParser)

    cal = sub.add_parser("calibrate", help="identify the kinematic parameters from a data file")
    cal.add_argument("data", help="CSV (q1..q6, then L or x,y,z, optional split), JSON, or a "
                                  "laser-tracker folder (joints_deg.txt, smr<k>_mm.txt)")
    _add_session_arguments(cal)
    cal.add_argument("--algorithm", default="lm", choices=algorithm_keys())
    cal.add_argument("--options", default=None, help='method options as JSON, e.g. \'{"max_iter": 50}\'')
    cal.add_argument("--seed", type=int, default=0, help="split and method seed")
    cal.add_argument("--json", action="store_true", help="print one JSON object")
    cal.add_argument("--quiet", action="store_true", help="no progress bar on a terminal")
    cal.add_argument("--save-model", metavar="MODEL.json", help="write the calibrated model file")
    cal.set_defaults(func=cmd_calibrate)

    sim = sub.add_parser("simulate", help="write a simulated session with its ground truth (multi-target: "
                                          "three reflectors; pose-tracker: 6-DoF poses)")
    sim.add_argument("--preset", default="paper", choices=list(PRESETS))
    sim.add_argument("--seed", type=int, default=0)
    sim.add_argument("--out", default="out", help="output folder")
    sim.add_argument("--no-nongeometric", action="store_true", help="geometric errors and noise only")
    sim.add_argument("--calibrate", action="store_true", help="then calibrate it and print the report")
    sim.add_argument("--algorithm", default="lm", choices=algorithm_keys())
    sim.set_defaults(func=cmd_simulate)

    ben = sub.add_parser("benchmark", help="compare methods over seeds (the paper's Table II)")
    ben.add_argument("data", nargs="?", help="data file or laser-tracker folder (or use --preset)")
    ben.add_argument("--preset", choices=list(PRESETS), help="simulated sessions, one per seed")
    _add_session_arguments(ben)
    ben.add_argument("--methods", default="all", help="comma-separated keys or 'all'")
    ben.add_argument("--seeds", type=int, default=5, help="number of seeds (split and method)")
    ben.add_argument("--first-seed", type=int, default=0,
                     help="seeds first..first+N-1; with --cv the first repeat's shuffle seed")
    ben.add_argument("--baseline", default="lm", help="method the others are compared with ('' for none)")
    ben.add_argument("--test", choices=["t", "wilcoxon"], default="t",
                     help="paired test of the differences: paired t (default; Nadeau-Bengio corrected for "
                          "random splits and CV of one data file) or Wilcoxon signed-rank (--preset only)")
    ben.add_argument("--cv", type=int, default=None, metavar="K",
                     help="repeated K-fold cross-validation of the data instead of random splits")
    ben.add_argument("--repeats", type=int, default=1, help="repeats of the K-fold cross-validation")
    ben.add_argument("--json", action="store_true", help="print the table as one JSON object")
    ben.add_argument("--quiet", action="store_true", help="no progress bar and no per-fit lines")
    ben.set_defaults(func=cmd_benchmark)

    add_plan_parser(sub, _triple)

    rob = sub.add_parser("robots", help="list the shipped robot models")
    rob.set_defaults(func=cmd_robots)
    add_usage_commands(sub)
    add_robot_commands(sub)
    return parser, sub


def run(args) -> int:
    """Dispatch parsed arguments; user errors print one line and return 2."""
    try:
        return args.func(args)
    except (DatasetError, RobotModelError, ValueError, OSError) as exc:
        print(f"armcal: error: {exc}", file=sys.stderr)
        return 2


def main(argv=None) -> int:
    parser, _ = build_parser()
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())

"""Accuracy and speed figures of issue 11 (printed, not asserted).

Run ``python benchmarks/bench_accuracy.py speed`` for the speed figures (median and range over
``--repeats`` runs): default ``em`` on 96 cable points (paper preset seed 0) and on 785 real
position points (80 % of the IRB120 laser-tracker data, split seed 0), ``ga`` on 96 points, and
the wall time of ``armcal benchmark --preset paper --methods all --seeds 5``.
Targets: 3 s, 15 s, 0.3 s, 30 s on a 2-core machine. The CPU seconds of the process are printed
beside the wall time: on a machine shared with other work the wall time is an upper bound.

``python benchmarks/bench_accuracy.py paper|real|cable [--json out.json]`` runs the accuracy
comparisons on seeds and cross-validation repeats that no default was tuned on (defaults were
tuned on paper seeds 0-4 and 20-29, real-data CV repeats 100-102 and cable seeds 0-9 and 20-39):

* ``paper``: paper preset, seeds 5-14, all methods;
* ``real``: the real 3-D positions, 5-fold CV repeated 3 times (shuffle seeds 0-2);
* ``cable``: the same data as cable lengths: every 8th pose (120), anchor at the centroid of all 982 points
  + (400, -300, -700) mm in the tracker frame, 10 seeds (10-19) of an 80/20 split, all methods.

``--first-seed S --seeds N`` runs the paper or cable case on other seeds (e.g. cable
``--first-seed 40 --seeds 20``: seeds never used for tuning).

``python benchmarks/bench_accuracy.py mdh``: standard DH (``irb120``) against modified DH with
Hayati's beta on joints 2-3 (``irb120_mdh``) on the real 3-D positions, the same 5-fold CV
repeated 3 times (seeds 0-2), paired per fold, for ``lm`` and ``phys``.

Each accuracy case prints the Table II text with the paired differences to lm and, for em, its members and how
far it is from the best one; then the targets: em's mean test RMSE at most the best other
method's, em - lm negative with p < 0.05 (paper), em <= 0.45 mm (real), em at most 2 % above its
best member.
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from calib_core.algorithms import algorithm_keys, make_calibrator
from calib_core.benchmark import benchmark, cv_units, format_table
from calib_core.calibrate import RunOptions, prepare
from calib_core.lasertracker import read_lasertracker, to_cable
from calib_core.robots import load_robot
from calib_core.simulate import simulate

REAL = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "irb120-lasertracker"
# the real-data CV compares the methods that are not slower variants of these (the GA and
# particle-filter methods reach lm's optimum; sga is ga + svm) to keep it within minutes
REAL_METHODS = ["lm", "phys", "em", "rbf", "bp", "svm", "ekf"]


def real_cable():
    data = read_lasertracker(REAL)
    idx = np.arange(0, len(data), 8)[:120]
    sub = replace(data, joints=data.joints[idx], measurements=data.measurements[idx])
    return to_cable(sub, data.measurements.mean(axis=0) + np.array([400.0, -300.0, -700.0]))


def paper_session(seed):
    data, truth = simulate("paper", seed=seed)
    return data, truth.robot, truth.run_options


def _timed(fn, repeats):
    """Median, min, max of wall seconds, and the median CPU seconds of this process (all threads)."""
    wall, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return statistics.median(wall), min(wall), max(wall), statistics.median(cpu)


def speed(repeats: int) -> dict:
    p96 = prepare(*paper_session(0))
    robot = load_robot("irb120")
    p785 = prepare(read_lasertracker(REAL), robot, RunOptions(seed=0))
    cases = {
        "em, 96 cable points [s] (target 3)": lambda: make_calibrator("em").fit(p96.train, p96.model),
        "ga, 96 cable points [s] (target 0.3)": lambda: make_calibrator("ga").fit(p96.train, p96.model),
        f"em, {len(p785.train)} position points [s] (target 15)":
            lambda: make_calibrator("em").fit(p785.train, p785.model),
        "benchmark --preset paper --methods all --seeds 5 [s] (target 30)":
            lambda: benchmark(paper_session, algorithm_keys(), seeds=5),
    }
    out = {}
    for name, fn in cases.items():
        med, lo, hi, cpu = _timed(fn, 1 if "benchmark" in name else repeats)
        out[name] = {"median": med, "min": lo, "max": hi, "cpu_median": cpu}
        print(f"{name:<70} median {med:7.2f}  range {lo:.2f}-{hi:.2f}  (CPU {cpu:.2f})", flush=True)
    return out


def accuracy(which: str, first_seed: int | None = None, seeds: int = 10) -> dict:
    say = lambda line: print(line, flush=True)
    if which == "paper":
        report = benchmark(paper_session, algorithm_keys(), seeds=seeds, first_seed=5 if first_seed is None else first_seed,
                           progress=say)
    elif which == "real":
        units = cv_units(read_lasertracker(REAL), load_robot("irb120"), RunOptions(), 5, 3, 0)
        report = benchmark(units=units, methods=REAL_METHODS, progress=say)
    elif which == "cable":
        data, robot = real_cable(), load_robot("irb120")
        report = benchmark(lambda seed: (data, robot, RunOptions(seed=seed)), algorithm_keys(), seeds=seeds,
                           first_seed=10 if first_seed is None else first_seed, progress=say)
    else:
        raise ValueError(f"unknown case {which!r}")
    print(format_table(report))
    print(targets(report, which))
    return report


def mdh() -> dict:
    """Paired per-fold comparison of the DH and MDH models of the IRB120 on the real data."""
    from calib_core import stats
    data = read_lasertracker(REAL)
    scores = {}
    for key in ("irb120", "irb120_mdh"):
        report = benchmark(units=cv_units(data, load_robot(key), RunOptions(), 5, 3, 0), methods=["lm", "phys"],
                           baseline=None)
        scores[key] = {r["method"]: r["test_rmse"] for r in report["rows"]}
    out = {}
    for method in ("lm", "phys"):
        dh, mdh_ = scores["irb120"][method], scores["irb120_mdh"][method]
        d = stats.paired_difference(mdh_, dh, test_train_ratio=0.25)
        out[method] = {"dh": float(np.mean(dh)), "mdh": float(np.mean(mdh_)), "mdh_minus_dh": d}
        print(f"{method}: DH {np.mean(dh):.4f} mm, MDH {np.mean(mdh_):.4f} mm; MDH - DH {d['mean']:+.4f} mm, "
              f"95 % [{d['low']:+.4f}, {d['high']:+.4f}], p {d['p_value']:.3g} ({d['test']}), "
              f"MDH lower in {d['wins']}/{d['n']} folds", flush=True)
    return out


def targets(report: dict, which: str) -> str:
    """The issue's targets for one report, as text lines (reached / NOT reached)."""
    mean = {r["method"]: r["rmse"]["mean"] for r in report["rows"] if r["method"] != "before"}
    others = {k: v for k, v in mean.items() if k != "em"}
    best_key = min(others, key=others.get)
    lines = [f"em {mean['em']:.4f} mm vs best other {best_key} {others[best_key]:.4f} mm: "
             f"{'reached' if mean['em'] <= others[best_key] else 'NOT reached'}"]
    comparison = next(c for c in report["comparisons"] if c["method"] == "em")
    lines.append(f"em - lm {comparison['mean']:+.4f} mm, interval [{comparison['low']:+.4f}, "
                 f"{comparison['high']:+.4f}], p {comparison['p_value']:.3g} ({comparison['test']})"
                 + ("" if which != "paper" else
                    f": {'reached' if comparison['high'] < 0 and comparison['p_value'] < 0.05 else 'NOT reached'}"))
    if which == "real":
        lines.append(f"em <= 0.45 mm: {'reached' if mean['em'] <= 0.45 else 'NOT reached'}")
    members = (report.get("ensemble_members") or {}).get("em")
    if members:
        excess = members["excess_over_best_member_percent"]
        lines.append(f"em {excess:+.2f} % against its best member {members['best_member']}: "
                     f"{'reached' if excess <= 2.0 else 'NOT reached'} (at most +2 %)")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("case", choices=["speed", "paper", "real", "cable", "mdh"])
    parser.add_argument("--repeats", type=int, default=3, help="runs per speed figure")
    parser.add_argument("--json", type=Path, help="also write the report as JSON")
    parser.add_argument("--first-seed", type=int, help="paper and cable: first seed (default 5 and 10)")
    parser.add_argument("--seeds", type=int, default=10, help="paper and cable: number of seeds (default 10)")
    args = parser.parse_args()
    if args.case == "speed":
        report = speed(args.repeats)
    elif args.case == "mdh":
        report = mdh()
    else:
        report = accuracy(args.case, args.first_seed, args.seeds)
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()

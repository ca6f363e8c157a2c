"""Accuracy and speed figures of issues 11 and 21 (printed, not asserted).

Run ``python benchmarks/bench_accuracy.py speed`` for the speed figures (median and range over
``--repeats`` runs): default ``em`` on 96 cable points (paper preset seed 0) and on 785 real
position points (80 % of the IRB120 laser-tracker data, split seed 0), ``ga`` on 96 points, and
the wall time of ``armcal benchmark --preset paper --methods all --seeds 5``.
Targets: 3 s, 15 s, 0.3 s, 30 s on a 2-core machine. The CPU seconds of the process are printed
beside the wall time: on a machine shared with other work the wall time is an upper bound.

``python benchmarks/bench_accuracy.py paper|cable|real|realcv|range|mdh [--json out.json]`` runs the
accuracy comparisons on seeds and splits that no default was tuned on (the defaults were tuned on
paper seeds 0-4 and 20-29, cable seeds 0-9 and 20-39, real-data 80/20 splits 100-109, real-data
CV repeats 100-102, and the joint-range splits of q3 and q5):

* ``paper``: paper preset, seeds 5-14, all methods; independent simulated data sets (plain paired t);
* ``cable``: the real data as cable lengths: every 8th pose (120), anchor at the centroid of all
  982 points + (400, -300, -700) mm in the tracker frame, 10 random 80/20 splits (seeds 10-19),
  all methods; random splits of one data set (Nadeau-Bengio corrected t, n_test/n_train = 0.25);
* ``real``: the real 3-D positions, 10 random 80/20 splits of the 982 poses (seeds 300-309), the
  methods of ``REAL_METHODS``; corrected t as for ``cable``;
* ``realcv``: the same methods in 5-fold CV repeated 3 times (shuffle seeds 0-2; corrected t);
* ``range``: joint-range splits of the real 3-D positions: train on q1 above its median and test
  below, and the reverse; the same for q2 (4 splits, each printed): em against lm (target: at most
  lm x 1.02) and the share of test rows em flags as out of its calibrated region;
* ``mdh``: standard DH (``irb120``) against modified DH with Hayati's beta on joints 2-3
  (``irb120_mdh``) on the real 3-D positions, the same 5-fold CV repeated 3 times, paired per
  fold, for ``lm`` and ``phys``.

``--first-seed S --seeds N`` runs the paper, cable or real case on other seeds (e.g. cable
``--first-seed 80 --seeds 20``, paper ``--first-seed 30``).

Each accuracy case prints the Table II text with the paired differences to lm and, for em, its
members and how far it is from the best one (by mean test RMSE over the units); then the targets:
em at most 2 % above its best member, em - lm, em <= 0.45 mm (real).
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from calib_core.methods import algorithm_keys, make_calibrator
from calib_core.analysis.benchmark import benchmark, cv_units, format_table
from calib_core.calibrate import prepare
from calib_core.io.lasertracker import read_lasertracker, to_cable
from calib_core.models.robots import load_robot
from calib_core.simulate.session import simulate
from calib_core.runspec import RunSpec, Split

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
    return data, truth.robot, truth.run_spec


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
    p785 = prepare(read_lasertracker(REAL), robot, RunSpec(split=Split(seed=0)))
    cases = {
        "em, 96 cable points [s] (target 3)": lambda: make_calibrator("em").fit(p96.train, p96.model),
        "ga, 96 cable points [s] (target 0.3)": lambda: make_calibrator("ga").fit(p96.train, p96.model),
        f"em, {len(p785.train)} position points [s] (target 15)":
            lambda: make_calibrator("em").fit(p785.train, p785.model),
        "benchmark --preset paper --methods all --seeds 5 [s] (target 30)":
            lambda: benchmark(paper_session, algorithm_keys(), seeds=5, design="independent"),
    }
    out = {}
    for name, fn in cases.items():
        med, lo, hi, cpu = _timed(fn, 1 if "benchmark" in name else repeats)
        out[name] = {"median": med, "min": lo, "max": hi, "cpu_median": cpu}
        print(f"{name:<70} median {med:7.2f}  range {lo:.2f}-{hi:.2f}  (CPU {cpu:.2f})", flush=True)
    return out


def range_units(data):
    """The four joint-range splits: q1 and q2 above / below their medians for training."""
    for j in (0, 1):
        median = np.median(data.joints[:, j])
        for above in (True, False):
            train = data.joints[:, j] > median if above else data.joints[:, j] <= median
            yield (f"q{j + 1} {'above' if above else 'below'}", replace(data, split=np.where(train, "train", "test")
                                                                         .astype(object)),
                   load_robot("irb120"), RunSpec())


def accuracy(which: str, first_seed: int | None = None, seeds: int = 10) -> dict:
    say = lambda line: print(line, flush=True)
    first = {"paper": 5, "cable": 10, "real": 300}.get(which) if first_seed is None else first_seed
    if which == "paper":
        report = benchmark(paper_session, algorithm_keys(), seeds=seeds, first_seed=first, progress=say,
                           design="independent")
    elif which == "real":
        data, robot = read_lasertracker(REAL), load_robot("irb120")
        report = benchmark(lambda seed: (data, robot, RunSpec(split=Split(seed=seed))), REAL_METHODS, seeds=seeds,
                           first_seed=first, progress=say, design="splits")
    elif which == "realcv":
        units = cv_units(read_lasertracker(REAL), load_robot("irb120"), RunSpec(), 5, 3, 0)
        report = benchmark(units=units, methods=REAL_METHODS, progress=say, design="cv")
    elif which == "cable":
        data, robot = real_cable(), load_robot("irb120")
        report = benchmark(lambda seed: (data, robot, RunSpec(split=Split(seed=seed))), algorithm_keys(), seeds=seeds,
                           first_seed=first, progress=say, design="splits")
    elif which == "range":
        return joint_range(say)
    else:
        raise ValueError(f"unknown case {which!r}")
    print(format_table(report))
    print(targets(report, which, None if which == "realcv" else first))
    return report


def joint_range(say) -> dict:
    """Per joint-range split: each method's test RMSE, em / lm, and em's out-of-region flags."""
    out = {}
    for label, data, robot, options in range_units(read_lasertracker(REAL)):
        prepared = prepare(data, robot, options)
        row = {}
        for method in REAL_METHODS:
            cal = make_calibrator(method).fit(prepared.train, prepared.model)
            row[method] = float(np.sqrt(np.mean(np.sum((cal.predict(prepared.test.joints)
                                                        - prepared.test.measurements) ** 2, axis=1))))
            if method == "em":
                flagged = float(np.mean(~cal.region_.inside(prepared.test.joints)))
                choice = cal.result_.extra["choice"]
            say(f"{label}: {method} test RMSE {row[method]:.4f} mm")
        ratio = row["em"] / row["lm"]
        out[label] = {"test_rmse": row, "em_over_lm": ratio, "flagged_share": flagged, "em_choice": choice}
        say(f"{label}: em / lm {ratio:.3f} ({'reached' if ratio <= 1.02 else 'NOT reached'}: at most 1.02); "
            f"em chose {choice}; {100 * flagged:.0f} % of the test rows flagged out of region")
    return out


def mdh() -> dict:
    """Paired per-fold comparison of the DH and MDH models of the IRB120 on the real data."""
    from calib_core.analysis import stats
    data = read_lasertracker(REAL)
    scores = {}
    for key in ("irb120", "irb120_mdh"):
        report = benchmark(units=cv_units(data, load_robot(key), RunSpec(), 5, 3, 0), methods=["lm", "phys"],
                           baseline=None, design="cv")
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


def targets(report: dict, which: str, first_seed: int | None) -> str:
    """The issue's targets for one report, as text lines (reached / NOT reached); with seeds as
    units (``first_seed`` given) and more than ten of them, em against its members per ten seeds."""
    mean = {r["method"]: r["rmse"]["mean"] for r in report["rows"] if r["method"] != "before"}
    others = {k: v for k, v in mean.items() if k != "em"}
    best_key = min(others, key=others.get)
    lines = [f"em {mean['em']:.4f} mm vs best other method {best_key} {others[best_key]:.4f} mm "
             f"({100 * (mean['em'] / others[best_key] - 1):+.1f} %)"]
    comparison = next(c for c in report["comparisons"] if c["method"] == "em")
    lines.append(f"em - lm {comparison['mean']:+.4f} mm, interval [{comparison['low']:+.4f}, "
                 f"{comparison['high']:+.4f}], p {comparison['p_value']:.3g} ({comparison['test']})")
    warned = {r["method"]: r["runs_with_warnings"] for r in report["rows"] if r.get("runs_with_warnings")}
    lines.append(f"runs with plausibility warnings: {warned or 'none'}")
    if which in ("real", "realcv"):
        lines.append(f"em <= 0.45 mm: {'reached' if mean['em'] <= 0.45 else 'NOT reached'}")
    members = (report.get("ensemble_members") or {}).get("em")
    if members:
        excess = members["excess_over_best_member_percent"]
        lines.append(f"em {excess:+.2f} % against its best member {members['best_member']}: "
                     f"{'reached' if excess <= 2.0 else 'NOT reached'} (at most +2 %)")
        own = next(r["test_rmse"] for r in report["rows"] if r["method"] == "em")
        lines.append(chosen_elsewhere(np.asarray(own), members["member_test_rmse"]))
        if first_seed is not None:
            lines.extend(windows(np.asarray(own), members["member_test_rmse"], first_seed))
    return "\n".join(lines)


def windows(own: np.ndarray, by_member: dict, first_seed: int, size: int = 10) -> list[str]:
    """With more than ``size`` units: per window of ``size`` consecutive units, em (test RMSE per unit,
    (J,)) against the member best on that window and against the member best on all other units."""
    if len(own) <= size:
        return []
    names = list(by_member)
    T = np.array([by_member[n] for n in names]).T          # (J, M)
    lines = []
    for start in range(0, len(own) - size + 1, size):
        w = np.arange(start, start + size)
        rest = np.delete(np.arange(len(own)), w)
        here, elsewhere = int(np.argmin(T[w].mean(axis=0))), int(np.argmin(T[rest].mean(axis=0)))
        em = own[w].mean()
        lines.append(f"seeds {first_seed + start}-{first_seed + start + size - 1}: em {em:.4f} mm, "
                     f"{100 * (em / T[w, here].mean() - 1):+.1f} % against the window's best member {names[here]}, "
                     f"{100 * (em / T[w, elsewhere].mean() - 1):+.1f} % against {names[elsewhere]} "
                     f"(best on the other units)")
    return lines


def chosen_elsewhere(own: np.ndarray, by_member: dict) -> str:
    """em (test RMSE per unit, (J,)) against the member chosen on the other half of the units, per
    half: the best member picked after the fact on the same units is biased low (the best of M
    noisy means); this pick is not."""
    halves = np.array_split(np.arange(len(own)), 2)
    names = list(by_member)
    T = np.array([by_member[n] for n in names]).T          # (J, M)
    parts, picked = [], np.zeros(len(own))
    for h, other in ((halves[0], halves[1]), (halves[1], halves[0])):
        best = int(np.argmin(T[other].mean(axis=0)))
        picked[h] = T[h, best]
        parts.append(f"{names[best]} on units {h[0] + 1}-{h[-1] + 1}")
    return (f"em {100 * (own.mean() / picked.mean() - 1):+.2f} % against the member chosen on the other half "
            f"of the units ({'; '.join(parts)}): {picked.mean():.4f} mm")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("case", choices=["speed", "paper", "real", "realcv", "cable", "range", "mdh"])
    parser.add_argument("--repeats", type=int, default=3, help="runs per speed figure")
    parser.add_argument("--json", type=Path, help="also write the report as JSON")
    parser.add_argument("--first-seed", type=int, help="paper, cable, real: first seed (default 5, 10, 300)")
    parser.add_argument("--seeds", type=int, default=10, help="paper, cable, real: number of seeds (default 10)")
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

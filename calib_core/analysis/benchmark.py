"""Method comparison shaped like the paper's Table II, with paired statistics.

The units of comparison are seeds (one simulated session, or one random split of one data set,
per seed) or the K folds of ``repeats`` repeated K-fold cross-validations of one data set
(:func:`cv_units`; repeat r shuffles with seed ``first_seed + r``). Every method fits the same
training points of a unit, so methods are compared pairwise: per method the test RMSE / Std
(mean abs) / Max as mean and sd over the units, and the paired difference to ``baseline`` with
a 95 % interval and a p value (:func:`stats.paired_difference`).

The unit design decides the test (``design``):

* ``'independent'``: independent simulated data sets, one per seed: the plain paired t test
  (or the Wilcoxon signed-rank test);
* ``'splits'``: random train/test splits of one data set, and ``'cv'``: folds of repeated
  cross-validation: the units share training points, so the paired t test uses Nadeau and
  Bengio's corrected variance ``(1/J + n_test/n_train) s^2``; a rank test has no such
  correction and is refused.

For an ensemble the members' test RMSE is kept too, so "never worse than its best member" can be
checked; every fit is also judged for plausibility (:mod:`plausibility`) and the count of
runs with warnings is kept per method.
"""
from __future__ import annotations

import time
from dataclasses import replace
from typing import Callable

import numpy as np

from calib_core.analysis import metrics, stats
from calib_core.methods import algorithm_keys, make_calibrator
from calib_core.calibrate import evaluate, plausibility_warnings, prepare
from calib_core.io.dataset import Dataset
from calib_core.models.robots import RobotModel
from calib_core.runspec import RunSpec, Split

METRICS = ("rmse", "mean_abs", "max")
DESIGNS = ("independent", "splits", "cv")


def cv_units(dataset: Dataset, robot: RobotModel, spec: RunSpec, k: int, repeats: int,
             first_seed: int = 0):
    """``(label, dataset with a train/test split, robot, spec)`` per fold of repeated K-fold CV
    (the fold is the split; the spec's split is only the method's seed)."""
    n = len(dataset)
    if not 2 <= k <= n:
        raise ValueError(f"--cv: expected 2 <= K <= {n} (rows), got {k}")
    for r in range(repeats):
        seed = first_seed + r
        folds = np.array_split(np.random.default_rng(seed).permutation(n), k)
        for f, fold in enumerate(folds):
            split = np.full(n, "train", dtype=object)
            split[fold] = "test"
            yield (f"repeat {seed} fold {f + 1}", replace(dataset, split=split), robot,
                   replace(spec, split=Split(seed=seed * 100 + f)))


def member_test_rmse(calibrator, test: Dataset) -> dict | None:
    """Test RMSE per ensemble member (``calibrator.members_`` key -> fitted), else None."""
    members = getattr(calibrator, "member_calibrators", None)
    if members is None:
        return None
    return {key: metrics.rmse(test.measurements, cal.predict(test.joints)) for key, cal in members().items()}


def check_design(design: str | None, test: str) -> None:
    """ValueError naming the option: an unknown design, or a rank test on resampled units."""
    if design not in DESIGNS:
        raise ValueError(f"design: expected one of {DESIGNS} (independent data sets, random splits or "
                         f"cross-validation folds of one data set), got {design!r}")
    if test not in stats.TESTS:
        raise ValueError(f"test: expected one of {stats.TESTS}, got {test!r}")
    if test == "wilcoxon" and design != "independent":
        raise ValueError("test: the Wilcoxon signed-rank test has no correction for units that share "
                         f"training points ({design} of one data set) and would be anti-conservative; "
                         "use the corrected t test ('t')")


def benchmark(sessions: Callable[[int], tuple[Dataset, RobotModel, RunSpec]] | None = None,
              methods=None, seeds: int = 1, first_seed: int = 0, baseline: str | None = "lm",
              test: str = "t", units=None, progress: Callable[[str], None] | None = None,
              design: str | None = None) -> dict:
    """Run ``methods`` on each unit and compare them.

    Parameters
    ----------
    sessions : callable, optional
        ``sessions(seed) -> (dataset, robot, spec)`` for seeds (the spec's method is not used)
        ``first_seed .. first_seed + seeds - 1``.
    units : iterable, optional
        Instead of ``sessions``: ``(label, dataset, robot, spec)`` per unit (e.g. :func:`cv_units`).
    baseline : str or None
        Method the others are compared with (added to ``methods`` when missing).
    test : {'t', 'wilcoxon'}
        Paired test of the differences ('wilcoxon' only for independent data sets).
    design : {'independent', 'splits', 'cv'}
        What the units are (see the module docstring); required with ``sessions``, 'cv' by
        default with ``units``.

    Returns
    -------
    dict
        ``{"methods", "design", "units", "rows": [{"method", "rmse", "mean_abs", "max",
        "fit_seconds", "test_rmse"}], "comparisons": [{"method", "baseline", ...}],
        "ensemble_members": {...} or None, "ensemble_rounds", "wall_seconds"}``; metrics are
        ``{"mean", "sd", "n"}`` over units, mm; ``test_rmse`` the per-unit values. The first row is "before".
    """
    methods = list(methods or algorithm_keys())
    if baseline and baseline not in methods:
        methods = [baseline] + methods
    if units is None:
        if sessions is None:
            raise ValueError("benchmark: give sessions or units")
        check_design(design, test)
        units = ((f"seed {s}", *sessions(s)) for s in range(first_seed, first_seed + seeds))
        info = {"kind": design, "seeds": list(range(first_seed, first_seed + seeds))}
    else:
        design = design or "cv"
        check_design(design, test)
        info = {"kind": design}
    start = time.perf_counter()
    collected = {m: {k: [] for k in METRICS + ("fit_seconds",)} for m in ["before"] + methods}
    warned = {m: 0 for m in methods}
    members, rounds, labels, ratios = {}, [], [], []
    for label, dataset, robot, spec in units:
        prepared = prepare(dataset, robot, spec)
        labels.append(label)
        ratios.append(len(prepared.test) / len(prepared.train))
        for method in methods:
            cal = make_calibrator(method, random_state=spec.split.seed).fit(prepared.train, prepared.model)
            run = evaluate(prepared, cal, robot.key)
            warned[method] += bool(plausibility_warnings(run))
            for k in METRICS:
                collected[method][k].append(run.metrics["after"]["test"][k])
            collected[method]["fit_seconds"].append(cal.result_.fit_seconds)
            if run.rounds is not None:
                rounds.append(run.rounds)
            by_member = member_test_rmse(cal, prepared.test)
            if by_member is not None:
                for key, value in by_member.items():
                    members.setdefault(method, {}).setdefault(key, []).append(value)
            if progress:
                progress(f"{label}: {method} test RMSE {run.metrics['after']['test']['rmse']:.4f} mm "
                         f"in {cal.result_.fit_seconds:.2f} s")
        for k in METRICS:
            collected["before"][k].append(run.metrics["before"]["test"][k])
        collected["before"]["fit_seconds"].append(0.0)
    ratio = None if design == "independent" else float(np.mean(ratios))
    info.update(units=len(labels), mean_test_train_ratio=float(np.mean(ratios)),
                correction=None if ratio is None else "Nadeau-Bengio (1/J + n_test/n_train)")
    rows = [{"method": m, **{k: stats.spread(v) for k, v in c.items()}, "test_rmse": c["rmse"],
             "runs_with_warnings": warned.get(m)} for m, c in collected.items()]
    comparisons = []
    if baseline:
        base = collected[baseline]["rmse"]
        comparisons = [{"method": m, "baseline": baseline,
                        **stats.paired_difference(collected[m]["rmse"], base, test, test_train_ratio=ratio)}
                       for m in methods if m != baseline]
    ensemble_members = None
    if members:
        ensemble_members = {}
        for method, by_key in members.items():
            own = np.asarray(collected[method]["rmse"])
            best_key = min(by_key, key=lambda k: np.mean(by_key[k]))
            ensemble_members[method] = {
                "members": {k: stats.spread(v) for k, v in by_key.items()},
                "member_test_rmse": {k: [float(x) for x in v] for k, v in by_key.items()},
                "best_member": best_key,
                "excess_over_best_member_percent": float(100 * (own.mean() / np.mean(by_key[best_key]) - 1)),
            }
    series = None
    if rounds:
        series = [{"round": r["round"], "method": r["method"],
                   **{k: stats.spread([unit[i]["test"][k] for unit in rounds]) for k in METRICS}}
                  for i, r in enumerate(rounds[0])]
    return {"methods": methods, "design": info, "units": labels, "seeds": len(labels), "rows": rows,
            "baseline": baseline, "comparisons": comparisons, "ensemble_members": ensemble_members,
            "ensemble_rounds": series, "wall_seconds": time.perf_counter() - start}


def format_table(report: dict) -> str:
    """Table II as text: test-split metrics, mean +- sd over units, mm, and the paired comparison."""
    pm = lambda s: f"{s['mean']:.3f} +- {s['sd']:.3f}"
    design = report["design"]
    what = {"independent": lambda: f"independent data sets, seeds {design['seeds'][0]}-{design['seeds'][-1]}",
            "splits": lambda: f"random splits of one data set, seeds {design['seeds'][0]}-{design['seeds'][-1]}",
            "cv": lambda: f"{design['units']} cross-validation folds"}[design["kind"]]()
    lines = [f"Test split, mean +- sd over {what}; mm. Std is the paper's mean absolute error.",
             f"{'Item':<8}{'RMSE':>18}{'Std (mean abs)':>18}{'Max':>18}{'fit s':>9}"]
    rows = [r for r in report["rows"] if r["method"] != "before"]
    best = min(rows, key=lambda r: r["rmse"]["mean"])
    for r in report["rows"]:
        mark = "  <- lowest mean" if r is best else ""
        warned = r.get("runs_with_warnings")
        mark += f"  ({warned} run(s) with warnings)" if warned else ""
        lines.append(f"{r['method'].upper():<8}{pm(r['rmse']):>18}{pm(r['mean_abs']):>18}{pm(r['max']):>18}"
                     f"{r['fit_seconds']['mean']:>9.2f}{mark}")
    if report["comparisons"]:
        c0 = report["comparisons"][0]
        lines += ["", f"Paired difference of test RMSE to {report['baseline'].upper()} "
                      f"({c0['test']} test, {int(100 * c0['level'])} % t interval), mm:",
                  f"{'Item':<8}{'mean diff':>11}{'interval':>22}{'p':>9}{'wins':>7}"]
        for c in report["comparisons"]:
            interval = "-" if c["low"] is None else f"[{c['low']:+.4f}, {c['high']:+.4f}]"
            p = "-" if c["p_value"] is None else f"{c['p_value']:.3g}"
            lines.append(f"{c['method'].upper():<8}{c['mean']:>+11.4f}{interval:>22}{p:>9}"
                         f"{c['wins']:>4}/{c['n']}")
    for method, info in (report.get("ensemble_members") or {}).items():
        parts = ", ".join(f"{k} {pm(v)}" for k, v in info["members"].items())
        lines += ["", f"{method.upper()} members (test RMSE, mm): {parts}",
                  f"{method.upper()} is {info['excess_over_best_member_percent']:+.1f} % against its best "
                  f"member ({info['best_member']})"]
    if report["ensemble_rounds"]:
        lines += ["", "Ensemble after each round (paper Fig. 2), test split:",
                  f"{'round':<7}{'added':<8}{'RMSE':>18}{'Std (mean abs)':>18}{'Max':>18}"]
        for r in report["ensemble_rounds"]:
            lines.append(f"{r['round']:<7}{r['method']:<8}{pm(r['rmse']):>18}{pm(r['mean_abs']):>18}"
                         f"{pm(r['max']):>18}")
    lines.append(f"\nwall time {report['wall_seconds']:.1f} s")
    return "\n".join(lines)

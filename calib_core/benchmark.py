"""Method comparison shaped like the paper's Table II, over seeds.

For each seed the session is prepared once (split, setup fit, identifiability)
and every method fits the same training points; test RMSE / Std (mean abs) /
Max are then given as mean and sd over the seeds, with the fit time.
"""
from __future__ import annotations

import time
from typing import Callable

import numpy as np

from .algorithms import algorithm_keys, make_calibrator
from .calibrate import RunOptions, evaluate, prepare
from .data import Dataset
from .robots import RobotModel

METRICS = ("rmse", "mean_abs", "max")


def _stats(values) -> dict:
    a = np.asarray(values, dtype=float)
    return {"mean": float(a.mean()), "sd": float(a.std(ddof=1)) if a.size > 1 else 0.0}


def benchmark(sessions: Callable[[int], tuple[Dataset, RobotModel, RunOptions]], methods=None,
              seeds: int = 1, progress: Callable[[str], None] | None = None) -> dict:
    """Run ``methods`` on ``sessions(seed)`` for seeds 0..seeds-1.

    Returns
    -------
    dict
        ``{"methods", "seeds", "rows": [{"method", "rmse", "mean_abs", "max", "fit_seconds"}],
        "ensemble_rounds": [{"round", "method", "rmse", "mean_abs", "max"}] or None,
        "wall_seconds"}``; each metric is ``{"mean", "sd"}`` over seeds, mm. The first
        row is "before".
    """
    methods = list(methods or algorithm_keys())
    start = time.perf_counter()
    collected = {m: {k: [] for k in METRICS + ("fit_seconds",)} for m in ["before"] + methods}
    rounds = []
    for seed in range(seeds):
        dataset, robot, options = sessions(seed)
        prepared = prepare(dataset, robot, options)
        for method in methods:
            cal = make_calibrator(method, random_state=seed).fit(prepared.train, prepared.model)
            run = evaluate(prepared, cal, robot.key)
            for k in METRICS:
                collected[method][k].append(run.metrics["after"]["test"][k])
            collected[method]["fit_seconds"].append(cal.result_.fit_seconds)
            if run.rounds is not None:
                rounds.append(run.rounds)
            if progress:
                progress(f"seed {seed}: {method} test RMSE {run.metrics['after']['test']['rmse']:.4f} mm "
                         f"in {cal.result_.fit_seconds:.2f} s")
        for k in METRICS:
            collected["before"][k].append(run.metrics["before"]["test"][k])
        collected["before"]["fit_seconds"].append(0.0)
    rows = [{"method": m, **{k: _stats(v) for k, v in c.items()}} for m, c in collected.items()]
    series = None
    if rounds:
        series = [{"round": r["round"], "method": r["method"],
                   **{k: _stats([seed_rounds[i]["test"][k] for seed_rounds in rounds]) for k in METRICS}}
                  for i, r in enumerate(rounds[0])]
    return {"methods": methods, "seeds": seeds, "rows": rows, "ensemble_rounds": series,
            "wall_seconds": time.perf_counter() - start}


def format_table(report: dict) -> str:
    """Table II as text: test-split metrics, mean +- sd over seeds, mm."""
    pm = lambda s: f"{s['mean']:.3f} +- {s['sd']:.3f}"
    lines = [f"Test split, mean +- sd over {report['seeds']} seed(s); mm. Std is the paper's mean absolute error.",
             f"{'Item':<8}{'RMSE':>18}{'Std (mean abs)':>18}{'Max':>18}{'fit s':>9}"]
    best = min((r for r in report["rows"] if r["method"] != "before"), key=lambda r: r["rmse"]["mean"])
    for r in report["rows"]:
        mark = "  <- best" if r is best else ""
        lines.append(f"{r['method'].upper():<8}{pm(r['rmse']):>18}{pm(r['mean_abs']):>18}{pm(r['max']):>18}"
                     f"{r['fit_seconds']['mean']:>9.2f}{mark}")
    if report["ensemble_rounds"]:
        lines += ["", "Ensemble after each round (paper Fig. 2), test split:",
                  f"{'round':<7}{'added':<8}{'RMSE':>18}{'Std (mean abs)':>18}{'Max':>18}"]
        for r in report["ensemble_rounds"]:
            lines.append(f"{r['round']:<7}{r['method']:<8}{pm(r['rmse']):>18}{pm(r['mean_abs']):>18}"
                         f"{pm(r['max']):>18}")
    lines.append(f"\nwall time {report['wall_seconds']:.1f} s")
    return "\n".join(lines)

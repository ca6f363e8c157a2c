"""LM fit time and memory: 96 cable points, 785 real position points, 10k and 100k points.

Run: ``python benchmarks/bench_lm.py [--json out.json]``. Prints one line per case: the median
fit time over repeats (the method's ``fit`` only; the setup fit and identifiability are
reported apart as ``prepare``), the peak of memory allocated during one fit (tracemalloc)
and per point, and the time per residual/Jacobian evaluation per 1,000 points: constant
when the cost is linear in N (the number of LM iterations varies with the data). Targets: <= 30 ms (96 cable),
<= 100 ms (785 position).
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
import tracemalloc
from dataclasses import replace
from pathlib import Path

from calib_core.methods import make_calibrator
from calib_core.calibrate import prepare
from calib_core.io.lasertracker import read_lasertracker
from calib_core.models.robots import load_robot
from calib_core.simulate.presets import PRESETS
from calib_core.simulate.session import simulate
from calib_core.runspec import RunSpec, Setup, Split

REAL = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "irb120-lasertracker"


def cases():
    data, truth = simulate("paper", seed=0)
    yield "paper preset, cable", data, truth.robot, truth.run_spec, 30.0
    if (REAL / "joints_deg.txt").is_file():
        yield "real IRB120, position", read_lasertracker(REAL), load_robot("irb120"), \
            RunSpec(setup=Setup(tool=(0, 0, 118)), split=Split(seed=0)), 100.0
    for n in (10_000, 100_000):
        preset = replace(PRESETS["laser-tracker"], n_poses=n)
        data, truth = simulate(preset, seed=0)
        yield f"simulated {n // 1000}k, position", data, truth.robot, truth.run_spec, None


def measure(data, robot, options, repeats):
    t0 = time.perf_counter()
    p = prepare(data, robot, options)
    prep = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        cal = make_calibrator("lm").fit(p.train, p.model)
        times.append(time.perf_counter() - t0)
    tracemalloc.start()
    make_calibrator("lm").fit(p.train, p.model)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return p, cal, prep, statistics.median(times), peak


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="also write the figures to this file")
    args = parser.parse_args()
    rows = []
    print(f"{'case':<26}{'n_train':>8}{'params':>7}{'iter':>5}{'fit ms':>9}{'ms/iter/1k':>11}"
          f"{'peak MB':>9}{'kB/pt':>7}{'prepare ms':>11}  target")
    for name, data, robot, options, target in cases():
        repeats = 15 if len(data) < 5000 else 3
        p, cal, prep, fit, peak = measure(data, robot, options, repeats)
        n = len(p.train)
        per_iter = fit * 1e6 / n / max(cal.result_.nfev, 1)
        row = {"case": name, "n_train": n, "parameters": p.model.n, "iterations": cal.result_.n_iter,
               "fit_ms": fit * 1e3, "ms_per_evaluation_per_1k_points": per_iter,
               "peak_mb": peak / 2 ** 20, "kb_per_point": peak / 1024 / n,
               "prepare_ms": prep * 1e3, "target_ms": target}
        rows.append(row)
        verdict = "" if target is None else (f"<= {target:.0f} ms " + ("met" if fit * 1e3 <= target else "MISSED"))
        print(f"{name:<26}{n:>8}{p.model.n:>7}{cal.result_.n_iter:>5}{fit * 1e3:>9.1f}"
              f"{per_iter:>11.3f}{peak / 2 ** 20:>9.1f}{peak / 1024 / n:>7.2f}{prep * 1e3:>11.1f}  {verdict}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()

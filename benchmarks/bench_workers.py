"""Queue throughput (printed, not asserted): ``python benchmarks/bench_workers.py [--jobs 50] [--json PATH]``.

50 ``lm`` jobs (120 points, different seeds) are queued first, then one ``armcal worker`` with 1,
then with 2 worker processes drains them; jobs/s counts from the first job's start to the last
one's end (the job table's timestamps), so the consumer's start-up is left out ("wall" includes it).
Backends: SQLite + SqliteHuey always; PostgreSQL + RedisHuey when ``ARMCAL_TEST_POSTGRES_URL`` and
``ARMCAL_TEST_REDIS_URL`` are set (``eval "$(bash .ci/services)"``), each run on a new database
and queue, dropped after. Real processes throughout (tests/app's ``Service``).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tests.app.conftest import Service  # noqa: E402


def _backends() -> list[tuple[str, dict]]:
    backends = [("sqlite + SqliteHuey", {})]
    pg, redis_url = os.environ.get("ARMCAL_TEST_POSTGRES_URL"), os.environ.get("ARMCAL_TEST_REDIS_URL")
    if pg and redis_url:
        backends.append(("postgresql + RedisHuey", {"postgres": pg, "redis": redis_url}))
    else:
        print("PostgreSQL + Redis: skipped (ARMCAL_TEST_POSTGRES_URL / ARMCAL_TEST_REDIS_URL not set)")
    return backends


def _run(data_dir: Path, backend: dict, processes: int, n_jobs: int, tag: str) -> dict:
    from calib_core.io.writer import write_csv
    from calib_core.simulate.session import simulate

    settings, cleanup = {}, None
    if backend:
        from sqlalchemy import create_engine, text
        from sqlalchemy.engine import make_url
        name = f"armcal_bench_{tag}"
        admin = create_engine(make_url(backend["postgres"]), isolation_level="AUTOCOMMIT")
        with admin.connect() as conn:
            conn.execute(text(f'CREATE DATABASE "{name}"'))
        settings = {"database_url": make_url(backend["postgres"]).set(database=name)
                    .render_as_string(hide_password=False),
                    "queue": "redis", "redis_url": backend["redis"], "queue_name": f"armcalbench{tag}"}

        def cleanup():
            with admin.connect() as conn:
                conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
            admin.dispose()

    dataset, truth = simulate("paper", seed=0)
    csv = data_dir / "paper.csv"
    data_dir.mkdir(parents=True, exist_ok=True)
    write_csv(dataset, csv)
    svc = Service(data_dir, **settings)
    try:
        opts = truth.run_spec
        ms = svc.upload(csv.read_bytes(), name="bench",
                        anchor=",".join(str(float(v)) for v in opts.setup.anchor),
                        tool=",".join(str(float(v)) for v in opts.setup.tool)).json()
        ids = [svc.client.post("/jobs", json={"session_id": ms["id"], "algorithm": "lm", "seed": s}).json()[0]["id"]
               for s in range(n_jobs)]
        start = time.perf_counter()
        svc.start_worker(workers=processes)
        while True:
            jobs = svc.client.get("/jobs", params={"session_id": ms["id"], "limit": 1000}).json()["data"]
            if all(j["status"] in ("succeeded", "failed", "cancelled") for j in jobs):
                break
            if time.perf_counter() - start > 600:
                raise TimeoutError("the jobs did not finish in 10 minutes")
            time.sleep(0.25)          # light polling: the API shares the 2 cores with the workers
        wall = time.perf_counter() - start
        assert sorted(j["id"] for j in jobs) == sorted(ids)
        failed = [j["id"] for j in jobs if j["status"] != "succeeded"]
        first = min(datetime.fromisoformat(j["started_at"]) for j in jobs)
        last = max(datetime.fromisoformat(j["finished_at"]) for j in jobs)
        busy = (last - first).total_seconds()
        return {"processes": processes, "jobs": n_jobs, "failed": len(failed), "seconds": round(busy, 3),
                "jobs_per_s": round(n_jobs / busy, 2), "wall_seconds": round(wall, 3),
                "attempts": sorted({j["attempts"] for j in jobs})}
    finally:
        svc.stop()
        if cleanup:
            cleanup()


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=50)
    parser.add_argument("--repeat", type=int, default=3, help="runs per configuration; the median is shown")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = parser.parse_args(argv)
    figures = []
    tag = f"{os.getpid()}{int(time.time()) % 100000}"
    with tempfile.TemporaryDirectory() as tmp:
        for label, backend in _backends():
            for processes in (1, 2):
                runs = []
                for _ in range(args.repeat):
                    n = len(figures) * args.repeat + len(runs)
                    runs.append(_run(Path(tmp) / str(n), backend, processes, args.jobs, f"{tag}x{n}"))
                rates = sorted(r["jobs_per_s"] for r in runs)
                median_run = sorted(runs, key=lambda r: r["jobs_per_s"])[len(runs) // 2]
                row = {**median_run, "backend": label, "runs": runs,
                       "jobs_per_s": statistics.median(rates), "jobs_per_s_range": [rates[0], rates[-1]],
                       "failed": sum(r["failed"] for r in runs)}
                figures.append(row)
                print(f"{label:24s} {processes} worker process{'es' if processes > 1 else '  '}: "
                      f"{row['jobs']} lm jobs: median {row['jobs_per_s']:6.2f} jobs/s "
                      f"(range {rates[0]:.2f}-{rates[-1]:.2f} over {len(runs)} runs; median run "
                      f"{row['seconds']:.2f} s, wall incl. worker start {row['wall_seconds']:.2f} s; "
                      f"failed {row['failed']}, attempts {row['attempts']})", flush=True)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"machine: {os.cpu_count()} cores, load average {load:.1f} at the end (other work skews these)")
    if args.json:
        args.json.write_text(json.dumps(figures, indent=2))


if __name__ == "__main__":
    main()

"""Comparison of several jobs (Table II) and its plots; the ids stay in the URL."""
from __future__ import annotations

from typing import Annotated

import numpy as np
from fastapi import APIRouter, HTTPException, Query
from fastapi.responses import JSONResponse
from sqlalchemy import select
from sqlalchemy.orm import selectinload

from calib_core.analysis import stats

from ... import plots
from ...models import CalibrationJob
from ...schemas import ComparePublic, CompareRow, SplitMetrics, Verdict
from ..deps import MAX_ID, SessionDep

router = APIRouter(prefix="/compare", tags=["compare"])

JobIds = Annotated[str, Query(description="comma-separated job ids, e.g. 1,2,3",
                              examples=["1,2,3"], max_length=2000)]


def load_jobs(db, job_ids: str) -> list[CalibrationJob]:
    try:
        ids = [int(p) for p in job_ids.split(",") if p.strip()]
    except ValueError:
        raise HTTPException(status_code=422, detail=f"job_ids: expected comma-separated integers, got {job_ids!r}") from None
    if not ids or not all(1 <= i <= MAX_ID for i in ids):
        raise HTTPException(status_code=422, detail=f"job_ids: give job ids from 1 to {MAX_ID}, got {job_ids!r}")
    jobs = {j.id: j for j in db.scalars(select(CalibrationJob).options(selectinload(CalibrationJob.result),
                                                                       selectinload(CalibrationJob.session))
                                        .where(CalibrationJob.id.in_(ids)))}
    missing = [i for i in ids if i not in jobs]
    if missing:
        raise HTTPException(status_code=404, detail=f"job_ids: no job {', '.join(map(str, missing))}")
    return [jobs[i] for i in dict.fromkeys(ids)]


def _metrics(result, split: str) -> SplitMetrics | None:
    m = result.data["metrics"]["after"].get(split) if result else None
    if not m or m.get("rmse") is None:
        return None
    return SplitMetrics(rmse=m["rmse"], std=m["mean_abs"], max=m["max"])


def _test_points(result, error=lambda p: p["after"]) -> tuple[tuple, list] | None:
    """(test row indices, ``error(point)`` of each) of a stored result (default: the error after
    calibration), or None."""
    points = [p for p in (result.data.get("points") or []) if p.get("split") == "test"] if result else []
    if not points:
        return None
    points = sorted(points, key=lambda p: p["index"])
    return tuple(p["index"] for p in points), [error(p) for p in points]


def _verdict(errors: dict[int, list]) -> Verdict:
    """The paired ranking of the jobs' test errors ``{job id: (N,)}`` on the same test points."""
    ranking = stats.rank_runs(errors, paired=True)
    tied = [k for k, d in ranking["differences"].items() if d["tied"]]
    leader = ranking["leader"]
    return Verdict(test_rmse={k: float(np.sqrt(np.mean(np.square(e)))) for k, e in errors.items()},
                   leader_job_id=leader, verdict=ranking["verdict"],
                   tied_job_ids=[leader, *tied] if ranking["verdict"] == "tied" else [])


def per_target(jobs: list[CalibrationJob]) -> tuple[dict[str, Verdict] | None, Verdict | None]:
    """Verdicts per target and on the orientation errors of jobs that share their test points;
    (None, None) for one target without orientation."""
    done = [j for j in jobs if _test_points(j.result) is not None]
    first = next((p for p in (done[0].result.data["points"] if done else ())), {})
    names = list(first.get("targets") or ())
    targets = {name: _verdict({j.id: _test_points(j.result, lambda p: p["targets"][name]["after"])[1]
                               for j in done}) for name in names} or None
    orientation = _verdict({j.id: _test_points(j.result, lambda p: p["orientation_after"])[1] for j in done}) \
        if "orientation_after" in first else None
    return targets, orientation


def compare_table(jobs: list[CalibrationJob]) -> ComparePublic:
    """Rows with bootstrap intervals of the test RMSE.

    A best is crowned only among jobs on one session that hold out the same test points (errors
    on different data are not comparable; ``note`` says why none is marked), and only when the
    leader beats the runner-up beyond the interval of their difference, else "tied"."""
    rows = []
    for j in jobs:
        interval = (j.result.data.get("test_rmse_interval") or {}) if j.result else {}
        rows.append(CompareRow(job_id=j.id, session_id=j.session_id, session_name=j.session.name,
                               algorithm=j.algorithm, status=j.status,
                               train=_metrics(j.result, "train"), test=_metrics(j.result, "test"),
                               fit_seconds=j.result.fit_seconds if j.result else None, best=False,
                               test_rmse_low=interval.get("low"), test_rmse_high=interval.get("high")))
    session_ids = sorted({r.session_id for r in rows})
    same = len(session_ids) == 1
    tests = {j.id: _test_points(j.result) for j in jobs}
    tests = {k: v for k, v in tests.items() if v is not None}
    same_test_points = len({(j.session_id, tests[j.id][0]) for j in jobs if j.id in tests}) <= 1
    splits = {(j.spec or {}).get("split", {}).get("seed", j.seed) if not j.session.has_split else None
              for j in jobs if j.result is not None}
    fractions = {j.test_fraction for j in jobs if j.result is not None}
    same_test_points = same_test_points and len(splits) <= 1 and len(fractions) <= 1
    note = None
    ranking = {"leader": None, "verdict": None, "differences": {}}
    targets, orientation = None, None
    if not same:
        note = (f"these jobs are on {len(session_ids)} sessions ({', '.join(map(str, session_ids))}): "
                "errors on different data are not comparable, so no best is marked")
    elif not same_test_points:
        note = "these jobs hold out different test points (seed or test fraction): no best is marked"
    else:
        ranking = stats.rank_runs({k: v[1] for k, v in tests.items()}, paired=True)
        targets, orientation = per_target(jobs)
    by_id = {r.job_id: r for r in rows}
    if ranking["leader"] is not None:
        leader = by_id[ranking["leader"]]
        leader.best = ranking["verdict"] == "best"
        leader.tied = ranking["verdict"] == "tied"
        for job_id, d in ranking["differences"].items():
            by_id[job_id].tied = d["tied"]
            by_id[job_id].diff_to_leader = d
    elif same and not tests and any(r.train for r in rows):   # no test split: the lowest train RMSE, unjudged
        ranking["leader"] = min((r for r in rows if r.train), key=lambda r: r.train.rmse).job_id
    return ComparePublic(rows=rows, best_job_id=ranking["leader"] if ranking["verdict"] == "best" else None,
                         leader_job_id=ranking["leader"], verdict=ranking["verdict"],
                         tied_job_ids=[r.job_id for r in rows if r.tied],
                         paired=same and same_test_points and bool(tests),
                         same_session=same, session_ids=session_ids, note=note, targets=targets,
                         orientation=orientation)


@router.get("", response_model=ComparePublic)
def compare(db: SessionDep, job_ids: JobIds) -> ComparePublic:
    """Table II: RMSE / Std / Max on train and test per job, fit time, the best marked."""
    return compare_table(load_jobs(db, job_ids))


@router.get("/plots/{kind}")
def compare_plot(db: SessionDep, kind: str, job_ids: JobIds) -> JSONResponse:
    if kind not in plots.COMPARE_PLOTS:
        raise HTTPException(status_code=404, detail=f"kind: unknown plot {kind!r}; known: {', '.join(plots.COMPARE_PLOTS)}")
    jobs = [j for j in load_jobs(db, job_ids) if j.result is not None]
    try:
        return JSONResponse(plots.COMPARE_PLOTS[kind](jobs))
    except plots.NoData as exc:
        raise HTTPException(status_code=404, detail=f"kind: {exc}") from None

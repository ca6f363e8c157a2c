"""The client: one method per REST call of the lab loop, dataclasses for what comes back."""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import httpx

API = "/api/v1"
FINAL = ("succeeded", "failed", "cancelled")


class ArmCalError(RuntimeError):
    """The service answered with an error; ``detail`` names the field, row or column."""

    def __init__(self, status: int, detail: str, method: str, url: str):
        super().__init__(f"{method} {url}: {status} {detail}")
        self.status, self.detail = status, detail


class JobFailed(ArmCalError):
    """``wait(..., raise_on_failure=True)`` found a job that failed or was cancelled."""


def _rows(values) -> list[list[float]]:
    """Rows of numbers from lists, tuples or a numpy array."""
    if hasattr(values, "tolist"):
        values = values.tolist()
    return [[float(v) for v in row] for row in values]


@dataclass(frozen=True)
class Session:
    """An uploaded measurement session."""

    id: int
    name: str
    robot_key: str
    measurement: str
    n_samples: int
    raw: dict = field(repr=False)

    @classmethod
    def from_json(cls, d: dict) -> "Session":
        return cls(d["id"], d["name"], d["robot_key"], d["measurement"], d["n_samples"], d)


@dataclass(frozen=True)
class Job:
    """A calibration job; ``progress`` is 0-100."""

    id: int
    session_id: int
    algorithm: str
    status: str
    progress: float
    message: str
    error: str | None
    raw: dict = field(repr=False)

    @classmethod
    def from_json(cls, d: dict) -> "Job":
        return cls(d["id"], d["session_id"], d["algorithm"], d["status"], d["progress"], d["message"],
                   d.get("error"), d)

    @property
    def done(self) -> bool:
        return self.status in FINAL


@dataclass(frozen=True)
class Result:
    """A succeeded job's result: ``metrics[stage][split][metric]`` in mm (``stage``: before/after)."""

    job_id: int
    algorithm: str
    metrics: dict
    parameters: list[dict]
    dropped: list[dict]
    raw: dict = field(repr=False)

    @property
    def test_rmse(self) -> float | None:
        return self.metrics["after"]["test"]["rmse"]


@dataclass(frozen=True)
class CompareRow:
    """One job of a comparison; ``best`` or ``tied`` (within noise of the leader, the leader too)."""

    job_id: int
    algorithm: str
    status: str
    test_rmse: float | None
    train_rmse: float | None
    best: bool
    tied: bool = False


@dataclass(frozen=True)
class Compare:
    """Table II over several jobs.

    ``leader_job_id`` has the lowest test RMSE (the lowest train RMSE when no job has test
    points). ``verdict`` is ``"best"`` when the runner-up is worse beyond the 95 % bootstrap
    interval of their difference, ``"tied"`` when not (``tied_job_ids``: the leader and every
    job within noise of it), None when nothing could be ranked (jobs on different sessions or
    test points; ``note`` says why). ``best_job_id`` is the leader only when the verdict is best.
    """

    rows: list[CompareRow]
    best_job_id: int | None
    leader_job_id: int | None
    verdict: str | None
    tied_job_ids: list[int]
    note: str | None
    raw: dict = field(repr=False)
    targets: dict | None = None        # several targets: per target {"leader_job_id", "verdict", ...}
    orientation: dict | None = None    # with an orientation error: the same for it


@dataclass(frozen=True)
class Compensation:
    """Joint commands (deg) per target, their change from the nominal solution (deg), the remaining
    predicted error (mm); ``flags`` per row (``large_change``, ``nominal_miss``, ``at_limit``,
    ``not_converged``) and ``summary`` (their counts, the thresholds, ``nominal``: given/computed)."""

    joints_deg: list[list[float]]
    change_deg: list[list[float]]
    predicted_error_mm: list[float]
    at_limit: list[bool]
    prediction: str
    nominal_deg: list[list[float]]
    nominal_error_mm: list[float]
    flags: list[list[str]]
    summary: dict
    csv: str = field(repr=False)

    @property
    def max_error_mm(self) -> float:
        return max(self.predicted_error_mm)

    @classmethod
    def from_json(cls, d: dict) -> "Compensation":
        rows = d["rows"]
        return cls([r["joints_deg"] for r in rows], [r["change_deg"] for r in rows],
                   [r["predicted_error_mm"] for r in rows], [r["at_limit"] for r in rows], d["prediction"],
                   [r["nominal_deg"] for r in rows], [r["nominal_error_mm"] for r in rows],
                   [r["flags"] for r in rows], d["summary"], d["csv"])


@dataclass(frozen=True)
class Validation:
    """A stored model scored on a session: ``metrics[split]`` (``all``, and ``train``/``test``) in mm,
    ``baseline`` the nominal robot's metrics on it (its own set-up registered), ``registration`` (the
    tracker frame or cable anchor: ``mode`` registered/kept, ``residual_rmse_mm``, ``change``) and
    ``warnings`` (repeated training poses, the training session itself)."""

    id: int
    job_id: int
    session_id: int
    rmse: float | None
    metrics: dict
    baseline: dict
    registration: dict
    warnings: list[str]
    raw: dict = field(repr=False)

    @classmethod
    def from_json(cls, d: dict) -> "Validation":
        data = d["data"]
        return cls(d["id"], d["job_id"], d["session_id"], d["rmse"], data["metrics"],
                   data["baseline"]["metrics"], data["registration"], data["warnings"], d)


@dataclass
class ProgramFilter:
    """A filtered robot program: its file name, text and the summary (corrections, flags, notes)."""

    filename: str
    program: str
    summary: dict


class ArmCal:
    """A connection to an ArmCal service.

    Parameters
    ----------
    url : str
        The service, e.g. ``http://127.0.0.1:8000`` (``/api/v1`` is added).
    token : str, optional
        ``ARMCAL_API_TOKEN`` of the service, when it has one.
    timeout : float
        Seconds per request (default 60).
    """

    def __init__(self, url: str, token: str | None = None, timeout: float = 60.0,
                 transport: httpx.BaseTransport | None = None):
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.http = httpx.Client(base_url=url.rstrip("/") + API, headers=headers, timeout=timeout,
                                 transport=transport)

    def close(self) -> None:
        self.http.close()

    def __enter__(self) -> "ArmCal":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _call(self, method: str, path: str, **kw) -> httpx.Response:
        r = self.http.request(method, path, **kw)
        if r.status_code >= 400:
            try:
                detail = r.json().get("detail", r.text)
            except ValueError:
                detail = r.text
            raise ArmCalError(r.status_code, detail if isinstance(detail, str) else json.dumps(detail),
                              method, path)
        return r

    # --- the loop --------------------------------------------------------------------------

    def health(self) -> dict:
        return self._call("GET", "/health").json()

    def upload(self, data: str | Path | bytes, *, name: str | None = None, robot: str = "irb120",
               measurement: str | None = None, tool: Sequence[float] | None = None,
               anchor: Sequence[float] | None = None, fix_anchor: bool = False, fix_tool: bool = False,
               fit_offset: bool = True, angle_unit: str | None = None, length_unit: str | None = None,
               filename: str | None = None, tools: dict[str, Sequence[float]] | None = None,
               orientation_weight: float | str | None = None) -> Session:
        """Upload a session file (CSV or JSON, as for ``armcal calibrate``); a path or the bytes.

        ``tool`` (flange frame) and ``anchor`` (base frame) are mm guesses, fitted unless fixed;
        ``tools`` a guess per target name (several targets); ``orientation_weight`` mm per degree
        of a pose session's orientation residual, or ``"auto"``; units default to deg and mm (a
        JSON file's own).
        """
        if isinstance(data, (str, Path)):
            path = Path(data)
            content, filename, name = path.read_bytes(), filename or path.name, name or path.stem
        else:
            content, filename = data, filename or "session.csv"
        fields = {"robot": robot, "name": name or filename, "fix_anchor": str(fix_anchor).lower(),
                  "fix_tool": str(fix_tool).lower(), "fit_offset": str(fit_offset).lower()}
        for key, value in (("measurement", measurement), ("angle_unit", angle_unit), ("length_unit", length_unit)):
            if value:
                fields[key] = value
        if tool is not None:
            fields["tool"] = ",".join(str(float(v)) for v in tool)
        if anchor is not None:
            fields["anchor"] = ",".join(str(float(v)) for v in anchor)
        if tools:
            fields["tools"] = [f"{target}=" + ",".join(str(float(v)) for v in point) for target, point in tools.items()]
        if orientation_weight is not None:
            fields["orientation_weight"] = str(orientation_weight)
        r = self._call("POST", "/sessions", files={"file": (filename, content)}, data=fields)
        return Session.from_json(r.json())

    def submit(self, session_id: int, algorithms: str | Sequence[str] = "lm", *, options: dict | None = None,
               seed: int = 0, test_fraction: float | None = None,
               time_limit_seconds: float | None = None) -> list[Job]:
        """Queue one job per algorithm (``"all"`` for every method); options as for the API.

        ``test_fraction`` (default 0.2 on the server) is for data without a split column only."""
        body: dict[str, Any] = {"session_id": session_id, "seed": seed, "options": options or {}}
        if test_fraction is not None:
            body["test_fraction"] = test_fraction
        if time_limit_seconds is not None:
            body["time_limit_seconds"] = time_limit_seconds
        if isinstance(algorithms, str) and algorithms != "all":
            body["algorithm"] = algorithms
        else:
            body["algorithms"] = algorithms if algorithms == "all" else list(algorithms)
        return [Job.from_json(j) for j in self._call("POST", "/jobs", json=body).json()]

    def cancel(self, job: Job | int) -> Job:
        """Cancel a queued job now, a running one at its next progress report."""
        job_id = job.id if isinstance(job, Job) else int(job)
        return Job.from_json(self._call("POST", f"/jobs/{job_id}/cancel").json())

    def job(self, job_id: int) -> Job:
        return Job.from_json(self._call("GET", f"/jobs/{job_id}").json())

    def wait(self, jobs: Iterable[Job | int], *, progress: Callable[[Job], None] | None = None,
             timeout: float = 3600.0, poll: float = 0.5, raise_on_failure: bool = True) -> list[Job]:
        """Wait until every job is final; ``progress(job)`` on each change of status or progress.

        Raises JobFailed for a failed or cancelled job (unless ``raise_on_failure=False``) and
        TimeoutError after ``timeout`` seconds.
        """
        ids = [j.id if isinstance(j, Job) else int(j) for j in jobs]
        seen: dict[int, tuple] = {}
        current: dict[int, Job] = {}
        deadline = time.monotonic() + timeout
        while True:
            for job_id in ids:
                if job_id in current and current[job_id].done:
                    continue
                job = self.job(job_id)
                current[job_id] = job
                state = (job.status, job.progress, job.message)
                if progress is not None and seen.get(job_id) != state:
                    progress(job)
                seen[job_id] = state
            if all(current[i].done for i in ids):
                break
            if time.monotonic() > deadline:
                waiting = [i for i in ids if not current[i].done]
                raise TimeoutError(f"jobs {waiting} not finished after {timeout} s")
            time.sleep(poll)
        out = [current[i] for i in ids]
        bad = [j for j in out if j.status != "succeeded"]
        if bad and raise_on_failure:
            j = bad[0]
            raise JobFailed(409, f"job {j.id} ({j.algorithm}) {j.status}: {j.error or j.message}", "GET", f"/jobs/{j.id}")
        return out

    def result(self, job: Job | int, points: bool = False) -> Result:
        job_id = job.id if isinstance(job, Job) else int(job)
        d = self._call("GET", f"/jobs/{job_id}/result", params={"points": str(points).lower()}).json()
        return Result(job_id, d["algorithm"], d["metrics"], d["parameters"], d["dropped"], d)

    def compare(self, jobs: Iterable[Job | int]) -> Compare:
        ids = ",".join(str(j.id if isinstance(j, Job) else int(j)) for j in jobs)
        d = self._call("GET", "/compare", params={"job_ids": ids}).json()
        rows = [CompareRow(r["job_id"], r["algorithm"], r["status"], (r.get("test") or {}).get("rmse"),
                           (r.get("train") or {}).get("rmse"), r["best"], bool(r.get("tied"))) for r in d["rows"]]
        return Compare(rows, d.get("best_job_id"), d.get("leader_job_id"), d.get("verdict"),
                       list(d.get("tied_job_ids") or []), d.get("note"), d, d.get("targets"), d.get("orientation"))

    def download_model(self, job: Job | int, path: str | Path | None = None) -> dict:
        """The job's calibrated model file (also written to ``path`` when given)."""
        job_id = job.id if isinstance(job, Job) else int(job)
        r = self._call("GET", f"/jobs/{job_id}/model")
        if path is not None:
            Path(path).write_bytes(r.content)
        return r.json()

    def export(self, job: Job | int, format: str = "urdf", path: str | Path | None = None) -> str:
        """``urdf``, ``dh-csv`` or ``model`` text of the job's model (also written to ``path``)."""
        job_id = job.id if isinstance(job, Job) else int(job)
        text = self._call("GET", f"/jobs/{job_id}/export", params={"format": format}).text
        if path is not None:
            Path(path).write_text(text)
        return text

    def predict(self, job: Job | int, joints_deg) -> list[list[float]]:
        """Calibrated tool points (mm, robot base frame) for joint angles (deg), one row per pose."""
        job_id = job.id if isinstance(job, Job) else int(job)
        return self._call("POST", f"/jobs/{job_id}/predict", json={"joints": _rows(joints_deg)}).json()["points"]

    def compensate(self, job: Job | int, targets, joints_deg=None, *, damping: float = 1.0, start_deg=None,
                   max_change_deg: float = 1.0, nominal_tolerance_mm: float = 3.0) -> Compensation:
        """Joint commands reaching each target (mm, base frame), from nominal solutions (deg) if given,
        else from the nominal inverse kinematics (from ``start_deg``, default the zero pose)."""
        job_id = job.id if isinstance(job, Job) else int(job)
        body: dict[str, Any] = {"targets": _rows(targets), "damping": damping, "max_change_deg": max_change_deg,
                                "nominal_tolerance_mm": nominal_tolerance_mm}
        if joints_deg is not None:
            body["joints"] = _rows(joints_deg)
        if start_deg is not None:
            body["start"] = _rows([start_deg])[0]
        return Compensation.from_json(self._call("POST", f"/jobs/{job_id}/compensate", json=body).json())

    def validate(self, job: Job | int, session: Session | int, *, keep_frame: bool = False,
                 sensor_moved: bool = False) -> Validation:
        """Score the job's model on another session of the same robot; the tracker frame is registered
        on it unless ``keep_frame`` (cable data: the anchor only with ``sensor_moved``)."""
        job_id = job.id if isinstance(job, Job) else int(job)
        session_id = session.id if isinstance(session, Session) else int(session)
        body = {"session_id": session_id, "keep_frame": keep_frame, "sensor_moved": sensor_moved}
        return Validation.from_json(self._call("POST", f"/jobs/{job_id}/validate", json=body).json())

    # --- the robot side --------------------------------------------------------------------

    def campaign_program(self, table: str | Path, format: str, *, robot: str = "irb120", **options) -> str:
        """A campaign table (CSV text or a path: q1..q6 in degrees) as a ``rapid``, ``urscript`` or
        ``krl`` program; ``options``: approach, dwell, speed, tool, wobj, name, angle_unit."""
        text = Path(table).read_text() if isinstance(table, Path) else table
        return self._call("POST", "/programs", json={"csv": text, "format": format, "robot": robot, **options}).text

    def filter_program(self, job: Job | int, program: str | Path | bytes, *, filename: str | None = None,
                       path: str | Path | None = None, **options) -> ProgramFilter:
        """A robot program filtered through the job's model (``POST /jobs/{id}/filter``); the
        filtered file is also written to ``path`` when given. ``options``: format, tcp, frame (as
        'X,Y,Z[,A,B,C]'), threshold_mm, threshold_deg, limit_margin_deg, branch."""
        job_id = job.id if isinstance(job, Job) else int(job)
        if isinstance(program, (str, Path)):
            content, filename = Path(program).read_bytes(), filename or Path(program).name
        else:
            content = program
        d = self._call("POST", f"/jobs/{job_id}/filter", files={"file": (filename or "program.mod", content)},
                       data={k: str(v) for k, v in options.items() if v is not None}).json()
        if path is not None:
            Path(path).write_bytes(d["program"].encode(d["encoding"]))
        return ProgramFilter(d["filename"], d["program"], d["summary"])

    def iso9283_plan(self, robot: str = "irb120", **options) -> dict:
        """The ISO 9283 plan (cube, P1-P5 with joints, ``csv`` the table); ``options`` as the body of
        ``POST /iso9283/plan`` (tcp, cube_size, plane, cycles, orientation, limit_share, floor)."""
        return self._call("POST", "/iso9283/plan", json={"robot": robot, **options}).json()

    def iso9283_report(self, measurements: str | Path, *, after: str | Path | None = None,
                       job: Job | int | None = None, html_path: str | Path | None = None) -> dict:
        """AP and RP per pose of a measured campaign (before, after as predicted by the job's model,
        after as measured); the printable report is written to ``html_path`` when given."""
        files = {"measurements": (Path(measurements).name, Path(measurements).read_bytes())}
        if after is not None:
            files["after"] = (Path(after).name, Path(after).read_bytes())
        data = {} if job is None else {"job_id": str(job.id if isinstance(job, Job) else int(job))}
        out = self._call("POST", "/iso9283/report", files=files, data=data).json()["report"]
        if html_path is not None:
            html = self._call("POST", "/iso9283/report", files=files, data={**data, "format": "html"}).text
            Path(html_path).write_text(html)
        return out


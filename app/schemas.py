"""Request and response bodies (Create / Public / XsPublic, as in full-stack-fastapi-template)."""
from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, Strict

# numbers as numbers: no bool (true -> 1) and no string ("10" -> 10) coercion, the 422 names the field
Integer = Annotated[int, Strict()]
Number = Annotated[float, Strict()]          # an int is a number too


class RobotCreate(BaseModel):
    """A robot model file (see ``calib_core.models.robots``): DH or MDH table, mm/deg by default."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"example": {
        "key": "my_arm", "name": "My arm", "convention": "dh", "units": {"length": "mm", "angle": "deg"},
        "tool": [0, 0, 100], "joints": [{"a": 0, "d": 290, "theta": 0, "alpha": -90, "limits": [-165, 165]}]}})

    key: str = Field(max_length=64)
    name: str | None = Field(default=None, max_length=200)
    convention: Literal["dh", "mdh"]
    units: dict[str, str] | None = None
    tool: list[Number] | None = None
    joints: list[dict[str, Any]]
    alternatives: dict[str, str] | None = Field(default=None, description=(
        "other shipped files of the same arm by convention, e.g. {\"mdh\": \"irb120_mdh\"} (em's @mdh members)"))


class RobotPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    key: str
    name: str
    builtin: bool
    spec: dict[str, Any]
    created_at: datetime


class RobotsPublic(BaseModel):
    data: list[RobotPublic]
    count: int


class SessionPublic(BaseModel):
    """A measurement session; lengths mm. ``targets``: the names of the targets whose ``x, y, z``
    sit side by side in a sample's ``values`` (null: one target); ``tools``: tool point guesses
    per target; ``orientation_weight``: a pose session's mm per degree, or 'auto'."""

    model_config = ConfigDict(from_attributes=True)

    id: int
    name: str
    robot_id: int
    robot_key: str
    measurement: str
    n_samples: int
    n_joints: int
    has_split: bool
    filename: str | None
    anchor: list[float] | None
    tool: list[float] | None
    fix_anchor: bool
    fix_tool: bool
    fit_offset: bool
    targets: list[str] | None = None
    tools: dict[str, list[float]] | None = None
    orientation_weight: float | Literal["auto"] = "auto"
    created_at: datetime


class SessionsPublic(BaseModel):
    data: list[SessionPublic]
    count: int


class SamplePublic(BaseModel):
    """One pose: joint angles in degrees, the measurement in mm: ``L``, ``x, y, z`` per target
    (the session's ``targets``), or a pose's ``x, y, z`` and its rotation matrix row-major."""

    index: int
    q: list[float]
    values: list[float]
    split: str | None


class SamplesPublic(BaseModel):
    data: list[SamplePublic]
    count: int


class JobCreate(BaseModel):
    """One job per algorithm; ``options`` are the method's options, or with several algorithms a
    dict keyed by algorithm (``{"lm": {"max_iter": 50}}``); each is checked against the method's
    declared constraints (``GET /algorithms``); a hybrid's stage options are ``stage__option``.
    ``test_fraction`` (default 0.2) is refused for a session whose file has a split column.
    ``time_limit_seconds`` may lower the service's per-job limit. ``drop_near_degenerate``: a
    reading noise in mm or ``"auto"`` (default, also null) also drops near-degenerate parameters
    (each reported with its reason in the result's ``identifiability.dropped``); ``"off"`` only
    exact ones. ``checks``: plausibility limits ``{"max_change_mm", "max_change_deg",
    "max_guess_change_mm"}`` (defaults 5, 1, 25); a result beyond them has ``status``
    "succeeded with warnings" and its ``warnings``."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"example": {
        "session_id": 1, "algorithm": "lm", "options": {}, "seed": 0}})

    session_id: Integer = Field(ge=1, le=2**62)
    algorithm: str | None = Field(default=None, max_length=64)
    algorithms: list[str] | Literal["all"] | None = Field(default=None, max_length=64)
    options: dict[str, Any] = Field(default_factory=dict)
    seed: Integer = Field(default=0, ge=0, le=2**32 - 1)
    test_fraction: Number | None = Field(default=None, ge=0.0, le=0.9)
    time_limit_seconds: Number | None = Field(default=None, gt=0.0, le=7 * 24 * 3600.0)
    # checked by calib_core.runspec.parse_noise (a bool is not a noise): the 422 names the field
    drop_near_degenerate: Any = Field(default=None, json_schema_extra={"anyOf": [
        {"type": "number", "exclusiveMinimum": 0, "maximum": 1000}, {"const": "auto"}, {"const": "off"},
        {"type": "null"}]})
    # checked by calib_core.runspec.Checks.parse: the 422 names the field
    checks: dict[str, Any] | None = Field(default=None)


class JobPublic(BaseModel):
    """A job; ``progress`` is 0-100."""

    model_config = ConfigDict(from_attributes=True)

    id: int
    session_id: int
    algorithm: str
    status: Literal["queued", "running", "succeeded", "failed", "cancelled"]
    progress: float
    message: str
    error: str | None
    options: dict[str, Any]
    spec: dict[str, Any] | None = None
    seed: int
    test_fraction: float
    time_limit_seconds: float | None = None
    attempts: int
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None


class JobsPublic(BaseModel):
    data: list[JobPublic]
    count: int


class SplitMetrics(BaseModel):
    """Paper Eq. 21, mm: ``std`` is the paper's "Std" (mean absolute error)."""

    rmse: float | None
    std: float | None
    max: float | None


class CompareRow(BaseModel):
    job_id: int
    session_id: int
    session_name: str | None = None
    algorithm: str
    status: str
    train: SplitMetrics | None
    test: SplitMetrics | None
    fit_seconds: float | None
    best: bool
    test_rmse_low: float | None = None
    test_rmse_high: float | None = None
    tied: bool = False
    diff_to_leader: dict | None = None


class Verdict(BaseModel):
    """The ranking of the compared jobs on one target's test errors (or their orientation
    errors): ``test_rmse`` per job id (mm, or deg for the orientation), the leader, 'best' or
    'tied', and the jobs within noise of the leader (the leader first)."""

    test_rmse: dict[int, float]
    leader_job_id: int | None
    verdict: str | None
    tied_job_ids: list[int] = []


class ComparePublic(BaseModel):
    """Table II: one row per job, with 95 % bootstrap intervals of the test RMSE.

    The lowest test RMSE leads; it is ``best`` (``verdict='best'``, ``best_job_id``)
    only when the interval of runner-up minus leader lies above zero, otherwise
    ``verdict='tied'`` and the rows within noise of the leader have ``tied``
    (``tied_job_ids``: the leader and those rows, in row order).
    ``paired``: the runs share their test points and were compared point by point.
    Nothing is ranked unless every row is on one session (``same_session``) and holds out
    the same test points: errors on different data are not comparable, and ``note`` says so.
    The top-level verdict is on the pooled errors (several targets: the RMS over a pose's
    targets); ``targets`` ranks the same jobs on each target's errors and ``orientation`` on
    the flange orientation errors (deg), when the session has them.
    """

    rows: list[CompareRow]
    best_job_id: int | None
    leader_job_id: int | None = None
    verdict: str | None = None
    tied_job_ids: list[int] = []
    paired: bool = False
    same_session: bool = True
    session_ids: list[int] = []
    note: str | None = None
    targets: dict[str, Verdict] | None = None
    orientation: Verdict | None = None


class Health(BaseModel):
    """``status`` ok or error; ``database`` (lock probe and the last integrity check), ``storage``
    (free space) and ``workers`` (the supervised worker under ``armcal serve``, else the workers
    whose heartbeat is fresh) each ``ok ...`` or what is wrong."""

    status: str
    database: str
    storage: str = "ok"
    workers: str = "unknown"
    queue: str
    version: str

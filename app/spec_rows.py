"""The run specification and the rows that store it: one function each way.

A session row carries the :class:`~calib_core.runspec.Setup` its runs use (the JSON column
``setup``, one key per field of ``Setup``: a new field needs no column; lengths mm); a job row the whole
:class:`~calib_core.runspec.RunSpec` (``spec``) and, for lists and comparisons, the columns
``algorithm``, ``options``, ``seed`` and ``test_fraction`` that mirror it.
"""
from __future__ import annotations

from dataclasses import fields

from calib_core.jsonable import jsonable
from calib_core.runspec import Method, RunSpec, Setup, Split

from .models import CalibrationJob, MeasurementSession


def setup_row(setup: Setup) -> dict:
    """The session row's ``setup``: every field of ``setup`` by name (points as lists of floats,
    ``tools`` as ``{name: [x, y, z]}``)."""
    return {f.name: _stored(getattr(setup, f.name)) for f in fields(setup)}


def _stored(value):
    """A Setup field's JSON value: a point as floats, named points ``((name, point), ...)`` as a dict."""
    if isinstance(value, tuple) and value and isinstance(value[0], tuple):
        return {name: [float(v) for v in point] for name, point in value}
    return [float(v) for v in value] if isinstance(value, tuple) else value


def session_setup(session: MeasurementSession) -> Setup:
    """The session's stored setup, parsed by Setup's fields (:meth:`Setup.parse`; a field the row
    lacks, stored before the field existed, takes its default)."""
    return Setup.parse(session.setup)


def job_columns(spec: RunSpec, has_split: bool) -> dict:
    """The job row's ``spec`` and its mirror columns (``test_fraction``: the share the split
    actually uses, 0.2 by default; for a file with a split column the default, unused)."""
    return {"algorithm": spec.method.key, "options": jsonable(spec.method.options), "spec": jsonable(spec.to_dict()),
            "seed": spec.split.seed, "test_fraction": spec.split.fraction_for(has_split)}


def job_spec(job: CalibrationJob) -> RunSpec:
    """The run specification a job row runs (SpecError for a stored one this version refuses).

    A row from before specifications were stored (null ``spec``) runs its session's setup, its
    seed and test fraction (none for a session with a split column, which fixes the test rows)
    and its method.
    """
    if job.spec is not None:
        return RunSpec.parse(job.spec)
    ms = job.session
    return RunSpec(session_setup(ms), Split(seed=job.seed, test_fraction=None if ms.has_split else job.test_fraction),
                   Method(job.algorithm, dict(job.options)))

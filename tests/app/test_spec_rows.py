"""The rows <-> run specification conversions (app/spec_rows.py): each way, one function."""
from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy.orm import Session

from app.core import migrate
from app.core.db import make_engine
from app.models import CalibrationJob, MeasurementSession
from app.spec_rows import job_columns, job_spec, session_setup, setup_row
from calib_core.runspec import Identify, Method, RunSpec, Setup, Split


def test_a_setup_comes_back_from_its_session_row():
    setup = Setup(anchor=(1.0, -2.5, 3.0), fix_anchor=True, tool=None, fix_tool=True, fit_offset=False)
    columns = setup_row(setup)
    assert columns["anchor"] == [1.0, -2.5, 3.0] and columns["tool"] is None
    assert session_setup(MeasurementSession(setup=columns)) == setup


def test_a_spec_comes_back_from_its_job_row():
    spec = RunSpec(Setup(tool=(0.0, 0.0, 118.0)), Split(seed=7, test_fraction=0.3), Method("lm", {"max_iter": 5}),
                   Identify("off"))
    columns = job_columns(spec, has_split=False)
    assert (columns["algorithm"], columns["seed"], columns["test_fraction"]) == ("lm", 7, 0.3)
    assert job_spec(CalibrationJob(**columns)) == spec


def test_a_row_without_a_spec_runs_its_columns_and_its_sessions_setup():
    ms = MeasurementSession(has_split=True, setup=setup_row(Setup(anchor=(1.0, 2.0, 3.0))))
    job = CalibrationJob(algorithm="ekf", options={"n_passes": 2}, spec=None, seed=4, test_fraction=0.2, session=ms)
    assert job_spec(job) == RunSpec(Setup(anchor=(1.0, 2.0, 3.0)), Split(seed=4), Method("ekf", {"n_passes": 2}))
    ms.has_split = False
    assert job_spec(job).split == Split(seed=4, test_fraction=0.2)


def test_a_new_setup_field_is_stored_and_read_with_no_column_and_no_migration(tmp_path, monkeypatch):
    """A field added to Setup (here in a subclass standing for the next version's Setup) goes
    through a session row of today's schema and back; a row stored before it takes its default."""
    @dataclass(frozen=True)
    class NextSetup(Setup):
        fit_sensor_scale: bool = False

    monkeypatch.setattr("app.spec_rows.Setup", NextSetup)
    url = f"sqlite:///{tmp_path / 'next.db'}"
    migrate.upgrade("head", url=url)
    engine = make_engine(url)
    with Session(engine) as db:
        db.execute(MeasurementSession.__table__.metadata.tables["robot"].insert(),
                   [{"id": 1, "key": "r", "name": "r", "builtin": False, "spec": {}}])
        new = NextSetup(anchor=(1.0, 2.0, 3.0), fit_sensor_scale=True)
        db.add_all([MeasurementSession(id=1, name="new", robot_id=1, measurement="cable", n_samples=0, n_joints=6,
                                       setup=setup_row(new)),
                    MeasurementSession(id=2, name="old", robot_id=1, measurement="cable", n_samples=0, n_joints=6,
                                       setup=setup_row(Setup(fix_tool=True)))])
        db.commit()
    with Session(engine) as db:
        assert session_setup(db.get(MeasurementSession, 1)) == new
        assert session_setup(db.get(MeasurementSession, 2)) == NextSetup(fix_tool=True, fit_sensor_scale=False)
    engine.dispose()

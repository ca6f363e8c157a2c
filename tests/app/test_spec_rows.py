"""The rows <-> run specification conversions (app/spec_rows.py): each way, one function."""
from app.models import CalibrationJob, MeasurementSession
from app.spec_rows import job_columns, job_spec, session_setup, setup_columns
from calib_core.runspec import Identify, Method, RunSpec, Setup, Split


def test_a_setup_comes_back_from_its_session_row():
    setup = Setup(anchor=(1.0, -2.5, 3.0), fix_anchor=True, tool=None, fix_tool=True, fit_offset=False)
    columns = setup_columns(setup)
    assert columns["anchor"] == [1.0, -2.5, 3.0] and columns["tool"] is None
    assert session_setup(MeasurementSession(**columns)) == setup


def test_a_spec_comes_back_from_its_job_row():
    spec = RunSpec(Setup(tool=(0.0, 0.0, 118.0)), Split(seed=7, test_fraction=0.3), Method("lm", {"max_iter": 5}),
                   Identify("off"))
    columns = job_columns(spec, has_split=False)
    assert (columns["algorithm"], columns["seed"], columns["test_fraction"]) == ("lm", 7, 0.3)
    assert job_spec(CalibrationJob(**columns)) == spec


def test_a_row_without_a_spec_runs_its_columns_and_its_sessions_setup():
    ms = MeasurementSession(has_split=True, **setup_columns(Setup(anchor=(1.0, 2.0, 3.0))))
    job = CalibrationJob(algorithm="ekf", options={"n_passes": 2}, spec=None, seed=4, test_fraction=0.2, session=ms)
    assert job_spec(job) == RunSpec(Setup(anchor=(1.0, 2.0, 3.0)), Split(seed=4), Method("ekf", {"n_passes": 2}))
    ms.has_split = False
    assert job_spec(job).split == Split(seed=4, test_fraction=0.2)

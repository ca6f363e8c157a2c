"""Alembic owns the schema: upgrade, downgrade, and the models match the migrations."""
import subprocess
import sys
from datetime import datetime

from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import MetaData, create_engine, inspect
from sqlalchemy.orm import Session

from app.core import migrate
from app.core.db import make_engine
from app.core.migrate import DowngradeRefused
from app.models import Base, MeasurementSession
from app.spec_rows import session_setup, setup_row
from calib_core.runspec import Setup

from .conftest import REPO

TABLES = {"robot", "measurement_session", "sample", "calibration_job", "job_event", "calibration_result",
          "calibrated_model", "validation", "plan_job", "worker"}
NEW_AFTER_0003 = {"calibrated_model", "validation", "plan_job", "worker"}   # empty on an upgraded database


def _tables(url):
    engine = create_engine(url)
    try:
        return set(inspect(engine).get_table_names()) - {"alembic_version"}
    finally:
        engine.dispose()


def test_upgrade_downgrade_upgrade(tmp_path):
    url = f"sqlite:///{tmp_path / 'm.db'}"
    migrate.upgrade("head", url=url)
    assert _tables(url) == TABLES
    engine = create_engine(url)
    with engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn, opts={"compare_type": True}), Base.metadata)
    engine.dispose()
    assert diff == []
    migrate.downgrade("base", url=url)
    assert _tables(url) == set()
    migrate.upgrade("head", url=url)
    assert _tables(url) == TABLES


def test_named_constraints(tmp_path):
    url = f"sqlite:///{tmp_path / 'n.db'}"
    migrate.upgrade("head", url=url)
    engine = create_engine(url)
    fks = inspect(engine).get_foreign_keys("sample")
    engine.dispose()
    assert fks[0]["name"] == "fk_sample_session_id_measurement_session"


def test_cli_db_upgrade_and_downgrade(tmp_path):
    def cli(*args):
        return subprocess.run([sys.executable, "-m", "app.cli", "db", *args, "--data-dir", str(tmp_path)],
                              cwd=REPO, capture_output=True, text=True, timeout=60)

    assert cli("upgrade").returncode == 0
    url = f"sqlite:///{tmp_path / 'armcal.db'}"
    assert _tables(url) == TABLES
    assert cli("downgrade", "base").returncode == 0
    assert _tables(url) == set()


def _rows(url) -> dict[str, int]:
    engine = create_engine(url)
    try:
        with engine.connect() as conn:
            present = set(inspect(conn).get_table_names())
            return {t: conn.exec_driver_sql(f"SELECT count(*) FROM {t}").scalar() for t in sorted(TABLES)
                    if t in present and t not in NEW_AFTER_0003}
    finally:
        engine.dispose()


NOW = datetime(2026, 1, 1)


def _tables_with_a_robot(engine) -> MetaData:
    """The tables as the database's revision has them (reflected, not today's models), robot 1 in."""
    tables = MetaData()
    tables.reflect(engine)
    with engine.begin() as conn:
        conn.execute(tables.tables["robot"].insert(), [{"id": 1, "key": "r", "name": "r", "builtin": False,
                                                        "spec": {}, "created_at": NOW}])
    return tables


def test_0002_keeps_every_row_and_ids_are_not_reused(tmp_path):
    """Upgrading a filled 0001 database recreates three tables without losing (or cascading away)
    a row; afterwards a deleted last session's id is not handed out again."""
    url = f"sqlite:///{tmp_path / 'ids.db'}"
    migrate.upgrade("0001", url=url)
    engine = make_engine(url)   # the service's engine: foreign keys on
    tables = _tables_with_a_robot(engine)
    with engine.begin() as conn:
        for i in range(1, 4):
            conn.execute(tables.tables["measurement_session"].insert(), [{
                "id": i, "name": f"s{i}", "robot_id": 1, "measurement": "cable", "n_samples": 2, "n_joints": 6,
                "has_split": False, "fix_anchor": False, "fix_tool": False, "fit_offset": True, "created_at": NOW}])
            conn.execute(tables.tables["sample"].insert(), [{"session_id": i, "index": k, "joints": [0.0] * 6,
                                                             "values": [1.0]} for k in range(2)])
            conn.execute(tables.tables["calibration_job"].insert(), [{
                "id": i, "session_id": i, "algorithm": "lm", "options": {}, "seed": 0, "test_fraction": 0.2,
                "status": "queued", "progress": 0.0, "message": "", "attempts": 0, "cancel_requested": False,
                "created_at": NOW}])
            conn.execute(tables.tables["job_event"].insert(), [{"job_id": i, "kind": "state", "status": "queued",
                                                                "progress": 0.0, "message": "", "created_at": NOW}])
    engine.dispose()
    before = _rows(url)
    assert before["sample"] == 6 and before["job_event"] == 3
    migrate.upgrade("head", url=url)
    assert _rows(url) == before
    engine = make_engine(url)
    with Session(engine) as db:
        last = db.get(MeasurementSession, 3)
        db.delete(last)
        db.commit()
        new = MeasurementSession(name="new", robot_id=1, measurement="cable", n_samples=0, n_joints=6)
        db.add(new)
        db.commit()
        assert new.id == 4
    engine.dispose()
    migrate.downgrade("0001", url=url)
    assert _rows(url)["sample"] == 4


def _cli_db(data_dir, *args):
    return subprocess.run([sys.executable, "-m", "app.cli", "db", *args, "--data-dir", str(data_dir)],
                          cwd=REPO, capture_output=True, text=True, timeout=120)


def test_a_round_trip_with_data_keeps_the_sessions_and_jobs_working(tmp_path, paper_csv, setup_fields):
    """Downgrades that would delete data refuse and say what; with --force and an upgrade, the older
    session (its n_test was dropped) takes new jobs and its old results stay readable (issue 20)."""
    import sqlite3

    from .conftest import Service

    data = tmp_path / "data"
    svc = Service(data)
    try:
        svc.start_worker(workers=1)
        ms = svc.upload(paper_csv.read_bytes(), name="old", **setup_fields).json()
        assert ms["has_split"]
        (job,) = svc.client.post("/jobs", json={"session_id": ms["id"], "algorithm": "lm"}).json()
        assert svc.wait_job(job["id"])["status"] == "succeeded"
        assert svc.client.post(f"/jobs/{job['id']}/validate", json={"session_id": ms["id"]}).status_code == 201
    finally:
        svc.stop()

    assert _cli_db(data, "downgrade").returncode == 0          # 0007 -> 0006: no session names its targets
    assert _cli_db(data, "downgrade").returncode == 0          # 0006 -> 0005: the setup back in its columns
    assert _cli_db(data, "downgrade").returncode == 0          # 0005 -> 0004: no plan job to lose
    refused = _cli_db(data, "downgrade")
    assert refused.returncode == 2, refused.stderr
    assert ("downgrade to -1 would delete: 1 model file(s) of succeeded jobs (table calibrated_model) (downgrade "
            "of 0004); 1 validation(s) (table validation) (downgrade of 0004)") in refused.stderr
    further = _cli_db(data, "downgrade", "0002")
    assert further.returncode == 2 and "1 jobs' run specifications (calibration_job.spec)" in further.stderr
    assert "1 sessions' parameter counts" in further.stderr
    con = sqlite3.connect(data / "armcal.db")
    assert con.execute("SELECT version_num FROM alembic_version").fetchone() == ("0004",)   # nothing changed
    con.close()
    assert _cli_db(data, "downgrade", "0002", "--force").returncode == 0
    assert _cli_db(data, "upgrade").returncode == 0
    con = sqlite3.connect(data / "armcal.db")
    n_test = sum(line.endswith(",test") for line in paper_csv.read_text().splitlines())
    assert con.execute("SELECT n_test, n_parameters FROM measurement_session").fetchone() == (n_test, None)
    assert con.execute("SELECT spec FROM calibration_job").fetchone() == (None,)
    con.close()

    again = Service(data)
    try:
        again.start_worker(workers=1)
        assert again.client.get(f"/jobs/{job['id']}/result").status_code == 200
        assert again.client.get(f"/jobs/{job['id']}/model").status_code == 404      # --force said it goes
        (new,) = again.client.post("/jobs", json={"session_id": ms["id"], "algorithm": "lm"}).json()
        assert again.wait_job(new["id"])["status"] == "succeeded"
        con = sqlite3.connect(data / "armcal.db")           # a split session whose test count is unknown
        con.execute("UPDATE measurement_session SET n_test = NULL")
        con.commit()
        con.close()
        rerun = again.client.post("/jobs", json={"session_id": ms["id"], "algorithm": "ekf", "seed": 1})
        assert rerun.status_code == 201, rerun.text          # was a 500: n_samples - None
        result = again.client.get(f"/jobs/{new['id']}/result").json()
        assert result["n_test"] == n_test
    finally:
        again.stop()


SETUPS = [{"anchor": [1.5, -2.0, 3.25], "fix_anchor": True, "tool": None, "fix_tool": False, "fit_offset": True},
          {"anchor": None, "fix_anchor": False, "tool": [0.0, 0.0, 118.0], "fix_tool": True, "fit_offset": False},
          {"anchor": None, "fix_anchor": False, "tool": None, "fix_tool": False, "fit_offset": True}]


def _session_setups(url) -> dict[int, dict]:
    """Each session's setup as the tables at the current revision hold it."""
    tables = MetaData()
    engine = create_engine(url)
    try:
        tables.reflect(engine)
        with engine.connect() as conn:
            rows = conn.execute(tables.tables["measurement_session"].select()).mappings().all()
    finally:
        engine.dispose()
    return {r["id"]: r["setup"] if "setup" in r else {k: r[k] for k in SETUPS[0]} for r in rows}


def _refusal(url, revision) -> str | None:
    """Why a downgrade to ``revision`` was refused, or None when it ran."""
    try:
        migrate.downgrade(revision, url=url)
    except DowngradeRefused as exc:
        return str(exc)
    return None


def check_setup_round_trip(url):
    """0006 copies every session's five setup columns into ``setup`` and back (sessions written at
    0005), a row written at head with an empty setup comes back with the defaults, and a setup
    field the columns cannot keep makes the downgrade refuse (with --force it is the only loss)."""
    migrate.upgrade("0005", url=url)
    engine = make_engine(url)
    tables = _tables_with_a_robot(engine)
    with engine.begin() as conn:
        conn.execute(tables.tables["measurement_session"].insert(), [{
            "id": i, "name": f"s{i}", "robot_id": 1, "measurement": "cable", "n_samples": 0, "n_joints": 6,
            "has_split": False, "created_at": NOW, **setup} for i, setup in enumerate(SETUPS, 1)])
    engine.dispose()
    written = _session_setups(url)
    assert written == dict(enumerate(SETUPS, 1))

    migrate.upgrade("0006", url=url)
    assert _session_setups(url) == written
    assert session_setup(MeasurementSession(setup=_session_setups(url)[1])) == \
        Setup(anchor=(1.5, -2.0, 3.25), fix_anchor=True)
    engine = make_engine(url)      # the tables of 0006 (today's models have later columns)
    tables = MetaData()
    tables.reflect(engine)
    with engine.begin() as conn:
        conn.execute(tables.tables["measurement_session"].insert(), [{
            "id": 4, "name": "new", "robot_id": 1, "measurement": "cable", "n_samples": 0, "n_joints": 6,
            "has_split": False, "created_at": NOW}])
    engine.dispose()
    assert migrate.data_lost("0005", url=url) == []
    migrate.downgrade("0005", url=url)
    assert _session_setups(url) == {**written, 4: SETUPS[2]}      # {} -> the defaults
    migrate.upgrade("0006", url=url)
    assert _session_setups(url) == {**written, 4: SETUPS[2]}

    engine = make_engine(url)
    with engine.begin() as conn:
        conn.execute(MeasurementSession.__table__.update().where(MeasurementSession.id == 2)
                     .values(setup={**SETUPS[1], "a_later_field": 1.0}))
    engine.dispose()
    refused = _refusal(url, "0005")
    assert refused is not None and "1 sessions' setup fields besides" in refused
    assert _session_setups(url)[2] == {**SETUPS[1], "a_later_field": 1.0}    # nothing changed
    migrate.downgrade("0005", url=url, force=True)
    assert _session_setups(url) == {**written, 4: SETUPS[2]}


def test_0006_keeps_every_sessions_setup_both_ways(tmp_path):
    check_setup_round_trip(f"sqlite:///{tmp_path / 'setup.db'}")


def _session_targets(url) -> dict[int, list | None] | None:
    """Each session's target names at the current revision; None when the column is absent."""
    engine = create_engine(url)
    try:
        if "targets" not in {c["name"] for c in inspect(engine).get_columns("measurement_session")}:
            return None
        tables = MetaData()
        tables.reflect(engine)
        with engine.connect() as conn:
            rows = conn.execute(tables.tables["measurement_session"].select()).mappings().all()
    finally:
        engine.dispose()
    return {r["id"]: r["targets"] for r in rows}


def check_targets_round_trip(url):
    """0007 adds ``targets`` (null for the sessions written at 0006); a session naming its targets
    makes the downgrade refuse, saying so; with --force the column goes and an upgrade brings it
    back empty."""
    migrate.upgrade("0006", url=url)
    engine = make_engine(url)
    tables = _tables_with_a_robot(engine)
    with engine.begin() as conn:
        conn.execute(tables.tables["measurement_session"].insert(), [{
            "id": 1, "name": "old", "robot_id": 1, "measurement": "position", "n_samples": 0, "n_joints": 6,
            "has_split": False, "created_at": NOW, "setup": {}}])
    engine.dispose()
    assert _session_targets(url) is None
    migrate.upgrade("0007", url=url)
    assert _session_targets(url) == {1: None}
    assert migrate.data_lost("0006", url=url) == []
    engine = make_engine(url)
    with Session(engine) as db:
        db.add(MeasurementSession(id=2, name="three", robot_id=1, measurement="position", n_samples=0, n_joints=6,
                                  targets=["SMR1", "SMR2", "SMR3"]))
        db.commit()
    engine.dispose()
    assert _session_targets(url) == {1: None, 2: ["SMR1", "SMR2", "SMR3"]}
    refused = _refusal(url, "0006")
    assert refused is not None and "1 sessions' target names (measurement_session.targets)" in refused
    assert _session_targets(url) == {1: None, 2: ["SMR1", "SMR2", "SMR3"]}          # nothing changed
    migrate.downgrade("0006", url=url, force=True)
    assert _session_targets(url) is None
    migrate.upgrade("head", url=url)
    assert _session_targets(url) == {1: None, 2: None}


def test_0007_adds_the_sessions_targets_and_its_downgrade_says_what_goes(tmp_path):
    check_targets_round_trip(f"sqlite:///{tmp_path / 'targets.db'}")


def test_0006_downgrade_loses_nothing_for_a_later_setup_field_at_its_default(tmp_path):
    """A session written at head stores every Setup field (tools, orientation_weight); at their
    defaults the 0006 downgrade keeps all there is, set they are reported."""
    url = f"sqlite:///{tmp_path / 'later.db'}"
    migrate.upgrade("head", url=url)
    engine = make_engine(url)
    _tables_with_a_robot(engine)
    with Session(engine) as db:
        db.add_all([MeasurementSession(id=i, name=f"s{i}", robot_id=1, measurement="position", n_samples=0,
                                       n_joints=6, setup=setup_row(setup))
                    for i, setup in enumerate([Setup(tool=(0.0, 0.0, 118.0)),
                                               Setup(tools=(("SMR1", (0.0, 0.0, 124.0)),)),
                                               Setup(orientation_weight=2.0)], 1)])
        db.commit()
    engine.dispose()
    lost = migrate.data_lost("0005", url=url)
    assert lost == ["2 sessions' setup fields besides anchor, fix_anchor, tool, fix_tool, fit_offset "
                    "(measurement_session.setup) (downgrade of 0006)"], lost

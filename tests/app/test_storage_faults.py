"""Storage you can trust (issue 20): a WAL deleted under the running server never yields a 201
that is later lost; a damaged database file shows in /health and refuses writes; every 500 is
JSON with a request id that the log names too."""
import os
import sqlite3
import time

import httpx

from .conftest import API, Service, wait_until


def _sessions_after_restart(data_dir) -> set[int]:
    con = sqlite3.connect(data_dir / "armcal.db")
    try:
        assert con.execute("PRAGMA quick_check").fetchall() == [("ok",)]
        return {row[0] for row in con.execute("SELECT id FROM measurement_session")}
    finally:
        con.close()


def test_a_deleted_wal_never_yields_a_201_that_is_later_lost(tmp_path, paper_csv, setup_fields):
    data = tmp_path / "data"
    svc = Service(data, db_busy_seconds=2)
    acknowledged, answers, health = [], [], []
    try:
        svc.start_worker(workers=2)
        for i in range(3):
            r = svc.upload(paper_csv.read_bytes(), name=f"before {i}", **setup_fields)
            assert r.status_code == 201, r.text
            acknowledged.append(r.json()["id"])
        (job,) = svc.client.post("/jobs", json={"session_id": acknowledged[0], "algorithm": "lm"}).json()
        assert svc.wait_job(job["id"])["status"] == "succeeded"
        os.unlink(data / "armcal.db-wal")                        # under the running API and workers
        for i in range(12):
            r = svc.upload(paper_csv.read_bytes(), name=f"after {i}", **setup_fields)
            answers.append((r.status_code, r.json().get("detail", "")[:120]))
            if r.status_code == 201:
                acknowledged.append(r.json()["id"])
            else:
                assert r.status_code == 503 and r.json()["detail"].startswith("database: "), r.text
            h = httpx.get(svc.url + API + "/health", timeout=10)
            health.append((h.status_code, h.json()["database"][:100]))
            time.sleep(0.3)
        (after,) = svc.client.post("/jobs", json={"session_id": acknowledged[-1], "algorithm": "lm"}).json()
        done = svc.wait_job(after["id"], timeout=120)
        assert done["status"] == "succeeded", done
    finally:
        svc.stop()
    print("uploads after the WAL was deleted:", answers, "\n/health meanwhile:", sorted(set(health)))
    assert sum(code == 201 for code, _ in answers) >= 6, "writes resume once the check passes"
    stored = _sessions_after_restart(data)
    assert set(acknowledged) <= stored, f"acknowledged but lost: {sorted(set(acknowledged) - stored)}"
    again = Service(data)
    try:
        assert {s["id"] for s in again.client.get("/sessions", params={"limit": 1000}).json()["data"]} == stored
        assert again.client.get(f"/jobs/{after['id']}/result").status_code == 200
    finally:
        again.stop()


def _damage(db_path, fraction: float = 0.5) -> None:
    """Overwrite the second half of the database file's pages (not its header page) with garbage."""
    con = sqlite3.connect(db_path, timeout=30)
    page = con.execute("PRAGMA page_size").fetchone()[0]
    assert con.execute("PRAGMA wal_checkpoint(TRUNCATE)").fetchone()[0] == 0
    con.close()
    size = os.path.getsize(db_path)
    start = max(page, int(size * (1 - fraction)) // page * page)
    with open(db_path, "r+b") as f:
        f.seek(start)
        f.write(os.urandom(size - start))


def test_a_damaged_database_shows_in_health_and_refuses_writes(tmp_path, paper_csv, setup_fields):
    svc = Service(tmp_path / "damaged", integrity_check_seconds=1)
    try:
        for i in range(4):
            assert svc.upload(paper_csv.read_bytes(), name=f"s{i}", **setup_fields).status_code == 201
        assert httpx.get(svc.url + API + "/health").json()["database"] == "ok"
        _damage(svc.data_dir / "armcal.db")
        took = wait_until(lambda: "integrity check: corrupt: quick_check found" in
                          httpx.get(svc.url + API + "/health").json()["database"], 10)
        health = httpx.get(svc.url + API + "/health")
        assert health.status_code == 503 and health.json()["status"] == "error", health.text
        health = health.json()
        print(f"/health reported the damage {took:.2f} s after it: {health['database'][:160]}")
        for path in ("/sessions", "/sessions/1/samples", "/sessions/4/summary", "/sessions/stats"):
            r = svc.client.get(path)
            assert r.headers["content-type"] == "application/json", (path, r.status_code, r.text[:200])
            assert r.status_code in (200, 503), (path, r.status_code, r.text[:200])
        r = svc.upload(paper_csv.read_bytes(), name="into a damaged file", **setup_fields)
        assert r.status_code == 503 and r.json()["detail"].startswith("database: writes are refused since "), r.text
    finally:
        svc.stop()


def test_every_500_is_json_with_a_request_id_in_the_log(tmp_path, paper_csv, setup_fields):
    svc = Service(tmp_path / "bug")
    try:
        ms = svc.upload(paper_csv.read_bytes(), name="s", **setup_fields).json()
        (job,) = svc.client.post("/jobs", json={"session_id": ms["id"], "algorithm": "lm"}).json()
        con = sqlite3.connect(svc.data_dir / "armcal.db", timeout=30)
        con.execute("UPDATE calibration_job SET options = 'not JSON' WHERE id = ?", (job["id"],))  # a row it cannot read
        con.commit()
        con.close()
        r = svc.client.get(f"/jobs/{job['id']}")
        assert r.status_code == 500 and r.headers["content-type"] == "application/json"
        request_id = r.headers["x-request-id"]
        assert r.json() == {"detail": f"server: internal error (request {request_id}); the server log has the details"}
        wait_until(lambda: f"request {request_id}: GET /api/v1/jobs/{job['id']} failed" in svc.logs[0].read_text(), 5)
        assert "JSONDecodeError" in svc.logs[0].read_text()
    finally:
        svc.stop()

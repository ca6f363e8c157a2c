"""The job page while em runs: a bar that moves in many steps (every member of every fold), the
elapsed time that keeps going and an ETA from elapsed time and fraction."""
from __future__ import annotations

import time

import pytest


def test_job_page_shows_moving_progress_and_eta(page, web, paper_csv, setup_fields):
    session = web.upload(paper_csv.read_bytes(), name="progress", **setup_fields).json()
    (job,) = web.client.post("/jobs", json={"session_id": session["id"], "algorithm": "em"}).json()
    page.goto(f"/jobs/{job['id']}")
    page.page.wait_for_selector("#progress-eta[data-remaining]:not([data-remaining=''])", state="attached",
                                timeout=120_000)
    values, samples = set(), []
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline:
        state = page.page.evaluate("""() => { const b = document.getElementById('progress'), e = document.getElementById('progress-eta');
            return b && e ? [Number(b.value), {...e.dataset}] : null; }""")
        if state is None:
            break                                          # the run ended: the card made way for the result
        values.add(state[0])
        if state[1].get("remaining"):
            samples.append((time.monotonic(), {k: float(v) for k, v in state[1].items()}))
        time.sleep(0.2)
    page.page.wait_for_selector("#app[data-status='succeeded']", state="attached", timeout=60_000)
    # em's bar used to move in four steps (0, 25, 50, 75 %); now each member of each fold moves it
    assert len(values) >= 10, sorted(values)
    assert samples, "no ETA shown"
    for _, s in samples:                                    # time left = elapsed * (1 - f) / f
        assert s["remaining"] == pytest.approx(s["elapsed"] * (1 - s["fraction"]) / s["fraction"], abs=0.01, rel=1e-3)
    # the elapsed time keeps going between reports (redrawn every second)
    (t0, first), (t1, last) = samples[0], samples[-1]
    if t1 - t0 >= 2:
        assert last["elapsed"] - first["elapsed"] >= 0.5 * (t1 - t0), (first, last)

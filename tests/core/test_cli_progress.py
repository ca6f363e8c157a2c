"""The command line's progress bar: on a terminal only, never mixed into --json output."""
import io
import os
import pty
import re
import select
import subprocess
import sys
import threading
import time

import pytest

from calib_core.cli.progress import ProgressBar

ANCHOR = ["--anchor", "247,-457.5,7.65", "--tool", "5,-5,100"]


def run_on_terminal(*args) -> tuple[subprocess.CompletedProcess, str]:
    """Run ``python -m calib_core ARGS`` with standard error on a pseudo-terminal.

    The parent keeps the terminal's slave side open until it has read everything: closing it
    would hang the terminal up, and Linux drops what was not read yet.
    """
    master, slave = pty.openpty()
    chunks: list[bytes] = []
    finished = threading.Event()

    def read():
        while True:
            ready, _, _ = select.select([master], [], [], 0.2)
            if ready:
                chunks.append(os.read(master, 65536))
            elif finished.is_set():
                return

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        done = subprocess.run([sys.executable, "-m", "calib_core", *args], stdout=subprocess.PIPE,
                              stderr=slave, text=True, timeout=300)
    finally:
        finished.set()
        reader.join(timeout=10)
        os.close(slave)
        os.close(master)
    return done, b"".join(chunks).decode(errors="replace")


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    subprocess.run([sys.executable, "-m", "calib_core", "simulate", "--preset", "paper", "--seed", "0",
                    "--out", str(out)], check=True, capture_output=True, timeout=120)
    return str(out / "paper-seed0.csv")


def test_calibrate_shows_method_pass_and_eta_on_a_terminal(session):
    done, terminal = run_on_terminal("calibrate", session, *ANCHOR, "--algorithm", "ekf",
                                     "--options", '{"n_passes": 40}', "--json")
    assert done.returncode == 0, terminal
    assert done.stdout.startswith("{") and done.stdout.count("\n") == 1     # one clean object
    assert "ekf" in terminal and "pass" in terminal, terminal
    assert "ekf: pass 40/40" in terminal, terminal
    assert "[00:0" in terminal and "<" in terminal, terminal                  # [elapsed<remaining]


def test_calibrate_quiet_and_piped_print_nothing_extra(session):
    done, terminal = run_on_terminal("calibrate", session, *ANCHOR, "--algorithm", "ekf", "--quiet", "--json")
    assert done.returncode == 0 and terminal == "", terminal
    piped = subprocess.run([sys.executable, "-m", "calib_core", "calibrate", session, *ANCHOR,
                            "--algorithm", "ekf", "--json"], capture_output=True, text=True, timeout=300)
    assert piped.returncode == 0 and piped.stderr == "", piped.stderr


def test_benchmark_bar_counts_fits(session):
    done, terminal = run_on_terminal("benchmark", session, *ANCHOR, "--methods", "lm,ekf", "--seeds", "2",
                                     "--json")
    assert done.returncode == 0, terminal
    assert done.stdout.startswith("{") and done.stdout.count("\n") == 1
    assert "benchmark" in terminal and "/4 fits" in terminal, terminal
    assert "seed 1: ekf" in terminal, terminal


class FakeTerminal(io.StringIO):
    """A stream that says it is a terminal, to watch what the bar draws."""

    def isatty(self) -> bool:
        return True


def test_elapsed_and_eta_keep_moving_between_reports():
    """One report at half way, then silence: the ticker still redraws, with the elapsed time
    going up and an ETA from elapsed and fraction (no report in between)."""
    stream = FakeTerminal()
    bar = ProgressBar(1, "em", stream=stream)
    bar.move(0.5, "fold 2 of 3")
    time.sleep(2.3)
    drawn = stream.getvalue()
    bar.close()
    stamps = re.findall(r"\[(\d\d:\d\d)<(\d\d:\d\d|\?)\]", drawn)
    elapsed = sorted({e for e, _ in stamps})
    assert elapsed[:3] == ["00:00", "00:01", "00:02"], drawn       # a silent stretch does not freeze it
    assert all(r != "?" for e, r in stamps if e != "00:00")        # remaining = elapsed * (1 - f) / f
    assert ("00:02", "00:02") in stamps

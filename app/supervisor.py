"""``armcal serve``'s worker: started, watched, restarted when it dies, stopped with the server.

The worker process is spawned by the supervisor's own thread, which lives until the server
stops, and it asks for a parent-death signal (``ARMCAL_PARENT_PID``, see ``armcal worker``): when
the server dies, even by ``kill -9``, the worker gets SIGKILL, and its processes and runs die
with it (each has its own parent-death signal). A worker that exits while the server runs is
started again after ``restart_delay`` seconds (doubling, up to a minute, while it keeps dying
within 30 s of its start); each exit is one log line, and ``/health`` reports it (:func:`status`).
"""
from __future__ import annotations

import logging
import os
import signal
import subprocess
import threading
import time
from datetime import datetime, timezone

log = logging.getLogger("armcal.supervisor")

_current: list["WorkerSupervisor"] = []        # the server's supervisor, for /health


def _exit_text(code: int) -> str:
    if code < 0:
        try:
            return f"signal {signal.Signals(-code).name}"
        except ValueError:
            return f"signal {-code}"
    return f"exit code {code}"


class WorkerSupervisor:
    """Runs ``command`` (``armcal worker``) and keeps it running until :meth:`stop`."""

    def __init__(self, command: list[str], env: dict[str, str], stop_timeout: float,
                 restart_delay: float = 1.0):
        self.command, self.stop_timeout, self.restart_delay = command, stop_timeout, restart_delay
        self.env = {**env, "ARMCAL_PARENT_PID": str(os.getpid())}
        self.proc: subprocess.Popen | None = None
        self.started_at = 0.0
        self.restarts = 0
        self.last_exit: str | None = None
        self.down_since: float | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="worker-supervisor", daemon=True)

    def start(self) -> "WorkerSupervisor":
        _current[:] = [self]
        self._thread.start()
        return self

    def _spawn(self) -> None:
        self.proc = subprocess.Popen(self.command, env=self.env)
        self.started_at, self.down_since = time.monotonic(), None
        log.info("worker started (pid %d)%s", self.proc.pid, f", restart {self.restarts}" if self.restarts else "")

    def _run(self) -> None:
        quick_deaths = 0                 # deaths within 30 s of a start, in a row: the delay doubles
        while not self._stop.is_set():
            delay = min(self.restart_delay * 2 ** quick_deaths, 60.0)
            try:
                self._spawn()
            except OSError as exc:
                log.error("the worker could not be started: %s; trying again in %.0f s", exc, delay)
                self.down_since = self.down_since or time.monotonic()
                self.last_exit = f"could not be started: {exc}"
                quick_deaths += 1
                self._stop.wait(delay)
                continue
            while self.proc.poll() is None and not self._stop.wait(0.2):
                pass
            if self._stop.is_set():
                break
            ran = time.monotonic() - self.started_at
            self.down_since = time.monotonic()
            self.last_exit = (f"pid {self.proc.pid} ended ({_exit_text(self.proc.returncode)}) at "
                              f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M:%S} UTC after {ran:.0f} s")
            quick_deaths = quick_deaths + 1 if ran <= 30 else 0
            delay = min(self.restart_delay * 2 ** max(quick_deaths - 1, 0), 60.0)
            log.warning("the worker %s; starting it again in %.0f s", self.last_exit, delay)
            self.restarts += 1
            self._stop.wait(delay)
        self._stop_worker()

    def _stop_worker(self) -> None:
        proc = self.proc
        if proc is None or proc.poll() is not None:
            return
        proc.terminate()            # graceful: running jobs get ARMCAL_SHUTDOWN_SECONDS to finish
        try:
            proc.wait(timeout=self.stop_timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()

    def stop(self) -> None:
        """Stop the worker (gracefully, then killed after ``stop_timeout``) and the supervision."""
        self._stop.set()
        self._thread.join()

    def status(self) -> tuple[bool, str]:
        """(healthy, text): healthy while the worker process runs."""
        proc = self.proc
        if proc is None:
            return False, f"{self.last_exit or 'not started yet'}; starting it"
        code = proc.poll()
        if code is not None or self.down_since is not None:
            noticed = self.down_since is not None and self.last_exit is not None
            last = self.last_exit if noticed else f"pid {proc.pid} ended ({_exit_text(code)})"
            down = time.monotonic() - self.down_since if noticed else 0.0
            return False, f"{last}; restarting it (down {down:.1f} s)"
        history = f"; restarted {self.restarts} time(s), last: {self.last_exit}" if self.restarts else ""
        return True, f"pid {proc.pid}, up {time.monotonic() - self.started_at:.0f} s{history}"


def status() -> tuple[bool, str] | None:
    """The supervised worker's :meth:`WorkerSupervisor.status`; None when this process supervises none."""
    return _current[0].status() if _current else None


def current_pid() -> int | None:
    """The supervised worker's pid (None when there is none)."""
    return _current[0].proc.pid if _current and _current[0].proc is not None else None


def uptime() -> float:
    """Seconds since the supervised worker was last started."""
    return time.monotonic() - _current[0].started_at if _current else 0.0

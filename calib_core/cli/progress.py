"""A progress bar for the command line's long runs: method, round or pass, and an ETA.

Shown on standard error only when it is a terminal (so ``--json`` on standard output stays one
clean object, and a pipe or a log file gets nothing extra); ``enabled=False`` (``--quiet``)
turns it off.

The methods report often (a network after every training iteration), so a report redraws the
bar at most every ``REDRAW_SECONDS``; a ticker thread redraws it every ``TICK_SECONDS`` as well,
so the elapsed time and the ETA keep moving between reports.
"""
from __future__ import annotations

import os
import sys
import threading
import time
from typing import Callable, TextIO

from tqdm import tqdm

from calib_core.methods.base import Progress


REDRAW_SECONDS = 0.1
TICK_SECONDS = 0.5


class ProgressBar:
    """A bar over ``steps`` consecutive fits; ``step(i, label)`` gives the fit's callback.

    The bar's position is ``i + fraction`` (in fits), its text the label and the method's last
    message (e.g. ``ekf: pass 2/5``). The ETA is tqdm's: the time left at the mean rate so far,
    (steps - position) * elapsed / position.
    """

    def __init__(self, steps: int, desc: str, enabled: bool = True, stream: TextIO | None = None):
        self.stream = stream or sys.stderr
        self._bar = None
        self._lock = threading.Lock()
        self._drawn = 0.0
        self._stop = threading.Event()
        if enabled and self.stream.isatty():
            columns, rows = _terminal_size(self.stream)
            self._bar = tqdm(total=steps, desc=desc, file=self.stream, ncols=columns, nrows=rows, leave=False,
                             bar_format="{desc} {percentage:3.0f}%|{bar:20}| "
                                        + ("{n:.1f}/{total} fits " if steps > 1 else "")
                                        + "[{elapsed}<{remaining}]{postfix}")
            self._ticker = threading.Thread(target=self._tick, name="progress-bar", daemon=True)
            self._ticker.start()

    def _tick(self) -> None:
        while not self._stop.wait(TICK_SECONDS):
            self._redraw()

    def _redraw(self) -> None:
        with self._lock:
            if self._bar is not None and not self._stop.is_set():
                self._bar.refresh()
                self._drawn = time.monotonic()

    @property
    def shown(self) -> bool:
        return self._bar is not None

    def step(self, index: int, label: str) -> Progress | None:
        """The ``progress(fraction, message)`` callback of fit number ``index`` (0-based)."""
        if self._bar is None:
            return None
        return lambda fraction, message: self.move(index + fraction, f"{label}: {message}" if label else message)

    def move(self, position: float, message: str) -> None:
        """Set the position (in fits) and the text after the bar (drawn now, or at the next tick)."""
        if self._bar is None:
            return
        with self._lock:
            self._bar.n = position
            self._bar.set_postfix_str(message, refresh=False)
        if time.monotonic() - self._drawn >= REDRAW_SECONDS or position == int(position):
            self._redraw()

    def write(self, line: str) -> None:
        """A log line above the bar (or plainly, without one)."""
        if self._bar is not None:
            with self._lock:
                self._bar.write(line, file=self.stream)
        else:
            print(line, file=self.stream)

    def close(self) -> None:
        if self._bar is not None:
            self._redraw()            # the last report, before the bar goes
            self._stop.set()
            self._ticker.join()
            self._bar.close()

    def __enter__(self) -> "ProgressBar":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _terminal_size(stream: TextIO) -> tuple[int, int]:
    """Columns and rows; 100 x 24 where the terminal reports none (a new pseudo-terminal says
    0 x 0, and tqdm draws nothing on a terminal of 0 rows)."""
    try:
        size = os.get_terminal_size(stream.fileno())
    except (OSError, ValueError):
        return 100, 24
    return size.columns or 100, size.lines or 24


def line_printer(bar: ProgressBar, quiet: bool) -> Callable[[str], None] | None:
    """Per-fit log lines through the bar (none with ``--quiet``)."""
    return None if quiet else bar.write

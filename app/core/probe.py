"""Container health probe of a worker: ``python -m app.core.probe`` exits 0 when the database
and the queue answer (the API's probe is its ``/api/v1/health`` endpoint)."""
from __future__ import annotations

import sys

from sqlalchemy import text

from ..queue import get_queue
from .db import get_engine


def check() -> list[str]:
    """The problems found, empty when healthy."""
    problems = []
    try:
        with get_engine().connect() as conn:
            conn.execute(text("SELECT 1"))
    except Exception as exc:  # noqa: BLE001 - reported
        problems.append(f"database: {exc}")
    try:
        get_queue().huey.storage.queue_size()
    except Exception as exc:  # noqa: BLE001 - reported
        problems.append(f"queue: {exc}")
    return problems


def main() -> int:
    problems = check()
    for problem in problems:
        print(problem, file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())

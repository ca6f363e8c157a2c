"""``armcal``: the core's commands plus ``serve``, ``worker`` and ``db upgrade|downgrade``."""
from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
from pathlib import Path

from calib_core.cli import build_parser, run

log = logging.getLogger("armcal")


def _configure(args) -> None:
    """Command-line settings go to the environment, so the worker processes see them too."""
    if getattr(args, "data_dir", None):
        os.environ["ARMCAL_DATA_DIR"] = str(Path(args.data_dir).resolve())
    if getattr(args, "workers", None) is not None:
        os.environ["ARMCAL_WORKERS"] = str(args.workers)
    from .core.config import get_settings
    get_settings.cache_clear()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    logging.getLogger("alembic.runtime.plugins").setLevel(logging.WARNING)


def cmd_db(args) -> int:
    _configure(args)
    from .core import migrate
    if args.db_command == "upgrade":
        migrate.upgrade(args.revision)
    else:
        migrate.downgrade(args.revision)
    return 0


def cmd_worker(args) -> int:
    _configure(args)
    from .core import migrate
    from .core.config import get_settings
    if get_settings().migrate_on_start:
        migrate.upgrade()
    from .worker import run_worker
    run_worker(get_settings().workers)
    return 0


def _exit(signum, _frame):
    raise SystemExit(128 + signum)


def cmd_serve(args) -> int:
    _configure(args)
    import uvicorn

    from .core import migrate
    from .core.config import get_settings
    settings = get_settings()
    if settings.migrate_on_start:
        migrate.upgrade()
    worker = None
    if settings.workers > 0:
        worker = subprocess.Popen([sys.executable, "-m", "app.cli", "worker"], env=os.environ.copy())
    # uvicorn re-raises SIGTERM after its shutdown: make it an exit so the worker is stopped too
    signal.signal(signal.SIGTERM, _exit)
    try:
        if args.demo:
            from .demo import load_demo
            log.info("demo: queued jobs %s on the simulated 'paper' session", load_demo())
        uvicorn.run("app.main:app", host=args.host, port=args.port, log_level="info")
    finally:
        if worker is not None:
            worker.terminate()      # graceful: running jobs get ARMCAL_SHUTDOWN_SECONDS to finish
            try:
                worker.wait(timeout=settings.shutdown_seconds + 30)
            except subprocess.TimeoutExpired:
                worker.kill()
                worker.wait()
    return 0


def build_service_parser():
    parser, sub = build_parser()
    serve = sub.add_parser("serve", help="start the API and a worker (SQLite under the data directory)")
    serve.add_argument("--host", default="127.0.0.1")
    serve.add_argument("--port", type=int, default=8000)
    serve.add_argument("--data-dir", default=None, help="database and queue folder (ARMCAL_DATA_DIR)")
    serve.add_argument("--workers", type=int, default=None,
                       help="worker processes (ARMCAL_WORKERS, default 2); 0: API only")
    serve.add_argument("--demo", action="store_true",
                       help="load the simulated 'paper' session and queue every method")
    serve.set_defaults(func=cmd_serve)

    worker = sub.add_parser("worker", help="run a job worker alone (several hosts, docker-compose)")
    worker.add_argument("--data-dir", default=None)
    worker.add_argument("--workers", type=int, default=None, help="worker processes (ARMCAL_WORKERS)")
    worker.set_defaults(func=cmd_worker)

    db = sub.add_parser("db", help="database schema migrations (Alembic)")
    db_sub = db.add_subparsers(dest="db_command", required=True)
    for name, default in (("upgrade", "head"), ("downgrade", "-1")):
        p = db_sub.add_parser(name, help=f"{name} the schema (default {default})")
        p.add_argument("revision", nargs="?", default=default)
        p.add_argument("--data-dir", default=None)
        p.set_defaults(func=cmd_db)
    return parser, sub


def main(argv=None) -> int:
    parser, _ = build_service_parser()
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())

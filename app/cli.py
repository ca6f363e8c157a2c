"""``armcal``: the core's commands plus ``serve``, ``worker`` and ``db upgrade|downgrade``."""
from __future__ import annotations

import ipaddress
import logging
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

from calib_core.cli import build_parser, run
from calib_core.cli_help import example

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
    os.environ["ARMCAL_ROLE"] = "worker"       # database writes wait for locks (and retry)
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


def is_loopback(host: str) -> bool:
    """True for 127.0.0.0/8, ::1 and localhost (names are resolved)."""
    try:
        infos = socket.getaddrinfo(host, None)
    except socket.gaierror:
        return False
    return all(ipaddress.ip_address(info[4][0].split("%")[0]).is_loopback for info in infos)


def cmd_serve(args) -> int:
    _configure(args)
    import uvicorn

    from .core import migrate
    from .core.config import get_settings
    settings = get_settings()
    if not is_loopback(args.host) and not settings.api_token and not (args.insecure or settings.allow_insecure):
        print(f"armcal: error: --host {args.host} is reachable from other machines and no ARMCAL_API_TOKEN "
              "is set: anyone on the network could read and delete data. Set ARMCAL_API_TOKEN, or pass "
              "--insecure (ARMCAL_ALLOW_INSECURE=true) if the network is trusted.", file=sys.stderr)
        return 2
    if not is_loopback(args.host) and not settings.api_token:
        log.warning("serving on %s without a token (--insecure)", args.host)
    if settings.migrate_on_start:
        migrate.upgrade()
    worker = None
    if settings.workers > 0:
        worker = subprocess.Popen([sys.executable, "-m", "app.cli", "worker"], env=os.environ.copy())
    # uvicorn re-raises SIGTERM after its shutdown: make it an exit so the worker is stopped too
    signal.signal(signal.SIGTERM, _exit)
    code = 0
    try:
        if args.demo:
            from .demo import load_demo
            log.info("demo: queued jobs %s on the simulated 'paper' session", load_demo())
        # open event streams are closed after 2 s of a graceful stop instead of holding it forever
        uvicorn.run("app.main:app", host=args.host, port=args.port, log_level="info",
                    timeout_graceful_shutdown=2)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    finally:
        if worker is not None:
            worker.terminate()      # graceful: running jobs get ARMCAL_SHUTDOWN_SECONDS to finish
            try:
                worker.wait(timeout=settings.shutdown_seconds + 30)
            except subprocess.TimeoutExpired:
                worker.kill()
                worker.wait()
    # The interpreter's own teardown (numpy, scipy, plotly modules) takes seconds on a busy host
    # and there is nothing left to write: end now, so that `docker stop` sees the API gone.
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


DATA_DIR_HELP = "database and queue folder (default: ARMCAL_DATA_DIR, else ./armcal-data)"


def build_service_parser():
    parser, sub = build_parser()
    serve = sub.add_parser("serve", help="start the API and a worker (SQLite under the data directory)",
                           epilog=example("armcal serve --demo --port 8000"))
    serve.add_argument("--host", default="127.0.0.1")
    serve.add_argument("--port", type=int, default=8000)
    serve.add_argument("--data-dir", default=None, help=DATA_DIR_HELP)
    serve.add_argument("--workers", type=int, default=None,
                       help="worker processes (ARMCAL_WORKERS, default 2); 0: API only")
    serve.add_argument("--insecure", action="store_true",
                       help="allow a non-loopback --host without ARMCAL_API_TOKEN (trusted networks only)")
    serve.add_argument("--demo", action="store_true",
                       help="load the simulated 'paper' session and queue every method")
    serve.set_defaults(func=cmd_serve)

    worker = sub.add_parser("worker", help="run a job worker alone (several hosts, docker-compose)",
                            epilog=example("armcal worker --data-dir ./armcal-data --workers 2"))
    worker.add_argument("--data-dir", default=None, help=DATA_DIR_HELP)
    worker.add_argument("--workers", type=int, default=None,
                        help="worker processes (default: ARMCAL_WORKERS, else 2)")
    worker.set_defaults(func=cmd_worker)

    db = sub.add_parser("db", help="database schema migrations (Alembic)", epilog=example("armcal db upgrade"))
    db_sub = db.add_subparsers(dest="db_command", required=True)
    for name, default in (("upgrade", "head"), ("downgrade", "-1")):
        p = db_sub.add_parser(name, help=f"{name} the schema (default {default})",
                              epilog=example(f"armcal db {name} --data-dir ./armcal-data"))
        p.add_argument("revision", nargs="?", default=default)
        p.add_argument("--data-dir", default=None, help=DATA_DIR_HELP)
        p.set_defaults(func=cmd_db)
    return parser, sub


def main(argv=None) -> int:
    parser, _ = build_service_parser()
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())

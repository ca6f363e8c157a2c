"""``armcal``: the core's commands plus ``serve``, ``worker`` and ``db upgrade|downgrade``."""
from __future__ import annotations

import ipaddress
import logging
import os
import signal
import socket
import sys
from pathlib import Path

from calib_core.cli.main import build_parser, run
from calib_core.cli.help import example

log = logging.getLogger("armcal")


def _configure(args) -> None:
    """Command-line settings go to the environment, so the worker processes see them too."""
    if getattr(args, "data_dir", None):
        os.environ["ARMCAL_DATA_DIR"] = str(Path(args.data_dir).resolve())
    if getattr(args, "workers", None) is not None:
        os.environ["ARMCAL_WORKERS"] = str(args.workers)
    # pydantic-settings loads only for serve, worker and db (see cmd_serve)
    from .core.config import get_settings
    get_settings.cache_clear()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    logging.getLogger("alembic.runtime.plugins").setLevel(logging.WARNING)


def cmd_db(args) -> int:
    # the server's modules load only for serve, worker and db: at the top they add ~1.2 s to every armcal command
    from .core import migrate
    _configure(args)
    if args.db_command == "upgrade":
        migrate.upgrade(args.revision)
        return 0
    try:
        migrate.downgrade(args.revision, force=args.force)
    except migrate.DowngradeRefused as exc:
        print(f"armcal: error: {exc}", file=sys.stderr)
        return 2
    return 0


def cmd_worker(args) -> int:
    # the server's modules load only for serve, worker and db: at the top they add ~1.2 s to every armcal command
    from .core import migrate
    from .core.config import get_settings
    from .jobs import set_parent_death_signal
    from .queue import get_queue
    from .worker import run_worker
    os.environ["ARMCAL_ROLE"] = "worker"       # database writes wait for locks (and retry)
    parent = os.environ.pop("ARMCAL_PARENT_PID", None)
    if parent is not None:                     # started by `armcal serve`: die with it, even on kill -9
        set_parent_death_signal(signal.SIGKILL)
        if os.getppid() != int(parent):        # it died before the signal was armed
            return 1
    _configure(args)
    if get_settings().migrate_on_start:
        migrate.upgrade()
    run_worker(get_settings().workers, get_queue())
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
    # the server's modules load only for serve, worker and db: at the top they add ~1.2 s to every armcal command
    import uvicorn

    from .connections import (ACCEPT_BATCH, BoundedServer, ConnectionLimits, connection_cap, protocol_class,
                              raise_open_files_limit)
    from .core import migrate
    from .core.config import get_settings
    from .demo import load_demo
    from .queue import get_queue
    from .supervisor import WorkerSupervisor
    _configure(args)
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
    open_files = raise_open_files_limit()
    limits = ConnectionLimits(connection_cap(settings.max_connections, open_files),
                              settings.header_timeout_seconds, settings.read_timeout_seconds)
    log.info("connections: at most %d open (open files limit %d), request head within %g s, body data "
             "every %g s", limits.cap, open_files, limits.header_timeout, limits.read_timeout)
    worker = None
    if settings.workers > 0:
        worker = WorkerSupervisor([sys.executable, "-m", "app.cli", "worker"], os.environ.copy(),
                                  stop_timeout=settings.shutdown_seconds + 30).start()
    # uvicorn re-raises SIGTERM after its shutdown: make it an exit so the worker is stopped too
    signal.signal(signal.SIGTERM, _exit)
    code = 0
    try:
        if args.demo:
            log.info("demo: queued jobs %s on the simulated 'paper' session", load_demo(get_queue().enqueue))
        # open event streams are closed after 2 s of a graceful stop instead of holding it forever
        config = uvicorn.Config("app.main:app", host=args.host, port=args.port, log_level="info",
                                timeout_graceful_shutdown=2, http=protocol_class(limits), backlog=ACCEPT_BATCH)
        BoundedServer(config).run()
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    finally:
        if worker is not None:
            worker.stop()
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
        if name == "downgrade":
            p.add_argument("--force", action="store_true",
                           help="downgrade even when it deletes data (it lists what first and refuses without)")
        p.set_defaults(func=cmd_db)
    return parser, sub


def main(argv=None) -> int:
    parser, _ = build_service_parser()
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())

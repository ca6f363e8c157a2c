"""Apply Alembic migrations from code (``armcal db upgrade``, ``armcal serve``)."""
from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from alembic import command
from alembic.config import Config
from alembic.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import text

from .config import get_settings
from .db import make_engine

ROOT = Path(__file__).resolve().parents[2]


def alembic_ini() -> Path:
    """``ARMCAL_ALEMBIC_CONFIG``, else the source checkout's ``alembic.ini``, else the current
    directory's (an installed wheel, e.g. the container image with ``/app/alembic.ini``)."""
    configured = get_settings().alembic_config
    candidates = [configured] if configured else [ROOT / "alembic.ini", Path.cwd() / "alembic.ini"]
    for path in candidates:
        if path.is_file() and (path.parent / "migrations").is_dir():
            return path.resolve()
    raise FileNotFoundError(f"alembic.ini with migrations/ beside it not found (looked at "
                            f"{', '.join(map(str, candidates))}); set ARMCAL_ALEMBIC_CONFIG")


def alembic_config(url: str | None = None) -> Config:
    """The repository's ``alembic.ini``; ``url`` overrides the settings' database URL."""
    ini = alembic_ini()
    config = Config(str(ini))
    config.set_main_option("script_location", str(ini.parent / "migrations"))
    config.attributes["configure_logger"] = False
    if url:
        config.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    return config


LOCK_KEY = 0x41524D43   # "ARMC": PostgreSQL advisory lock held while migrating


@contextmanager
def _migration_lock(url: str | None) -> Iterator[None]:
    """On PostgreSQL, one process migrates at a time (several workers starting together)."""
    url = url or get_settings().database_url
    if not url.startswith("postgresql"):
        yield
        return
    engine = make_engine(url)
    try:
        with engine.connect() as conn:
            conn.execute(text("SELECT pg_advisory_lock(:key)"), {"key": LOCK_KEY})
            conn.commit()
            try:
                yield
            finally:
                conn.execute(text("SELECT pg_advisory_unlock(:key)"), {"key": LOCK_KEY})
                conn.commit()
    finally:
        engine.dispose()


def upgrade(revision: str = "head", url: str | None = None) -> None:
    with _migration_lock(url):
        command.upgrade(alembic_config(url), revision)


class DowngradeRefused(Exception):
    """A downgrade would delete data; ``str`` says what (``--force`` runs it anyway)."""


def _target(script: ScriptDirectory, revision: str, current: str | None) -> str | None:
    """``revision`` as an id (None for ``base``); ``-N`` counts down from ``current``."""
    if revision == "base":
        return None
    if revision.startswith("-") and revision[1:].isdigit():
        target = current
        for _ in range(int(revision[1:])):
            if target is None:
                raise ValueError(f"revision: {revision} goes below base")
            target = script.get_revision(target).down_revision
        return target
    return script.get_revision(revision).revision


def data_lost(revision: str, url: str | None = None) -> list[str]:
    """What downgrading to ``revision`` would delete, from each migration's ``would_lose(conn)``
    (every migration has one: a new migration that drops something says what)."""
    script = ScriptDirectory.from_config(alembic_config(url))
    engine = make_engine(url or get_settings().database_url)
    try:
        with engine.connect() as conn:
            current = MigrationContext.configure(conn).get_current_revision()
            if current is None:
                return []
            lost = []
            for step in script.iterate_revisions(current, _target(script, revision, current)):
                lost += [f"{item} (downgrade of {step.revision})" for item in step.module.would_lose(conn)]
            return lost
    finally:
        engine.dispose()


def downgrade(revision: str = "-1", url: str | None = None, force: bool = False) -> None:
    """Downgrade to ``revision``; refused (:class:`DowngradeRefused`) when that would delete data,
    unless ``force``."""
    with _migration_lock(url):
        lost = data_lost(revision, url)
        if lost and not force:
            raise DowngradeRefused(f"downgrade to {revision} would delete: {'; '.join(lost)}. Back up the "
                                   "database, then pass --force to downgrade anyway")
        command.downgrade(alembic_config(url), revision)

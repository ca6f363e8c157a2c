"""Apply Alembic migrations from code (``armcal db upgrade``, ``armcal serve``)."""
from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from alembic import command
from alembic.config import Config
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


def downgrade(revision: str = "-1", url: str | None = None) -> None:
    with _migration_lock(url):
        command.downgrade(alembic_config(url), revision)

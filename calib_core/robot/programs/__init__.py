"""Robot programs in and out: ABB RAPID, Universal Robots URScript, KUKA KRL.

Each language is a module with the same functions (see :mod:`.base`); :data:`LANGUAGES` maps
``rapid``, ``urscript`` and ``krl`` to them and :func:`language_for` picks one by name or by a
file's extension.
"""
from __future__ import annotations

from pathlib import PurePath

from calib_core.robot.programs import krl, rapid, urscript
from calib_core.robot.programs.base import (CampaignMove, CampaignOptions, ParsedProgram, ProgramError,
    ProgramTarget)

LANGUAGES = {m.KEY: m for m in (rapid, urscript, krl)}


def language_for(fmt: str | None = None, filename: str | None = None):
    """The language module named ``fmt``, else the one whose extensions ``filename`` has."""
    if fmt:
        if fmt not in LANGUAGES:
            raise ValueError(f"format: expected one of {', '.join(LANGUAGES)}, got {fmt!r}")
        return LANGUAGES[fmt]
    suffix = PurePath(filename or "").suffix.lower()
    for module in LANGUAGES.values():
        if suffix in module.EXTENSIONS:
            return module
    known = ", ".join(f"{m.KEY} ({' '.join(m.EXTENSIONS)})" for m in LANGUAGES.values())
    raise ValueError(f"format: cannot tell the language of {filename!r} from its extension; "
                     f"name it with --format: {known}")


__all__ = ["LANGUAGES", "language_for", "CampaignMove", "CampaignOptions", "ParsedProgram", "ProgramError",
           "ProgramTarget"]

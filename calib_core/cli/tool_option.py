"""The ``--tool`` option of ``armcal calibrate`` and ``armcal plan``: one ``X,Y,Z``, or
``NAME=X,Y,Z`` per target (repeatable), as a :class:`~calib_core.runspec.Setup`'s fields."""
from __future__ import annotations

from calib_core.runspec import SpecError

TOOL_HELP = ("tool point X,Y,Z in the flange frame, mm (a guess unless --fix-tool); with several targets "
             "NAME=X,Y,Z, repeatable (a target without one is guessed from the data)")


def tool_fields(values: list | None) -> dict:
    """``{"tool", "tools"}`` of a setup from the ``--tool`` values (None: neither given)."""
    tools = values or []
    named = [t for t in tools if "=" in t]
    if named and len(named) != len(tools):
        raise SpecError("tool: give either one X,Y,Z or NAME=X,Y,Z per target, not both")
    if len(tools) > 1 and not named:
        raise SpecError("tool: one X,Y,Z only; several targets take NAME=X,Y,Z each")
    return {"tool": tools[0] if tools and not named else None, "tools": named or None}

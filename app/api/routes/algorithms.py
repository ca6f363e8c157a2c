"""The calibration methods: keys, descriptions and options (defaults and meaning) for the forms."""
from __future__ import annotations

import functools
import inspect
import re

from fastapi import APIRouter, HTTPException

from calib_core.methods import BASE_METHODS, REGISTRY, calibrator_class
from calib_core.methods.constraints import Choice
from calib_core.methods.constraints import describe as describe_constraints
from calib_core.jsonable import jsonable

from ...plots import method_color

router = APIRouter(prefix="/algorithms", tags=["algorithms"])

_HEADER = re.compile(r"^(?P<names>[A-Za-z_][\w]*(?:\s*,\s*[A-Za-z_]\w*)*)(?:\s*:\s*(?P<type>.+))?$")


def numpydoc_parameters(doc: str) -> dict[str, dict]:
    """``{name: {"type", "description"}}`` from a numpydoc ``Parameters`` section; a header
    ``a, b : float`` documents each of a and b."""
    lines = inspect.cleandoc(doc or "").splitlines()
    out: dict[str, dict] = {}
    try:
        start = next(i for i, line in enumerate(lines[:-1])
                     if line.strip() == "Parameters" and set(lines[i + 1].strip()) == {"-"})
    except StopIteration:
        return out
    current: list[str] = []
    for i in range(start + 2, len(lines)):
        line = lines[i]
        if i + 1 < len(lines) and line.strip() and set(lines[i + 1].strip()) == {"-"} and not line.startswith(" "):
            break                                   # the next section
        if line and not line.startswith(" "):
            match = _HEADER.match(line.strip())
            if not match:
                break
            current = [n.strip() for n in match["names"].split(",")]
            for name in current:
                out[name] = {"type": (match["type"] or "").strip() or None, "description": ""}
        elif line.strip() and current:
            for name in current:
                out[name]["description"] = (out[name]["description"] + " " + line.strip()).strip()
    return out


CONTROLS = {"bool": "bool", "int": "int", "float": "float", "choice": "choice"}


def _control(constraints: list, default) -> str:
    """The form control: the first typed constraint's (bool, int, float, choice), else json
    (also for a default of None, which a number field cannot show)."""
    if default is None:
        return "json"
    for c in constraints:
        kind = c.schema()["type"] if c is not None else None
        if kind in CONTROLS:
            return CONTROLS[kind]
    return "str" if isinstance(default, str) else "json"


@functools.cache
def describe(key: str) -> dict:
    """One method's entry, generated from its declared option constraints; cached (classes do
    not change while the app runs), and built for every method when the app starts so that the
    first page visit does not import them. Descriptions come from the numpydoc docstring (a
    hybrid's stage option from its stage method's)."""
    module, cls_name, description = REGISTRY[key]
    entry = {"key": key, "description": description, "color": method_color(key),
             "base_method": key in BASE_METHODS, "available": True, "kind": None, "summary": None,
             "options": []}
    try:
        cls = calibrator_class(key)
    except ImportError as exc:
        return {**entry, "available": False, "error": f"{type(exc).__name__}: {exc}"}
    doc = inspect.getdoc(cls) or ""
    documented = numpydoc_parameters(doc)
    constraints, defaults = cls.option_constraints(), cls.option_defaults()
    options = []
    for name in cls.option_names():
        stage, _, option = name.rpartition("__")
        info = (numpydoc_parameters(inspect.getdoc(calibrator_class(cls.stages[stage])) or "").get(option, {})
                if stage else documented.get(name, {}))
        allowed = constraints.get(name)
        default = defaults[name]
        choices = next((c.values for c in allowed or [] if isinstance(c, Choice)), None)
        options.append({"name": name, "default": jsonable(default), "type": info.get("type"),
                        "description": (f"{stage} stage: " if stage else "") + (info.get("description") or ""),
                        "control": _control(allowed or [], default),
                        "choices": list(choices) if choices else None,
                        "allowed": describe_constraints(allowed) if allowed else None,
                        "constraints": [None if c is None else c.schema() for c in allowed] if allowed else None,
                        "nullable": bool(allowed) and None in allowed})
    return {**entry, "kind": getattr(cls, "kind", None), "summary": doc.split("\n\n")[0].replace("\n", " "),
            "stages": dict(cls.stages), "options": options,
            "transfer": {"to_another_tool": cls.transfer, "note": cls.transfer_note}}


@router.get("")
def read_algorithms() -> dict:
    """Every method: key, description, colour used in the plots, and its options as declared by
    the method's constraints: default, allowed values (``allowed`` text, ``constraints`` with
    type/min/max/choices), numpydoc meaning; a hybrid's stage options are ``stage__option``
    (``random_state`` is the job's ``seed``). ``{"data": [...], "count": n}``."""
    data = [describe(key) for key in REGISTRY]
    return {"data": data, "count": len(data)}


@router.get("/{key}")
def read_algorithm(key: str) -> dict:
    if key not in REGISTRY:
        raise HTTPException(status_code=404, detail=f"algorithm: unknown {key!r}; known: {', '.join(REGISTRY)}")
    return describe(key)

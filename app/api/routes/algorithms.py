"""The calibration methods: keys, descriptions and options (defaults and meaning) for the forms."""
from __future__ import annotations

import functools
import inspect
import re

from fastapi import APIRouter, HTTPException

from calib_core.algorithms import BASE_METHODS, REGISTRY, calibrator_class

from ...crud import jsonable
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


def _kind(default, type_text: str | None) -> str:
    """The form control: bool, int, float, str, choice, or json (tuples, dicts, None)."""
    if isinstance(default, bool):
        return "bool"
    if type_text and type_text.startswith("{") and isinstance(default, str):
        return "choice"
    if isinstance(default, int):
        return "int"
    if isinstance(default, float):
        return "float"
    if isinstance(default, str):
        return "str"
    return "json"


def _choices(type_text: str | None) -> list | None:
    if not type_text or not type_text.startswith("{"):
        return None
    body = type_text[1:type_text.index("}")] if "}" in type_text else type_text[1:]
    return [c.strip().strip("'\"") for c in body.split(",") if c.strip()]


@functools.cache
def describe(key: str) -> dict:
    """One method's entry; cached (classes do not change while the app runs), and built for
    every method when the app starts so that the first page visit does not import them."""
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
    options = []
    for name, param in inspect.signature(cls.__init__).parameters.items():
        if name in ("self", "random_state"):
            continue
        default = None if param.default is inspect.Parameter.empty else param.default
        info = documented.get(name, {})
        options.append({"name": name, "default": jsonable(default), "type": info.get("type"),
                        "description": info.get("description") or "", "control": _kind(default, info.get("type")),
                        "choices": _choices(info.get("type"))})
    return {**entry, "kind": getattr(cls, "kind", None), "summary": doc.split("\n\n")[0].replace("\n", " "),
            "options": options}


@router.get("")
def read_algorithms() -> dict:
    """Every method: key, description, colour used in the plots, options with default, numpydoc
    type and meaning (``random_state`` is the job's ``seed``). ``{"data": [...], "count": n}``."""
    data = [describe(key) for key in REGISTRY]
    return {"data": data, "count": len(data)}


@router.get("/{key}")
def read_algorithm(key: str) -> dict:
    if key not in REGISTRY:
        raise HTTPException(status_code=404, detail=f"algorithm: unknown {key!r}; known: {', '.join(REGISTRY)}")
    return describe(key)

"""One validated run specification: setup, split, method (with checked options).

The CLI flags, the upload form (setup), the ``POST /jobs`` body (split, method) and the
stored job row all parse into :class:`RunSpec`, which :func:`calibrate.prepare` and
:func:`calibrate.run_calibration` take as it is; a pose plan (:class:`planning.PlanSetup`)
carries the run's :class:`Setup`.
Every parse error is a :class:`SpecError` whose text starts with the field's name
(``anchor``, ``test_fraction``, ``options.max_iter``), the same on every surface.
Lengths are mm in the robot base frame (anchor) and the flange frame (tool).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace

from calib_core.methods import algorithm_keys
from calib_core.methods.base import check_options
from calib_core.methods.constraints import OptionError

MAX_COORDINATE_MM = 1e5          # 100 m: farther than any lab set-up
MAX_SEED = 2**32 - 1
MAX_TEST_FRACTION = 0.9
DEFAULT_TEST_FRACTION = 0.2


class SpecError(ValueError):
    """A bad run-specification field; ``str`` starts with the field's name."""


def parse_triple(name: str, value) -> tuple | None:
    """None, ``"x,y,z"`` or a 3-sequence -> (x, y, z) of finite floats within 100 m."""
    if value is None or (isinstance(value, str) and not value.strip()):
        return None
    parts = value.split(",") if isinstance(value, str) else value
    numbers: tuple = ()
    if not isinstance(parts, (bytes, dict)) and hasattr(parts, "__iter__"):
        parts = list(parts)
    if isinstance(parts, list) and not any(isinstance(p, bool) for p in parts):
        try:
            numbers = tuple(float(p) for p in parts)
        except (TypeError, ValueError):
            numbers = ()
    if len(numbers) != 3 or not all(math.isfinite(v) and abs(v) <= MAX_COORDINATE_MM for v in numbers):
        raise SpecError(f"{name}: expected three finite numbers 'x,y,z' in mm (each within "
                        f"{MAX_COORDINATE_MM:g}), got {_short(value)}")
    return numbers


def _flag(name: str, value, default: bool) -> bool:
    if value is None:
        return default
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.strip().lower() in ("true", "1", "yes", "on", "false", "0", "no", "off"):
        return value.strip().lower() in ("true", "1", "yes", "on")
    raise SpecError(f"{name}: expected true or false, got {_short(value)}")


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


@dataclass(frozen=True)
class Setup:
    """The measurement set-up's unknowns and guesses (mm).

    ``anchor``: cable exit point guess (None: multilateration guess); ``fix_anchor`` takes it
    as exact (so it needs one). ``tool``: tool point guess (None: the robot file's);
    ``fix_tool`` takes it (or the robot file's) as exact. ``fit_offset``: fit the cable's L0.
    ``tools``: tool point guesses of named targets, ``((name, (x, y, z)), ...)`` (a target
    without one is guessed from the data). ``orientation_weight``: mm per degree of a pose
    data set's orientation residual, or ``'auto'`` (the ratio of the position and orientation
    residuals of a first fit).
    """

    anchor: tuple | None = None
    fix_anchor: bool = False
    tool: tuple | None = None
    fix_tool: bool = False
    fit_offset: bool = True
    tools: tuple | None = None
    orientation_weight: float | str = "auto"

    @classmethod
    def parse(cls, data: dict) -> "Setup":
        """Each field parsed by its name's or its type's parser (a point: :func:`parse_triple`; a
        flag: true/false, missing: the field's default), in the order declared."""
        _no_extra("setup", data, cls)
        setup = cls(**{f.name: _NAMED_PARSERS.get(f.name, _FIELD_PARSERS.get(f.type))(f.name, data.get(f.name),
                                                                               f.default)
                       for f in fields(cls)})
        if setup.fix_anchor and setup.anchor is None:
            raise SpecError("fix_anchor: true needs an anchor 'x,y,z' (the multilateration guess is "
                            "only a start point)")
        if setup.tool is not None and setup.tools is not None:
            raise SpecError("tool: give either one tool point (tool) or tool points per target (tools)")
        return setup

    def tool_guess(self):
        """``build_model``'s tool argument: the one point, the per-target dict, or None."""
        return dict(self.tools) if self.tools is not None else self.tool


def _positive(value, high: float) -> float | None:
    """``value`` as a float in (0, high], or None (also for a bool or text that is no number)."""
    if isinstance(value, bool):
        return None
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) and 0 < number <= high else None


MAX_TARGET_NAME = 200
MAX_ORIENTATION_WEIGHT = 1e4


def parse_tools(name: str, value, default=None) -> tuple | None:
    """Tool points per target: ``{"SMR1": "x,y,z"}``, ``["SMR1=x,y,z", ...]`` or
    ``[["SMR1", [x, y, z]], ...]`` -> ``(("SMR1", (x, y, z)), ...)``; None when empty."""
    if value is None or value == [] or value == {}:
        return None
    if isinstance(value, str):
        value = [value]
    if isinstance(value, dict):
        pairs = list(value.items())
    elif isinstance(value, (list, tuple)):
        pairs = []
        for item in value:
            if isinstance(item, str) and "=" in item:
                pairs.append(tuple(item.split("=", 1)))
            elif isinstance(item, (list, tuple)) and len(item) == 2:
                pairs.append(tuple(item))
            else:
                raise SpecError(f"{name}: expected NAME=X,Y,Z per target, got {_short(item)}")
    else:
        raise SpecError(f"{name}: expected tool points per target (NAME=X,Y,Z), got {_short(value)}")
    out = []
    for target, point in pairs:
        target = str(target).strip()
        if not target or len(target) > MAX_TARGET_NAME:
            raise SpecError(f"{name}: a target name must have 1 to {MAX_TARGET_NAME} characters, got {_short(target)}")
        if target in dict(out):
            raise SpecError(f"{name}: target {target!r} is given twice")
        out.append((target, parse_triple(f"{name}.{target}", point)))
    return tuple(out)


def parse_orientation_weight(name: str, value, default="auto") -> float | str:
    """``'auto'`` (also None) or a weight in mm per degree, > 0 and at most 10,000."""
    if value is None or value == "auto":
        return "auto"
    number = _positive(value, MAX_ORIENTATION_WEIGHT)
    if number is None:
        raise SpecError(f"{name}: expected 'auto' or mm per degree (> 0, at most {MAX_ORIENTATION_WEIGHT:g}), "
                        f"got {_short(value)}")
    return number


_FIELD_PARSERS = {"tuple | None": lambda name, value, default: parse_triple(name, value),
                  "bool": _flag}
_NAMED_PARSERS = {"tools": parse_tools, "orientation_weight": parse_orientation_weight}


@dataclass(frozen=True)
class Split:
    """``seed`` draws the split and seeds the method; ``test_fraction`` (None: 0.2, or the file's
    split column) is the held-out share of a random split."""

    seed: int = 0
    test_fraction: float | None = None

    @classmethod
    def parse(cls, data: dict) -> "Split":
        _no_extra("split", data, cls)
        seed = data.get("seed", 0)
        if seed is None:
            seed = 0
        if isinstance(seed, str) and seed.strip().isdigit():
            seed = int(seed)
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
            raise SpecError(f"seed: expected an int in [0, {MAX_SEED}], got {_short(seed)}")
        fraction = data.get("test_fraction")
        if fraction is not None:
            try:
                fraction = float(fraction) if not isinstance(fraction, bool) else None
            except (TypeError, ValueError):
                fraction = None
            if fraction is None or not 0.0 <= fraction <= MAX_TEST_FRACTION:
                raise SpecError(f"test_fraction: expected a number in [0, {MAX_TEST_FRACTION}], "
                                f"got {_short(data.get('test_fraction'))}")
        return cls(seed=seed, test_fraction=fraction)

    def fraction_for(self, has_split_column: bool) -> float:
        """The fraction a random split uses; refuses one given for a file with a split column."""
        if has_split_column and self.test_fraction is not None:
            raise SpecError("test_fraction: the data has a split column, which fixes the test rows; "
                            "leave test_fraction out (or remove the column)")
        return DEFAULT_TEST_FRACTION if self.test_fraction is None else self.test_fraction


@dataclass(frozen=True)
class Method:
    """A method key and its options, checked against the method's declared constraints."""

    key: str = "lm"
    options: dict = field(default_factory=dict)

    @classmethod
    def parse(cls, data: dict) -> "Method":
        _no_extra("method", data, cls)
        key = data.get("key", "lm")
        if not isinstance(key, str) or key not in algorithm_keys():
            raise SpecError(f"algorithm: unknown {_short(key)}; known: {', '.join(algorithm_keys())}")
        options = {} if data.get("options") is None else data["options"]
        try:
            options = check_options(key, options)
        except OptionError as exc:
            raise SpecError(str(exc)) from None
        return cls(key=key, options=options)


MAX_NOISE_MM = 1e3


def parse_noise(name: str, value) -> float | str:
    """``'auto'`` (also for None, the default), ``'off'`` or a reading noise in mm (a positive
    finite number, at most 1000)."""
    if value is None:
        return "auto"
    if value in ("auto", "off"):
        return value
    number = _positive(value, MAX_NOISE_MM)
    if number is None:
        raise SpecError(f"{name}: expected a reading noise in mm (> 0, at most {MAX_NOISE_MM:g}), "
                        f"'auto' or 'off', got {_short(value)}")
    return number


@dataclass(frozen=True)
class Identify:
    """Which parameters are identified. ``drop_near_degenerate``: a noise (mm) or ``'auto'``
    (default: the residual of a first fit) drops, besides the exact dependencies, the parameters
    whose sd at that noise would exceed their typical error (:mod:`identifiability`); ``'off'``
    drops only exact dependencies."""

    drop_near_degenerate: float | str = "auto"

    @classmethod
    def parse(cls, data: dict) -> "Identify":
        _no_extra("identify", data, cls)
        return cls(parse_noise("drop_near_degenerate", data.get("drop_near_degenerate")))


def _limit(name: str, value, default: float, high: float) -> float:
    if value is None:
        return default
    number = None if isinstance(value, bool) else value
    try:
        number = float(number)
    except (TypeError, ValueError):
        number = None
    if number is None or not (math.isfinite(number) and 0 < number <= high):
        raise SpecError(f"{name}: expected a number in (0, {high:g}], got {_short(value)}")
    return number


@dataclass(frozen=True)
class Checks:
    """Plausibility of the estimates (:mod:`calib_core.analysis.plausibility`): a kinematic parameter
    whose change from the data sheet exceeds ``max_change_mm`` / ``max_change_deg``, or whose sd
    does, and a setup value that moves more than ``max_guess_change_mm`` from the user's guess,
    make the run "succeeded with warnings"."""

    max_change_mm: float = 5.0
    max_change_deg: float = 1.0
    max_guess_change_mm: float = 25.0

    @classmethod
    def parse(cls, data: dict) -> "Checks":
        _no_extra("checks", data, cls)
        return cls(_limit("max_change_mm", data.get("max_change_mm"), cls.max_change_mm, 1e4),
                   _limit("max_change_deg", data.get("max_change_deg"), cls.max_change_deg, 180.0),
                   _limit("max_guess_change_mm", data.get("max_guess_change_mm"), cls.max_guess_change_mm, 1e5))


@dataclass(frozen=True)
class RunSpec:
    """What one run is: ``setup`` + ``split`` + ``method`` + ``identify`` + ``checks``; JSON round
    trip with ``to_dict``."""

    setup: Setup = field(default_factory=Setup)
    split: Split = field(default_factory=Split)
    method: Method = field(default_factory=Method)
    identify: Identify = field(default_factory=Identify)
    checks: Checks = field(default_factory=Checks)

    @classmethod
    def parse(cls, data: dict) -> "RunSpec":
        """From ``{"setup": {...}, "split": {...}, "method": {"key", "options"}, "identify": {...},
        "checks": {...}}`` (all optional)."""
        if not isinstance(data, dict):
            raise SpecError(f"spec: expected an object, got {_short(data)}")
        _no_extra("spec", data, cls)
        parts = {}
        for name, part in (("setup", Setup), ("split", Split), ("method", Method), ("identify", Identify),
                           ("checks", Checks)):
            value = {} if data.get(name) is None else data[name]
            if not isinstance(value, dict):
                raise SpecError(f"{name}: expected an object, got {_short(value)}")
            parts[name] = part.parse(value)
        return cls(**parts)

    def check(self) -> None:
        """The checks of :meth:`parse` on a spec built in code: SpecError naming the setup, split
        or identify field (the method's options are checked when the calibrator is made)."""
        Setup.parse(asdict(self.setup))
        Split.parse({"seed": int(self.split.seed), "test_fraction": self.split.test_fraction})
        Identify.parse(asdict(self.identify))

    def with_method(self, key: str, options: dict | None = None) -> "RunSpec":
        """The same run with method ``key`` and its ``options`` (the calibrator checks them)."""
        return replace(self, method=Method(key, dict(options or {})))

    def to_dict(self) -> dict:
        out = asdict(self)
        for key in ("anchor", "tool"):
            if out["setup"][key] is not None:
                out["setup"][key] = list(out["setup"][key])
        if out["setup"]["tools"] is not None:
            out["setup"]["tools"] = {target: list(point) for target, point in out["setup"]["tools"]}
        return out


def _no_extra(where: str, data: dict, cls) -> None:
    if not isinstance(data, dict):
        raise SpecError(f"{where}: expected an object, got {_short(data)}")
    extra = sorted(set(data) - set(cls.__dataclass_fields__))
    if extra:
        raise SpecError(f"{where}: unknown field(s) {extra}; known: {list(cls.__dataclass_fields__)}")

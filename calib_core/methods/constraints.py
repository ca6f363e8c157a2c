"""Typed, bounded option constraints (the scikit-learn ``_parameter_constraints`` idea).

Each method declares ``_parameter_constraints = {option: [constraint, ...]}``; a value is valid
when it satisfies any one of the list (``None`` in the list allows None). The constraints are
checked once, at the edge (the CLI, ``POST /jobs``), by
:func:`calib_core.methods.base.check_options`; they also describe the option in ``/algorithms``.
Bounds are what the method can run in bounded time and memory, not what is sensible to tune.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Integral, Real

from calib_core.methods.registry import algorithm_keys, calibrator_class


class OptionError(ValueError):
    """A bad method option; ``str`` starts with ``options.<name>``."""


def _is_int(value) -> bool:
    return isinstance(value, Integral) and not isinstance(value, bool)


def _is_real(value) -> bool:
    return isinstance(value, Real) and not isinstance(value, bool)


@dataclass(frozen=True)
class Interval:
    """A number of ``type`` (``int`` or ``float``) in a range; ``closed`` names the closed ends.

    A float interval also takes ints (``1`` for ``1.0``); an int interval takes no floats.
    """

    type: type
    low: float | None
    high: float | None
    closed: str = "both"          # 'both', 'left', 'right', 'neither'

    def accepts(self, value) -> bool:
        if self.type is int and not _is_int(value):
            return False
        if self.type is float and not (_is_real(value) and math.isfinite(value)):
            return False
        if self.low is not None and (value < self.low or (value == self.low and self.closed in ("right", "neither"))):
            return False
        if self.high is not None and (value > self.high or (value == self.high and self.closed in ("left", "neither"))):
            return False
        return True

    def describe(self) -> str:
        left = "[" if self.closed in ("both", "left") else "("
        right = "]" if self.closed in ("both", "right") else ")"
        low = "-inf" if self.low is None else f"{self.low:g}"
        high = "inf" if self.high is None else f"{self.high:g}"
        return f"{'an int' if self.type is int else 'a number'} in {left}{low}, {high}{right}"

    def schema(self) -> dict:
        return {"type": "int" if self.type is int else "float", "min": self.low, "max": self.high,
                "closed": self.closed}


@dataclass(frozen=True)
class Choice:
    """One of a fixed set of values (strings, usually)."""

    values: tuple

    def accepts(self, value) -> bool:
        return isinstance(value, (str, bool, type(None))) and value in self.values and \
            any(type(value) is type(v) for v in self.values)

    def describe(self) -> str:
        return "one of " + ", ".join(repr(v) for v in self.values)

    def schema(self) -> dict:
        return {"type": "choice", "choices": list(self.values)}


@dataclass(frozen=True)
class Boolean:
    def accepts(self, value) -> bool:
        return isinstance(value, bool)

    def describe(self) -> str:
        return "true or false"

    def schema(self) -> dict:
        return {"type": "bool"}


@dataclass(frozen=True)
class Sequence:
    """A list (or tuple) of ``min_len..max_len`` items, each satisfying ``item``."""

    item: Interval | Choice
    min_len: int
    max_len: int

    def accepts(self, value) -> bool:
        return isinstance(value, (list, tuple)) and self.min_len <= len(value) <= self.max_len and \
            all(self.item.accepts(v) for v in value)

    def describe(self) -> str:
        return f"a list of {self.min_len} to {self.max_len} items, each {self.item.describe()}"

    def schema(self) -> dict:
        return {"type": "list", "min_len": self.min_len, "max_len": self.max_len, "item": self.item.schema()}


@dataclass(frozen=True)
class MethodOptions:
    """A dict of another method's options (a stage's, or per method for an ensemble).

    ``method`` fixes the method (``'ga'``); None means a dict keyed by method, each value
    checked against that method's constraints. ``aliases`` adds keys that name a method under
    another name (an ensemble's variants: ``(("phys3", "phys"),)``); ``exclude`` refuses keys.
    """

    method: str | None = None
    aliases: tuple = ()
    exclude: tuple = ()

    def accepts(self, value) -> bool:
        return isinstance(value, dict)

    def _keys(self) -> dict:
        keys = {k: k for k in algorithm_keys()} | dict(self.aliases)
        return {name: key for name, key in keys.items() if name not in self.exclude}

    def check(self, label: str, value: dict) -> dict:
        if self.method is not None:
            return check_options(self.method, value, prefix=label)
        keys = self._keys()
        out = {}
        for name, options in value.items():
            if name not in keys:
                raise OptionError(f"{label}: unknown method {name!r}; known: {', '.join(keys)}")
            if not isinstance(options, dict):
                raise OptionError(f"{label}.{name}: expected an object of {keys[name]}'s options")
            out[name] = check_options(keys[name], options, prefix=f"{label}.{name}")
        return out

    def describe(self) -> str:
        return f"an object of {self.method}'s options" if self.method else \
            "an object {method key: {option: value}}"

    def schema(self) -> dict:
        return {"type": "options", "method": self.method}


@dataclass(frozen=True)
class Members:
    """A list of ``min_len..max_len`` distinct ensemble members: each a method key or a named
    variant (``variants``), optionally ``"@p"`` on another parameterisation p (one of
    ``parameterisations``), or ``"a+b"``, compensator b (one of ``compensators``) on member a."""

    variants: tuple = ()
    compensators: tuple = ()
    exclude: tuple = ()
    min_len: int = 1
    max_len: int = 16
    parameterisations: tuple = ()

    def _member(self, name) -> bool:
        if not isinstance(name, str):
            return False
        base, plus, comp = name.partition("+")
        base, at, parameterisation = base.partition("@")
        bases = [k for k in (*algorithm_keys(), *self.variants) if k not in self.exclude]
        return base in bases and (not plus or comp in self.compensators) and \
            (not at or parameterisation in self.parameterisations)

    def accepts(self, value) -> bool:
        return isinstance(value, (list, tuple)) and self.min_len <= len(value) <= self.max_len and \
            all(self._member(v) for v in value) and len(set(value)) == len(value)

    def describe(self) -> str:
        bases = [k for k in (*algorithm_keys(), *self.variants) if k not in self.exclude]
        on = f", optionally 'a@p' with p one of {', '.join(self.parameterisations)}" if self.parameterisations else ""
        return (f"a list of {self.min_len} to {self.max_len} distinct members, each one of "
                f"{', '.join(bases)}{on} or 'a+b' with b one of {', '.join(self.compensators)}")

    def schema(self) -> dict:
        return {"type": "members", "min_len": self.min_len, "max_len": self.max_len,
                "variants": list(self.variants), "compensators": list(self.compensators)}


@dataclass(frozen=True)
class Methods:
    """A list of method keys (an ensemble's rounds), ``min_len..max_len`` long."""

    min_len: int = 1
    max_len: int = 32
    exclude: tuple = ()

    def accepts(self, value) -> bool:
        return isinstance(value, (list, tuple)) and self.min_len <= len(value) <= self.max_len and \
            all(isinstance(v, str) and v in algorithm_keys() and v not in self.exclude for v in value)

    def describe(self) -> str:
        known = [k for k in algorithm_keys() if k not in self.exclude]
        return f"a list of {self.min_len} to {self.max_len} method keys from {', '.join(known)}"

    def schema(self) -> dict:
        return {"type": "methods", "min_len": self.min_len, "max_len": self.max_len}


def describe(constraints: list) -> str:
    """``'an int in [1, 10000]'``, ``'None or an int in [4, 5000]'``."""
    parts = ["None" if c is None else c.describe() for c in constraints]
    return " or ".join(parts)


def check_value(label: str, value, constraints: list):
    """The value (nested options checked) or OptionError naming the option (``label``, e.g.
    ``options.max_iter``) and what is allowed."""
    for c in constraints:
        if c is None:
            if value is None:
                return None
        elif c.accepts(value):
            return c.check(label, value) if isinstance(c, MethodOptions) else value
    shown = repr(value)
    if len(shown) > 60:
        shown = shown[:57] + "..."
    raise OptionError(f"{label}: expected {describe(constraints)}, got {shown}")


def check_options(method, options: dict, prefix: str = "options") -> dict:
    """A copy of ``options`` checked against the method's declared constraints.

    ``method`` is a key or a Calibrator class. Raises OptionError naming the option and the
    allowed values: ``"options.max_iter: expected an int in [1, 100000], got 'many'"``.
    An option whose method declares no constraint is refused (the contract requires one).
    """
    cls = calibrator_class(method) if isinstance(method, str) else method
    if not isinstance(options, dict):
        raise OptionError(f"{prefix}: expected an object of {cls.key}'s options")
    if "random_state" in options:
        raise OptionError(f"{prefix}.random_state: the run's 'seed' sets it")
    constraints = cls.option_constraints_for(options)
    names = cls.option_names()
    unknown = sorted(set(options) - set(names) - set(constraints))
    if unknown:
        raise OptionError(f"{prefix}: unknown option(s) {unknown} for {cls.key}; known: {names}")
    out = {}
    for name, value in options.items():
        if name not in constraints:
            raise OptionError(f"{prefix}.{name}: {cls.key} declares no constraint for this option")
        out[name] = check_value(f"{prefix}.{name}", value, constraints[name])
    return out

"""What the three robot languages share: targets read from a program, errors naming the line,
campaign options, and the text scanning helpers (comments and strings masked, line numbers,
number formatting).

A language module (``rapid``, ``urscript``, ``krl``) provides

``parse(text) -> ParsedProgram``
    the Cartesian targets it would filter, each with its pose in the program's frame (mm, 4x4),
    the configuration data it carries and where its numbers are in the text;
``rewrite(parsed, frames) -> str``
    the same text with each target's numbers replaced by ``frames`` (N, 4, 4) mm, every other
    byte unchanged;
``branch(target, n_joints)``
    the inverse-kinematics branch its configuration data asks for (or None);
``configuration(joints, flags)``
    the configuration data a controller would write for joints (nj,) rad;
``read_joint_moves(text) -> ndarray (M, nj) deg``
    the joint targets of its joint moves in program order (to check a written campaign);
``write_campaign(moves, options) -> str``
    a measurement campaign of joint moves.
"""
from __future__ import annotations

import bisect
import re
from dataclasses import dataclass, field

import numpy as np

NUMBER = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[Ee][+-]?\d+)?"
# A joint this close to a quadrant or sign boundary still counts as on the written side: the
# boundaries are cuts through one branch, and a compensation moves joints by tenths of a degree
# (the turns and flips that configuration data tells apart are 90 deg or more away).
BOUNDARY_TOLERANCE = np.radians(5.0)
NUMBER_RE = re.compile(rf"^\s*({NUMBER})\s*$")


class ProgramError(ValueError):
    """A program that cannot be read or written; the message names the line."""

    def __init__(self, reason: str, line: int | None = None):
        self.reason, self.line = reason, line
        super().__init__(f"line {line}: {reason}" if line else reason)


@dataclass
class ProgramTarget:
    """One Cartesian target of a program.

    Attributes
    ----------
    index : int
        1-based, in file order.
    name : str or None
        Declared name (``p10``, ``path{2}``, ``XP1``, ``home``), None for an inline target.
    line : int
        1-based line where its literal starts.
    kind : str
        ``declared`` (a robtarget / E6POS / POS / FRAME declaration), ``inline`` (written in a
        motion instruction) or ``assigned`` (a variable assignment).
    frame : ndarray (4, 4) mm
        The pose in the program's frame, as the program means it.
    config : tuple or None
        The configuration data as written (ABB ``(cf1, cf4, cf6, cfx)``, KUKA ``(S, T)``).
    spans : list of (start, end)
        Where the numbers a rewrite replaces are in the text (language-specific order).
    """

    index: int
    name: str | None
    line: int
    kind: str
    frame: np.ndarray
    config: tuple | None = None
    spans: list = field(default_factory=list, repr=False)


@dataclass
class ParsedProgram:
    """A program's text, its Cartesian targets and what was seen but is not filtered.

    Attributes
    ----------
    notes : list of (line, text)
        E.g. an ``Offs(...)`` target (relative to another one, filtered through it), a partial
        KRL aggregate, a URScript pose that is not a literal.
    """

    language: str
    text: str
    targets: list
    notes: list = field(default_factory=list)


@dataclass
class CampaignMove:
    """One joint move of a campaign.

    Attributes
    ----------
    name : str
        Identifier of the joint target (declared once, reused by moves of the same target).
    joints : ndarray (nj,) deg
    comment : str
        What the tracker reading is (``pose 3 (row 3)``, ``ISO 9283 cycle 2, P5``).
    measure : bool
        A measurement pose (dwell after it) rather than an approach.
    """

    name: str
    joints: np.ndarray
    comment: str
    measure: bool = True


@dataclass
class CampaignOptions:
    """How a campaign program moves.

    Attributes
    ----------
    speed : str or None
        RAPID: a speeddata name (default ``v100``); URScript: joint speed in deg/s (default 30);
        KRL: percent of the axes' maximum speed (default 20).
    dwell : float
        Seconds to wait at each measurement pose for the tracker reading.
    tool, wobj : str or None
        RAPID tooldata and wobjdata names (``tool0``, ``wobj0``); KRL ``$TOOL`` and ``$BASE``
        values (``TOOL_DATA[1]``, ``BASE_DATA[2]``; default ``$NULLFRAME``). URScript's joint
        moves do not depend on them: they are written in the header comment.
    name : str
        Module / program / function name.
    source : str
        What the campaign came from (header comment).
    """

    speed: str | None = None
    dwell: float = 2.0
    tool: str | None = None
    wobj: str | None = None
    name: str = "ArmCalCampaign"
    source: str = ""


IDENTIFIER = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,23}$")


def campaign_speed(value: str | None, default: float, top: float, what: str) -> float:
    """A campaign's speed option as a number in (0, top], ``default`` when not given; ValueError
    saying what the language takes."""
    try:
        speed = float(value) if value is not None else default
    except ValueError:
        speed = float("nan")
    if not (np.isfinite(speed) and 0 < speed <= top):
        raise ValueError(f"speed: {what} in (0, {top:g}], got {value!r}")
    return speed


def check_identifier(value: str, what: str) -> str:
    """A name usable in all three languages (letter, then letters, digits, '_'; 24 at most)."""
    if not IDENTIFIER.match(value or ""):
        raise ValueError(f"{what}: expected a letter then letters, digits or '_' (24 at most), got {value!r}")
    return value


class Lines:
    """Line numbers of character offsets in one text."""

    def __init__(self, text: str):
        self.starts = [0] + [m.end() for m in re.finditer(r"\r\n|\r|\n", text)]

    def __call__(self, offset: int) -> int:
        return bisect.bisect_right(self.starts, offset)


def mask(text: str, pattern: re.Pattern) -> str:
    """``text`` with every match of ``pattern`` (comments, strings) blanked, line breaks kept,
    so that offsets and line numbers stay those of the original."""
    def blank(m):
        return re.sub(r"[^\r\n]", " ", m.group(0))
    return pattern.sub(blank, text)


def number(text: str, what: str, line: int) -> float:
    """A numeric literal, else ProgramError naming the line."""
    m = NUMBER_RE.match(text)
    if m is None:
        raise ProgramError(f"{what}: expected a number, got {text.strip()!r}", line)
    value = float(m.group(1))
    if not np.isfinite(value):
        raise ProgramError(f"{what}: must be a finite number, got {text.strip()!r}", line)
    return value


def fmt(value: float, decimals: int) -> str:
    """``value`` with ``decimals`` decimals, without a negative zero."""
    text = f"{value:.{decimals}f}"
    return text[1:] if text.startswith("-") and float(text) == 0.0 else text


def matching(masked: str, start: int, open_: str, close: str, line: int) -> int:
    """Offset just after the bracket that closes the one at ``start``, else ProgramError."""
    depth = 0
    for k in range(start, len(masked)):
        c = masked[k]
        if c == open_:
            depth += 1
        elif c == close:
            depth -= 1
            if depth == 0:
                return k + 1
    raise ProgramError(f"'{open_}' is never closed", line)


def split_top(masked: str, start: int, end: int, sep: str = ",", pairs: str = "[](){}") -> list[tuple[int, int]]:
    """Spans of the items between ``start`` and ``end`` separated by ``sep`` at bracket depth 0."""
    opens, closes = pairs[0::2], pairs[1::2]
    items, depth, begin = [], 0, start
    for k in range(start, end):
        c = masked[k]
        if c in opens:
            depth += 1
        elif c in closes:
            depth -= 1
        elif c == sep and depth == 0:
            items.append((begin, k))
            begin = k + 1
    items.append((begin, end))
    return items


def replace_spans(text: str, replacements: list[tuple[int, int, str]]) -> str:
    """``text`` with each ``(start, end, new)`` span replaced (spans must not overlap)."""
    out, last = [], 0
    for start, end, new in sorted(replacements):
        if start < last:
            raise ValueError("overlapping spans")
        out.append(text[last:start])
        out.append(new)
        last = end
    out.append(text[last:])
    return "".join(out)


__all__ = ["ProgramError", "ProgramTarget", "ParsedProgram", "CampaignMove", "CampaignOptions", "Lines",
           "mask", "number", "fmt", "matching", "split_top", "replace_spans", "check_identifier", "campaign_speed", "NUMBER",
           "BOUNDARY_TOLERANCE"]

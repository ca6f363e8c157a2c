"""Universal Robots URScript: pose literals in, movej campaigns out.

Targets read: ``p[x, y, z, rx, ry, rz]`` (m; rotation vector in rad, base frame) written as the
pose argument of ``movel``, ``movej``, ``movep`` (the first argument) or ``movec`` (the first
two), and ``name = p[...]`` (also ``global`` / ``local``) for a name that such a call moves to.
A literal may run over several lines inside its brackets; ``#`` starts a comment. A pose that is
not a literal (``pose_trans(...)``, a name never set to one) is left as it is, with a note; a
``p[...]`` anywhere else (``set_tcp``, an offset for ``pose_add``) is not a target.

URScript carries no configuration: the controller resolves ``movej(p[...])`` with the solution
nearest its current joints, and ``movel`` stays on the branch it is on. The filter does the same
in program order (each target's reference is the one before it).

Campaigns: ``def name(): ... end`` with ``movej([q1, ..., q6], a=, v=)`` (rad) and
``sleep(dwell)`` at each measurement pose.
"""
from __future__ import annotations

import re

import numpy as np
from scipy.spatial.transform import Rotation

from calib_core.models.frames import make_frames
from calib_core.robot.programs.base import (CampaignMove, CampaignOptions, Lines, ParsedProgram,
    ProgramError, ProgramTarget, campaign_speed, check_identifier, fmt, mask, matching, number,
    replace_spans, split_top)

KEY = "urscript"
TITLE = "Universal Robots URScript"
EXTENSIONS = (".script", ".urscript", ".txt")
SUFFIX = ".script"

_HIDE = re.compile(r'"(?:[^"\\\r\n]|\\.)*"|\'(?:[^\'\\\r\n]|\\.)*\'|#[^\r\n]*')
_MOVE = re.compile(r"\b(movel|movej|movep|movec)\s*\(")
_POSE = re.compile(r"p\s*\[")
_NAME = re.compile(r"[A-Za-z_]\w*$")
_DEFAULT_SPEED = 30.0          # deg/s


def _literal(text, masked, start, lines, what) -> tuple[np.ndarray, list]:
    """The six numbers of the ``p[...]`` at ``start`` (m, rad) and their spans."""
    k = masked.index("[", start)
    close = matching(masked, k, "[", "]", lines(k))
    spans = []
    for a, b in split_top(masked, k + 1, close - 1):
        s = masked[a:b]
        a2 = a + len(s) - len(s.lstrip())
        spans.append((a2, a + len(s.rstrip())))
    if len(spans) != 6:
        raise ProgramError(f"{what}: expected p[x, y, z, rx, ry, rz] (6 numbers), got {len(spans)}", lines(k))
    values = np.array([number(text[a:b], what, lines(a)) for a, b in spans])
    return values, spans


def _frame(values: np.ndarray) -> np.ndarray:
    return make_frames(Rotation.from_rotvec(values[3:]).as_matrix(), 1000.0 * values[:3])


def _calls(masked: str, lines: Lines):
    """(name, arg spans) of every move call."""
    for m in _MOVE.finditer(masked):
        open_ = m.end() - 1
        close = matching(masked, open_, "(", ")", lines(open_))
        args = [(a, b) for a, b in split_top(masked, open_ + 1, close - 1)
                if "=" not in re.sub(r"[\[(].*", "", masked[a:b])]
        yield m.group(1), m.start(), args


def parse(text: str) -> ParsedProgram:
    """The Cartesian targets of a URScript (see the module docstring); ProgramError names the line."""
    masked = mask(text, _HIDE)
    lines = Lines(text)
    found, notes, names = [], [], {}
    for call, at, args in _calls(masked, lines):
        for a, b in args[:2 if call == "movec" else 1]:
            arg = masked[a:b].strip()
            start = a + len(masked[a:b]) - len(masked[a:b].lstrip())
            if _POSE.match(arg):
                values, spans = _literal(text, masked, start, lines, f"{call} pose")
                found.append((start, None, "inline", values, spans))
            elif _NAME.match(arg):
                names.setdefault(arg, lines(start))
            elif not arg.startswith("["):
                notes.append((lines(start), f"{call}({arg[:40]}): not a pose literal, left as it is"))
    assigned = set()
    for name, line in names.items():
        pattern = re.compile(rf"(?m)^[ \t]*(?:global[ \t]+|local[ \t]+)?{re.escape(name)}[ \t]*=[ \t]*")
        for m in pattern.finditer(masked):
            if _POSE.match(masked, m.end()):
                values, spans = _literal(text, masked, m.end(), lines, f"pose {name}")
                found.append((m.end(), name, "assigned", values, spans))
                assigned.add(name)
        if name not in assigned:
            notes.append((line, f"{name}: moved to but never set to a pose literal here, left as it is"))
    found.sort(key=lambda f: f[0])
    targets = [ProgramTarget(i + 1, name, lines(start), kind, _frame(values), None, spans)
               for i, (start, name, kind, values, spans) in enumerate(found)]
    return ParsedProgram(KEY, text, targets, notes)


def _nearest_rotvec(R: np.ndarray, old: np.ndarray) -> np.ndarray:
    """The rotation vector of R nearest to ``old`` among its equivalent forms (angle or angle - 2 pi)."""
    r = Rotation.from_matrix(R).as_rotvec()
    angle = np.linalg.norm(r)
    options = [r] if angle < 1e-12 else [r, r * (1.0 - 2.0 * np.pi / angle)]
    if angle > np.pi - 1e-6:         # at a half turn, v and -v are the same rotation
        options.append(-r)
    return min(options, key=lambda v: np.linalg.norm(v - old))


def rewrite(parsed: ParsedProgram, frames: np.ndarray) -> str:
    """The script with each target's six numbers set from ``frames`` (N, 4, 4) mm: m with 7
    decimals, the rotation vector (rad, 7 decimals) in the form nearest the one written."""
    text = parsed.text
    reps = []
    for t, T in zip(parsed.targets, frames):
        old = np.array([float(text[a:b]) for a, b in t.spans[3:6]])
        values = [fmt(v / 1000.0, 7) for v in T[:3, 3]] + [fmt(v, 7) for v in _nearest_rotvec(T[:3, :3], old)]
        reps += [(a, b, v) for (a, b), v in zip(t.spans, values)]
    return replace_spans(text, reps)


def configuration(joints, flags):
    """URScript writes no configuration."""
    return None


def branch(target: ProgramTarget, n_joints: int):
    """No configuration data: the nearest solution (see the module docstring)."""
    return None


def read_joint_moves(text: str) -> np.ndarray:
    """Joint targets (M, nj) deg of ``movej([...])`` calls (rad in the script), in order."""
    masked = mask(text, _HIDE)
    lines = Lines(text)
    moves = []
    for call, at, args in _calls(masked, lines):
        if call != "movej" or not args:
            continue
        a, b = args[0]
        arg = masked[a:b].strip()
        if not arg.startswith("["):
            continue
        k = masked.index("[", a)
        close = matching(masked, k, "[", "]", lines(k))
        values = [number(text[x:y], "movej joints", lines(x)) for x, y in split_top(masked, k + 1, close - 1)]
        moves.append(np.degrees(values))
    return np.array(moves).reshape(len(moves), -1)


def write_campaign(moves: list[CampaignMove], options: CampaignOptions) -> str:
    """A URScript function of movej moves (see the module docstring)."""
    check_identifier(options.name, "name")
    speed = campaign_speed(options.speed, _DEFAULT_SPEED, 360.0, "URScript takes a joint speed in deg/s")
    v = np.radians(speed)
    n = sum(mv.measure for mv in moves)
    out = [f"def {options.name}():",
           f"  # ArmCal measurement campaign (armcal program --format urscript){': ' + options.source if options.source else ''}",
           f"  # {n} measurement poses; joints in rad. The comment before each move names the",
           f"  # pose the tracker reading after it belongs to. Dwell {options.dwell:g} s, joint speed {speed:g} deg/s.",
           f"  # tool {options.tool or '(the active TCP)'}, base {options.wobj or 'base'}: joint moves do not depend on them."]
    for mv in moves:
        out.append(f"  # {mv.comment}")
        out.append(f"  movej([{', '.join(fmt(x, 9) for x in np.radians(mv.joints))}], a={fmt(2 * v, 4)}, v={fmt(v, 4)})")
        if mv.measure and options.dwell > 0:
            out.append(f"  sleep({options.dwell:g})")
    out += ["end", ""]
    return "\n".join(out)


__all__ = ["parse", "rewrite", "configuration", "branch", "read_joint_moves", "write_campaign", "KEY", "EXTENSIONS"]

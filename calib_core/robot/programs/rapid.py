"""ABB RAPID: robtargets in, MoveAbsJ campaigns out.

Targets read: every ``robtarget`` declaration with a value (``CONST|PERS|VAR robtarget name :=
[...]``, also arrays ``name{n}``), and every robtarget literal written in an instruction (``MoveL
[[x,y,z],[q1,q2,q3,q4],[cf1,cf4,cf6,cfx],[e1,...,e6]], v100, fine, tool0;``). A robtarget is
``[trans (mm), rot (quaternion q1..q4 = w, x, y, z), robconf, extax]``; a statement may run over
several lines, ``!`` starts a comment, ``"..."`` is a string. ``Offs(p, dx, dy, dz)`` and
``RelTool(...)`` are offsets from a target: the target is filtered, the offset is kept (a note
says so). A rewrite replaces the seven numbers of trans and rot, nothing else: the robconf and
extax stay as written.

Configuration (``robconf = [cf1, cf4, cf6, cfx]``): cf1, cf4, cf6 are the quadrants of joints
1, 4, 6 (``floor(q / 90 deg)``: 0 for 0..90 deg, -1 for -90..0); cfx is ``4 * behind + 2 *
backward + (q5 < 0)`` with ``behind`` the shoulder and ``backward`` the elbow flag of
:mod:`calib_core.models.arm_configuration` (ABB's table: 0 front/forward/positive ... 7
behind/backward/negative).

Campaigns: ``CONST jointtarget`` declarations (degrees, external axes 9E+09) and ``MoveAbsJ
name\\NoEOffs, speed, fine, tool\\WObj:=wobj;`` then ``WaitTime dwell;`` at each measurement pose.
"""
from __future__ import annotations

import re

import numpy as np
from scipy.spatial.transform import Rotation

from calib_core.models.frames import make_frames
from calib_core.robot.programs.base import (BOUNDARY_TOLERANCE, CampaignMove, CampaignOptions, Lines,
    ParsedProgram, ProgramError, ProgramTarget, check_identifier, fmt, mask, matching, number, replace_spans,
    split_top)

KEY = "rapid"
TITLE = "ABB RAPID module"
EXTENSIONS = (".mod", ".modx", ".prg", ".sys", ".sysx")
SUFFIX = ".mod"

_HIDE = re.compile(r'"(?:[^"\r\n]|"")*"|![^\r\n]*')
_DECL = re.compile(r"\b(?:(?:LOCAL|TASK)\s+)?(CONST|PERS|VAR)\s+([A-Za-z]\w*)\s+([A-Za-z]\w*)\s*"
                   r"(\{[^}]*\})?\s*(:=)?", re.IGNORECASE)
_OFFSET = re.compile(r"\b(Offs|RelTool)\s*\(\s*([A-Za-z]\w*)", re.IGNORECASE)
_MOVE_ABSJ = re.compile(r"\bMoveAbsJ\b", re.IGNORECASE)
_DEFAULT_SPEED = "v100"
NINES = "9E+09"
QUADRANT = np.pi / 2


def _tree(masked: str, start: int, end: int, lines: Lines):
    """The aggregate between ``start`` ('[') and ``end`` (after ']') as nested lists of spans."""
    items = []
    for a, b in split_top(masked, start + 1, end - 1):
        s = masked[a:b]
        lead = len(s) - len(s.lstrip())
        a2, b2 = a + lead, a + len(s.rstrip())
        if a2 < b2 and masked[a2] == "[":
            close = matching(masked, a2, "[", "]", lines(a2))
            if close != b2:
                raise ProgramError(f"unexpected {masked[close:b2].strip()!r} after an aggregate", lines(close))
            items.append(_tree(masked, a2, close, lines))
        else:
            items.append((a2, b2))
    return items


def _is_robtarget(tree) -> bool:
    return (isinstance(tree, list) and len(tree) == 4 and all(isinstance(t, list) for t in tree)
            and [len(t) for t in tree] == [3, 4, 4, 6] and all(isinstance(x, tuple) for t in tree for x in t))


def _target(text, tree, lines, index, name, kind) -> ProgramTarget:
    what = f"robtarget {name}" if name else "inline robtarget"
    line = lines(tree[0][0][0])
    trans = np.array([number(text[a:b], f"{what} trans", lines(a)) for a, b in tree[0]])
    rot = np.array([number(text[a:b], f"{what} rot", lines(a)) for a, b in tree[1]])
    conf = [number(text[a:b], f"{what} robconf", lines(a)) for a, b in tree[2]]
    for a, b in tree[3]:
        number(text[a:b], f"{what} extax", lines(a))
    norm = np.linalg.norm(rot)
    if abs(norm - 1.0) > 1e-3:
        raise ProgramError(f"{what}: the quaternion {rot.tolist()} is not normalised (norm {norm:.6f})", line)
    if any(c != round(c) for c in conf):
        raise ProgramError(f"{what}: robconf must be integers, got {conf}", line)
    R = Rotation.from_quat(np.r_[rot[1:], rot[0]] / norm).as_matrix()
    return ProgramTarget(index, name, line, kind, make_frames(R, trans), tuple(int(c) for c in conf),
                         [*tree[0], *tree[1]])


def _flatten(tree):
    """Robtarget trees of a (possibly nested array) value, with their 1-based index paths."""
    if _is_robtarget(tree):
        return [((), tree)]
    if isinstance(tree, list) and tree and all(isinstance(t, list) for t in tree):
        parts = [_flatten(sub) for sub in tree]
        if any(p is None for p in parts):
            return None
        return [((i + 1, *path), t) for i, part in enumerate(parts) for path, t in part]
    return None


def _statement_end(masked: str, start: int, lines: Lines) -> int:
    depth, opened = 0, []
    for k in range(start, len(masked)):
        c = masked[k]
        if c in "[({":
            depth += 1
            opened.append(k)
        elif c in "])}":
            depth -= 1
            if depth < 0:           # a parameter of a routine: PROC p(VAR robtarget t)
                return k
            opened.pop()
        elif c == ";":
            if depth == 0:
                return k
            raise ProgramError(f"'{masked[opened[-1]]}' is never closed before the ';'", lines(opened[-1]))
    raise ProgramError("the declaration has no ';' at its end", lines(start))


def parse(text: str) -> ParsedProgram:
    """The robtargets of a RAPID module (see the module docstring); ProgramError names the line."""
    masked = mask(text, _HIDE)
    lines = Lines(text)
    targets, notes, taken = [], [], []
    for m in _DECL.finditer(masked):
        end = _statement_end(masked, m.end(), lines)
        taken.append((m.start(), end))
        if m.group(2).lower() != "robtarget" or not m.group(5):
            continue
        name = m.group(3)
        k = m.end() + len(masked[m.end():end]) - len(masked[m.end():end].lstrip())
        if k >= end or masked[k] != "[":
            raise ProgramError(f"robtarget {name}: expected a literal [[x,y,z],[q1,q2,q3,q4],[cf1,cf4,cf6,cfx],"
                               f"[e1,...,e6]], got {masked[k:end].strip()[:40]!r}", lines(k))
        close = matching(masked, k, "[", "]", lines(k))
        if masked[close:end].strip():
            raise ProgramError(f"robtarget {name}: unexpected {masked[close:end].strip()[:30]!r} before ';'",
                               lines(close))
        items = _flatten(_tree(masked, k, close, lines))
        if items is None:
            raise ProgramError(f"robtarget {name}: expected [[x,y,z],[q1,q2,q3,q4],[cf1,cf4,cf6,cfx],"
                               "[e1,...,e6]] (3, 4, 4 and 6 numbers)", lines(k))
        for path, tree in items:
            label = name + ("{" + ",".join(map(str, path)) + "}" if path else "")
            targets.append(_target(text, tree, lines, 0, label, "declared"))
    inside = lambda pos: any(a <= pos < b for a, b in taken)     # noqa: E731
    bracket = re.compile(r"[\[\]]")
    m = bracket.search(masked)
    while m:
        k = m.start()
        if m.group(0) == "]":
            raise ProgramError("a ']' closes nothing", lines(k))
        close = matching(masked, k, "[", "]", lines(k))
        if not inside(k):
            tree = _tree(masked, k, close, lines)
            if _is_robtarget(tree):
                targets.append(_target(text, tree, lines, 0, None, "inline"))
        m = bracket.search(masked, close)
    for m in _OFFSET.finditer(masked):
        notes.append((lines(m.start()), f"{m.group(1)}({m.group(2)}, ...) is an offset from {m.group(2)}: "
                                        f"it moves with {m.group(2)}'s correction, the offset itself is kept"))
    targets.sort(key=lambda t: t.spans[0][0])
    for i, t in enumerate(targets):
        t.index = i + 1
    return ParsedProgram(KEY, text, targets, notes)


def rewrite(parsed: ParsedProgram, frames: np.ndarray) -> str:
    """The program with each target's trans (mm, 3 decimals) and rot (7 decimals) set from
    ``frames`` (N, 4, 4) mm; the quaternion keeps the sign of the one written."""
    text = parsed.text
    reps = []
    for t, T in zip(parsed.targets, frames):
        x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
        quat = np.array([w, x, y, z])
        old = np.array([float(text[a:b]) for a, b in t.spans[3:7]])
        if quat @ old < 0:
            quat = -quat
        values = [fmt(v, 3) for v in T[:3, 3]] + [fmt(v, 7) for v in quat]
        reps += [(a, b, v) for (a, b), v in zip(t.spans, values)]
    return replace_spans(text, reps)


def configuration(joints: np.ndarray, flags: np.ndarray) -> tuple:
    """``(cf1, cf4, cf6, cfx)`` of joints (nj,) rad with shoulder and elbow flags (2,)."""
    q = np.asarray(joints, dtype=float)
    cf = [int(np.floor(q[j] / QUADRANT + 1e-12)) for j in (0, 3, 5)]
    return (*cf, int(4 * flags[0] + 2 * flags[1] + (q[4] < 0)))


def branch(target: ProgramTarget, n_joints: int):
    """Wanted flags (2,) and joint intervals (nj,), (nj,) rad of a target's robconf (each quadrant
    and joint 5's sign widened by :data:`base.BOUNDARY_TOLERANCE`)."""
    cf1, cf4, cf6, cfx = target.config
    if not 0 <= cfx <= 7:
        raise ProgramError(f"robtarget {target.name or '(inline)'}: cfx must be 0-7, got {cfx}", target.line)
    lower, upper = np.full(n_joints, -np.inf), np.full(n_joints, np.inf)
    tol = BOUNDARY_TOLERANCE
    for j, cf in ((0, cf1), (3, cf4), (5, cf6)):
        lower[j], upper[j] = cf * QUADRANT - tol, (cf + 1) * QUADRANT + tol
    if cfx & 1:
        upper[4] = tol
    else:
        lower[4] = -tol
    return np.array([(cfx >> 2) & 1, (cfx >> 1) & 1]), lower, upper


def read_joint_moves(text: str) -> np.ndarray:
    """Joint targets (M, nj) deg of the MoveAbsJ instructions, in program order."""
    masked = mask(text, _HIDE)
    lines = Lines(text)
    named = {}
    for m in _DECL.finditer(masked):
        if m.group(2).lower() == "jointtarget" and m.group(5):
            k = masked.index("[", m.end())
            named[m.group(3).lower()] = _joint_values(text, masked, k, lines, m.group(3))
    moves = []
    for m in _MOVE_ABSJ.finditer(masked):
        rest = re.sub(r"^\s*\\Conc\s*,", lambda c: " " * len(c.group(0)), masked[m.end():], flags=re.IGNORECASE)
        arg = rest.lstrip()
        k = m.end() + len(rest) - len(arg)
        if arg.startswith("["):
            moves.append(_joint_values(text, masked, k, lines, "inline jointtarget"))
            continue
        ident = re.match(r"[A-Za-z]\w*", arg)
        if ident is None or ident.group(0).lower() not in named:
            raise ProgramError(f"MoveAbsJ: unknown joint target {arg.split(',')[0].strip()[:30]!r}", lines(k))
        moves.append(named[ident.group(0).lower()])
    return np.array(moves).reshape(len(moves), -1)


def _joint_values(text, masked, k, lines, what) -> np.ndarray:
    close = matching(masked, k, "[", "]", lines(k))
    tree = _tree(masked, k, close, lines)
    if not (len(tree) == 2 and all(isinstance(t, list) for t in tree)):
        raise ProgramError(f"{what}: expected [[j1,...,j6],[e1,...,e6]]", lines(k))
    return np.array([number(text[a:b], what, lines(a)) for a, b in tree[0]])


def write_campaign(moves: list[CampaignMove], options: CampaignOptions) -> str:
    """A RAPID module of MoveAbsJ moves (see the module docstring)."""
    speed = options.speed or _DEFAULT_SPEED
    tool, wobj = options.tool or "tool0", options.wobj or "wobj0"
    for value, what in ((speed, "speed (a speeddata name)"), (tool, "tool"), (wobj, "wobj"),
                        (options.name, "name")):
        check_identifier(value, what)
    declared = {}
    for mv in moves:
        declared.setdefault(mv.name, mv.joints)
    n = sum(mv.measure for mv in moves)
    out = [f"MODULE {options.name}",
           f"    ! ArmCal measurement campaign (armcal program --format rapid){': ' + options.source if options.source else ''}",
           f"    ! {n} measurement poses; joint targets in degrees. The comment before each move names",
           f"    ! the pose the tracker reading after it belongs to. Dwell {options.dwell:g} s, speed {speed}, tool {tool},",
           f"    ! work object {wobj}."]
    for name, q in declared.items():
        out.append(f"    CONST jointtarget {name}:=[[{','.join(fmt(v, 6) for v in q)}],"
                   f"[{','.join([NINES] * 6)}]];")
    out += ["", "    PROC main()"]
    for mv in moves:
        out.append(f"        ! {mv.comment}")
        out.append(f"        MoveAbsJ {mv.name}\\NoEOffs, {speed}, fine, {tool}\\WObj:={wobj};")
        if mv.measure and options.dwell > 0:
            out.append(f"        WaitTime {options.dwell:g};")
    out += ["    ENDPROC", "ENDMODULE", ""]
    return "\n".join(out)


__all__ = ["parse", "rewrite", "configuration", "branch", "read_joint_moves", "write_campaign", "KEY", "EXTENSIONS"]

"""KUKA KRL: E6POS / POS / FRAME targets in (.src and .dat), PTP E6AXIS campaigns out.

Targets read:

* declarations ``DECL [GLOBAL] E6POS|POS name={X x,Y y,Z z,A a,B b,C c,S s,T t,E1 ...}`` (the
  ``DECL`` may be left out in a .dat file) and assignments ``name={...}`` / ``name[i]={...}`` to
  a name declared E6POS or POS;
* ``DECL FRAME`` points that a motion moves to (``LIN name``), since a FRAME may also be a base or
  a tool;
* aggregates written in a motion: ``PTP {X ..., A ..., S 6, T 27}``, ``LIN {...}``, ``CIRC
  {aux}, {end}`` (also ``SPTP``, ``SLIN``, ``SCIRC``).

Positions in mm, orientation as ``A, B, C`` in degrees with ``R = Rz(A) Ry(B) Rx(C)``. ``;``
starts a comment (folds are comments), ``"..."`` is a string, an aggregate may carry its type
(``{E6POS: X ...}``) and may run over several lines. An aggregate without all of X, Y, Z, A, B, C
(``LIN {Z 300}``: the rest from the previous point) and the relative motions (``PTP_REL``,
``LIN_REL``) are left as they are, with a note. A rewrite replaces the six values of X, Y, Z,
A, B, C; S, T, E1-E6 and everything else stay as written.

Configuration: ``S`` bit 0 the shoulder flag (1: overhead area), bit 1 set for the elbow flag 0
(A3 above its stretched angle, the usual arm), bit 2 ``A5 <= 0``; ``T`` bit j set when axis j+1
is negative. Written as decimal or ``'B...'`` binary.

Campaigns (.src): ``DECL E6AXIS`` joint targets (degrees), ``$VEL_AXIS`` / ``$ACC_AXIS`` in
percent, ``$TOOL`` / ``$BASE``, then ``PTP name`` and ``WAIT SEC dwell`` at each measurement pose.
"""
from __future__ import annotations

import re

import numpy as np
from scipy.spatial.transform import Rotation

from calib_core.models.frames import make_frames
from calib_core.robot.programs.base import (BOUNDARY_TOLERANCE, CampaignMove, CampaignOptions, Lines,
    ParsedProgram, ProgramError, ProgramTarget, campaign_speed, check_identifier, fmt, mask, matching,
    number, replace_spans, split_top)

KEY = "krl"
TITLE = "KUKA KRL (.src / .dat)"
EXTENSIONS = (".src", ".dat", ".sub")
SUFFIX = ".src"

_HIDE = re.compile(r'"[^"\r\n]*"|;[^\r\n]*')
_POSE_TYPES = ("E6POS", "POS")
_DECL = re.compile(r"(?im)^[ \t]*(?:DECL[ \t]+)?(?:GLOBAL[ \t]+)?(?:DECL[ \t]+)?(E6POS|POS|FRAME|E6AXIS|AXIS)[ \t]+"
                   r"([A-Za-z_$]\w*)[ \t]*(\[[^\]]*\])?[ \t]*(=)?")
_ASSIGN = re.compile(r"(?im)^[ \t]*([A-Za-z_]\w*)[ \t]*(\[[^\]]*\])?[ \t]*=[ \t]*(?=\{)")
_MOTION = re.compile(r"(?i)\b(S?PTP|S?LIN|S?CIRC|PTP_REL|LIN_REL)\b")
_POSE_KEYS = ("X", "Y", "Z", "A", "B", "C")
_AXES = tuple(f"A{j}" for j in range(1, 7))
_DEFAULT_SPEED = 20.0          # percent


def _aggregate(text, masked, start, lines):
    """``{[TYPE:] NAME value, ...}`` at ``start``: (end, {NAME: (value text, span)})."""
    close = matching(masked, start, "{", "}", lines(start))
    body_start = start + 1
    colon = re.match(r"\s*[A-Za-z_]\w*\s*:", masked[body_start:close])
    if colon:
        body_start += colon.end()
    fields = {}
    for a, b in split_top(masked, body_start, close - 1):
        item = masked[a:b]
        if not item.strip():
            continue
        m = re.match(r"\s*([A-Za-z_$][\w\[\]]*)\s+(.*\S)\s*$", item, re.DOTALL)
        if m is None:
            raise ProgramError(f"aggregate: expected 'NAME value', got {item.strip()[:30]!r}", lines(a))
        key = m.group(1).upper()
        v0 = a + m.start(2)
        fields[key] = (text[v0:a + m.end(2)], (v0, a + m.end(2)))
    return close, fields


def _integer(value: str, what: str, line: int) -> int:
    v = value.strip()
    m = re.match(r"^'([BbHh])([0-9A-Fa-f]+)'$", v)
    if m:
        return int(m.group(2), 2 if m.group(1) in "Bb" else 16)
    x = number(v, what, line)
    if x != round(x):
        raise ProgramError(f"{what}: expected an integer, got {v!r}", line)
    return int(x)


def _target(text, fields, line, index, name, kind):
    what = f"{name}" if name else "inline point"
    values = [number(fields[k][0], f"{what} {k}", line) for k in _POSE_KEYS]
    R = Rotation.from_euler("ZYX", values[3:], degrees=True).as_matrix()
    config = None
    if "S" in fields and "T" in fields:
        config = (_integer(fields["S"][0], f"{what} S", line), _integer(fields["T"][0], f"{what} T", line))
    elif "S" in fields or "T" in fields:
        raise ProgramError(f"{what}: S and T go together, only {'S' if 'S' in fields else 'T'} is given", line)
    return ProgramTarget(index, name, line, kind, make_frames(R, values[:3]), config,
                         [fields[k][1] for k in _POSE_KEYS])


def _full(fields) -> bool:
    return all(k in fields for k in _POSE_KEYS)


def parse(text: str) -> ParsedProgram:
    """The Cartesian targets of a .src or .dat (see the module docstring); ProgramError names the line."""
    masked = mask(text, _HIDE)
    lines = Lines(text)
    declared, found, notes, seen = {}, [], [], set()
    motion_names = set()
    for m in _MOTION.finditer(masked):
        rest = masked[m.end():]
        name = re.match(r"\s*([A-Za-z_]\w*)", rest)
        if name and not rest.lstrip().startswith("{"):
            motion_names.add(name.group(1).upper())
    for m in _DECL.finditer(masked):
        kind, name = m.group(1).upper(), m.group(2)
        declared[name.upper()] = kind
        if not m.group(4):
            continue
        k = m.end() + len(masked[m.end():]) - len(masked[m.end():].lstrip())
        if k >= len(masked) or masked[k] != "{":
            raise ProgramError(f"{name}: expected an aggregate {{...}} after '='", lines(m.end()))
        end, fields = _aggregate(text, masked, k, lines)
        seen.add(k)
        if kind in ("E6AXIS", "AXIS") or (kind == "FRAME" and name.upper() not in motion_names):
            continue
        if not _full(fields):
            raise ProgramError(f"{name}: a {kind} needs X, Y, Z, A, B and C, got {', '.join(fields)}", lines(k))
        found.append((k, _target(text, fields, lines(k), 0, name, "declared")))
    for m in _ASSIGN.finditer(masked):
        k = m.end()
        if k in seen or declared.get(m.group(1).upper()) not in _POSE_TYPES:
            continue
        end, fields = _aggregate(text, masked, k, lines)
        seen.add(k)
        label = m.group(1) + (m.group(2) or "")
        if not _full(fields):
            notes.append((lines(k), f"{label}: a partial aggregate ({', '.join(fields)}), left as it is"))
            continue
        found.append((k, _target(text, fields, lines(k), 0, label, "assigned")))
    for m in _MOTION.finditer(masked):
        motion = m.group(1).upper()
        k = m.end()
        for _ in range(2 if motion.endswith("CIRC") else 1):
            k += len(masked[k:]) - len(masked[k:].lstrip(" \t,"))
            if k >= len(masked) or masked[k] != "{":
                break
            end, fields = _aggregate(text, masked, k, lines)
            if motion.endswith("_REL"):
                notes.append((lines(k), f"{motion}: a relative motion, left as it is"))
            elif any(a in fields for a in _AXES):
                pass                    # a joint target
            elif not _full(fields):
                notes.append((lines(k), f"{motion} {{{', '.join(fields)}}}: a partial aggregate (the rest from "
                                        "the previous point), left as it is"))
            else:
                found.append((k, _target(text, fields, lines(k), 0, None, "inline")))
            k = end
    if masked.count("{") != masked.count("}"):
        opened = [m.start() for m in re.finditer(r"[{}]", masked)]
        depth = 0
        for pos in opened:
            depth += 1 if masked[pos] == "{" else -1
            if depth < 0:
                raise ProgramError("a '}' closes nothing", lines(pos))
        raise ProgramError("a '{' is never closed", lines(opened[-1]))
    found.sort(key=lambda f: f[0])
    targets = []
    for i, (_, t) in enumerate(found):
        t.index = i + 1
        targets.append(t)
    return ParsedProgram(KEY, text, targets, notes)


def _nearest_abc(R: np.ndarray, old: np.ndarray) -> np.ndarray:
    """ZYX angles (deg) of R nearest to ``old`` among the equivalent triples."""
    a, b, c = Rotation.from_matrix(R).as_euler("ZYX", degrees=True)
    options = []
    for triple in ((a, b, c), (a + 180.0, 180.0 - b, c + 180.0)):
        wrapped = [(v - o + 180.0) % 360.0 - 180.0 + o for v, o in zip(triple, old)]
        options.append(np.array(wrapped))
    return min(options, key=lambda v: np.linalg.norm(v - old))


def rewrite(parsed: ParsedProgram, frames: np.ndarray) -> str:
    """The file with each target's X, Y, Z (mm, 4 decimals) and A, B, C (deg, 5 decimals, the
    triple nearest the one written) set from ``frames`` (N, 4, 4) mm."""
    text = parsed.text
    reps = []
    for t, T in zip(parsed.targets, frames):
        old = np.array([float(text[a:b]) for a, b in t.spans[3:6]])
        values = [fmt(v, 4) for v in T[:3, 3]] + [fmt(v, 5) for v in _nearest_abc(T[:3, :3], old)]
        reps += [(a, b, v) for (a, b), v in zip(t.spans, values)]
    return replace_spans(text, reps)


def configuration(joints: np.ndarray, flags: np.ndarray) -> tuple:
    """``(S, T)`` of joints (nj,) rad with shoulder and elbow flags (2,)."""
    q = np.asarray(joints, dtype=float)
    s = int(flags[0]) + 2 * int(1 - flags[1]) + 4 * int(q[4] <= 0)
    t = sum(1 << j for j in range(len(q)) if q[j] < 0)
    return s, t


def branch(target: ProgramTarget, n_joints: int):
    """Wanted flags (2,) and joint intervals (nj,), (nj,) rad of a target's S and T (None without;
    each sign widened by :data:`base.BOUNDARY_TOLERANCE`)."""
    if target.config is None:
        return None
    s, t = target.config
    if not 0 <= s <= 31 or not 0 <= t < 64:
        raise ProgramError(f"{target.name or 'inline point'}: S must be 0-31 and T 0-63, got S {s}, T {t}",
                           target.line)
    lower, upper = np.full(n_joints, -np.inf), np.full(n_joints, np.inf)
    tol = BOUNDARY_TOLERANCE
    for j in range(n_joints):
        if (t >> j) & 1:
            upper[j] = tol
        else:
            lower[j] = -tol
    if (s >> 2) & 1:
        upper[4] = min(upper[4], tol)       # A5 <= 0
    else:
        lower[4] = max(lower[4], -tol)      # A5 > 0
    return np.array([s & 1, 1 - ((s >> 1) & 1)]), lower, upper


def read_joint_moves(text: str) -> np.ndarray:
    """Joint targets (M, nj) deg of the PTP motions (E6AXIS / AXIS, named or written), in order."""
    masked = mask(text, _HIDE)
    lines = Lines(text)
    named = {}
    for m in _DECL.finditer(masked):
        if m.group(1).upper() in ("E6AXIS", "AXIS") and m.group(4):
            k = masked.index("{", m.end())
            named[m.group(2).upper()] = _axes(text, masked, k, lines, m.group(2))
    moves = []
    for m in re.finditer(r"(?i)\bS?PTP\b(?!_)", masked):
        rest = masked[m.end():]
        k = m.end() + len(rest) - len(rest.lstrip())
        if rest.lstrip().startswith("{"):
            end, fields = _aggregate(text, masked, k, lines)
            if any(a in fields for a in _AXES):
                moves.append(_axes(text, masked, k, lines, "PTP"))
            continue
        name = re.match(r"[A-Za-z_]\w*", rest.lstrip())
        if name and name.group(0).upper() in named:
            moves.append(named[name.group(0).upper()])
    return np.array(moves).reshape(len(moves), -1)


def _axes(text, masked, k, lines, what) -> np.ndarray:
    _, fields = _aggregate(text, masked, k, lines)
    missing = [a for a in _AXES if a not in fields]
    if missing:
        raise ProgramError(f"{what}: missing {', '.join(missing)}", lines(k))
    return np.array([number(fields[a][0], f"{what} {a}", lines(k)) for a in _AXES])


def write_campaign(moves: list[CampaignMove], options: CampaignOptions) -> str:
    """A KRL .src of PTP E6AXIS moves (see the module docstring)."""
    check_identifier(options.name, "name")
    speed = campaign_speed(options.speed, _DEFAULT_SPEED, 100.0, "KRL takes a percentage of the axes' maximum speed")
    tool, base = options.tool or "$NULLFRAME", options.wobj or "$NULLFRAME"
    for value, what in ((tool, "tool"), (base, "wobj")):
        if not re.match(r"^\$?[A-Za-z_]\w*(\[\d+\])?$", value):
            raise ValueError(f"{what}: expected a KRL frame such as TOOL_DATA[1] or $NULLFRAME, got {value!r}")
    declared = {}
    for mv in moves:
        declared.setdefault(mv.name.upper(), mv.joints)
    n = sum(mv.measure for mv in moves)
    out = ["&ACCESS RVP", "&REL 1", f"DEF {options.name}( )",
           f"  ; ArmCal measurement campaign (armcal program --format krl){': ' + options.source if options.source else ''}",
           f"  ; {n} measurement poses; joints in degrees. The comment before each move names the",
           f"  ; pose the tracker reading after it belongs to. Dwell {options.dwell:g} s, {speed:g} % axis speed."]
    for name, q in declared.items():
        axes = ",".join(f"A{j + 1} {fmt(v, 6)}" for j, v in enumerate(q))
        out.append(f"  DECL E6AXIS {name}={{{axes},E1 0.0,E2 0.0,E3 0.0,E4 0.0,E5 0.0,E6 0.0}}")
    out += ["  INT ARMCAL_I", "  FOR ARMCAL_I = 1 TO 6", f"    $VEL_AXIS[ARMCAL_I] = {speed:g}",
            f"    $ACC_AXIS[ARMCAL_I] = {speed:g}", "  ENDFOR", f"  $TOOL = {tool}", f"  $BASE = {base}"]
    for mv in moves:
        out.append(f"  ; {mv.comment}")
        out.append(f"  PTP {mv.name.upper()}")
        if mv.measure and options.dwell > 0:
            out.append(f"  WAIT SEC {options.dwell:g}")
    out += ["END", ""]
    return "\n".join(out)


__all__ = ["parse", "rewrite", "configuration", "branch", "read_joint_moves", "write_campaign", "KEY", "EXTENSIONS"]

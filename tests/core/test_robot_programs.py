"""Robot program readers and writers on hand-written programs of each language (tests/core/programs):
the targets found (names, lines, configuration, poses checked by hand), what is not a target,
byte-identical rewrites, malformed files naming the line, campaigns that read back to their joints."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from calib_core.robot.campaign_program import read_campaign, table_csv, write_program
from calib_core.models.frames import make_frames
from calib_core.io.errors import DatasetError
from calib_core.robot.programs import (LANGUAGES, CampaignOptions, ProgramError, krl, language_for, rapid,
    urscript)
from calib_core.models.robots import load_robot

PROGRAMS = Path(__file__).parent / "programs"
S15, C15 = np.sin(np.radians(15)), np.cos(np.radians(15))
# by hand: a half turn about y; a half turn about (sin 15, cos 15, 0): R = 2 n n^T - I
DOWN = np.diag([-1.0, 1.0, -1.0])
DOWN_TURNED = np.array([[2 * S15 ** 2 - 1, 2 * S15 * C15, 0], [2 * S15 * C15, 2 * C15 ** 2 - 1, 0], [0, 0, -1]])


def text(name: str) -> str:
    return (PROGRAMS / name).read_text()


def test_rapid_targets_of_a_real_world_module():
    p = rapid.parse(text("cell3.mod"))
    assert [(t.name, t.line, t.kind) for t in p.targets] == [
        ("pSeamA10", 11, "declared"), ("pSeamA20", 12, "declared"), ("pSeamB10", 16, "declared"),
        ("pPath{1}", 18, "declared"), ("pPath{2}", 19, "declared"), (None, 39, "inline")]
    assert [t.config for t in p.targets] == [(0, 0, 0, 0), (-1, 0, 0, 0), (0, 0, 0, 0), (-1, 0, -1, 0),
                                             (-1, 0, -1, 0), (0, 0, 1, 0)]
    np.testing.assert_allclose(p.targets[0].frame, make_frames(DOWN, [400, 0, 400]), atol=1e-12)
    np.testing.assert_allclose(p.targets[1].frame, make_frames(DOWN_TURNED, [350, -150, 350]), atol=1e-6)
    # the tooldata, wobjdata and jointtarget are no targets; a robtarget parameter does not swallow the body
    assert [line for line, _ in p.notes] == [41, 48]
    assert "Offs(pSeamB10" in p.notes[0][1] and "RelTool(tgt" in p.notes[1][1]


def test_urscript_targets_of_a_real_world_script():
    p = urscript.parse(text("cell3.script"))
    assert [(t.name, t.line, t.kind) for t in p.targets] == [
        ("seam_a_start", 4, "assigned"), ("seam_a_end", 5, "assigned"), (None, 14, "inline"), (None, 15, "inline"),
        (None, 17, "inline"), (None, 17, "inline")]
    assert all(t.config is None for t in p.targets)
    np.testing.assert_allclose(p.targets[1].frame, make_frames(DOWN_TURNED, [350, -150, 350]), atol=1e-6)
    np.testing.assert_allclose(p.targets[3].frame[:3, 3], [300, 200, 450])     # m -> mm, over two lines
    assert p.notes == [(8, "approach: moved to but never set to a pose literal here, left as it is")]


def test_krl_targets_of_a_src_and_a_dat():
    src = krl.parse(text("cell3.src"))
    assert [(t.name, t.line, t.kind, t.config) for t in src.targets] == [
        ("pSeamA10", 14, "assigned", (2, 13)), (None, 27, "inline", (2, 13)), (None, 28, "inline", None),
        (None, 34, "inline", None), (None, 34, "inline", (2, 37))]
    # A 150, B 0, C -180: Rz(150) Rx(180), by hand the same turn as the RAPID quaternion
    np.testing.assert_allclose(src.targets[1].frame, make_frames(DOWN_TURNED, [350, -150, 350]), atol=1e-12)
    assert [line for line, _ in src.notes] == [30, 31]            # LIN {Z 300.0}, LIN_REL
    dat = krl.parse(text("cell3.dat"))
    assert [(t.name, t.line, t.config) for t in dat.targets] == [("XP2", 7, (2, 12)), ("XP3", 10, (2, 12))]
    np.testing.assert_allclose(dat.targets[1].frame, make_frames(DOWN, [450, 100, 250]), atol=1e-12)


@pytest.mark.parametrize("language, name", [(rapid, "cell3.mod"), (urscript, "cell3.script"), (krl, "cell3.src"),
                                            (krl, "cell3.dat")])
def test_a_rewrite_changes_only_the_target_numbers(language, name):
    original = text(name)
    p = language.parse(original)
    rng = np.random.default_rng(0)
    moved = []
    for t in p.targets:     # a small change of every target: 1 mm and 0.2 deg
        axis = rng.normal(size=3)
        angle = np.radians(0.2)
        K = np.cross(np.eye(3), axis / np.linalg.norm(axis))
        R = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
        moved.append(make_frames(R @ t.frame[:3, :3], t.frame[:3, 3] + rng.normal(size=3)))
    moved = np.array(moved)
    out = language.rewrite(p, moved)
    back = language.parse(out)
    assert len(back.targets) == len(p.targets)
    for t, T in zip(back.targets, moved):
        np.testing.assert_allclose(t.frame[:3, 3], T[:3, 3], atol=1e-3)
        np.testing.assert_allclose(t.frame[:3, :3], T[:3, :3], atol=2e-6)
    assert [t.config for t in back.targets] == [t.config for t in p.targets]
    # everything but the numbers of the targets is byte-identical
    spans = sorted(s for t in p.targets for s in t.spans)
    pieces, last = [], 0
    for a, b in spans:
        pieces.append(original[last:a])
        last = b
    pieces.append(original[last:])
    rest = out
    for piece in pieces:
        assert rest.startswith(piece), f"changed near {piece[:40]!r}"
        rest = rest[len(piece):]
        rest = re.sub(r"^[-0-9.eE+]+", "", rest, count=1)
    assert rest == ""


def test_a_rewrite_with_the_same_poses_keeps_the_orientation_form():
    # the quaternion sign, the rotation vector's form and the A, B, C triple stay those written
    for language, name in ((rapid, "cell3.mod"), (urscript, "cell3.script"), (krl, "cell3.src")):
        p = language.parse(text(name))
        out = language.parse(language.rewrite(p, np.stack([t.frame for t in p.targets])))
        original = p.text
        for t, u in zip(p.targets, out.targets):
            old = [float(original[a:b]) for a, b in t.spans]
            new = [float(out.text[a:b]) for a, b in u.spans]
            np.testing.assert_allclose(new, old, atol=2e-5, err_msg=f"{name} target {t.index}")


@pytest.mark.parametrize("language, program, line, message", [
    (rapid, "MODULE M\n  CONST robtarget p1:=[[1,2,3],[1,0,0,0],[0,0,0,0],[9E9,9E9,9E9,9E9,9E9,9E9]];\n"
            "  CONST robtarget p2:=[[1,2],[1,0,0,0],[0,0,0,0],[9E9,9E9,9E9,9E9,9E9,9E9]];\nENDMODULE\n", 3, "3, 4, 4 and 6"),
    (rapid, "MODULE M\n  CONST robtarget p1:=[[1,2,3],[1,0,0,0],[0,0,0,0],\n     [9E9,9E9,9E9,9E9,9E9,9E9];\nENDMODULE\n",
     2, "never closed"),
    (rapid, "MODULE M\n  CONST robtarget p1:=[[1,x,3],[1,0,0,0],[0,0,0,0],[9E9,9E9,9E9,9E9,9E9,9E9]];\nENDMODULE\n",
     2, "expected a number, got 'x'"),
    (rapid, "MODULE M\n  CONST robtarget p1:=[[1,2,3],[0.5,0,0,0],[0,0,0,0],[9E9,9E9,9E9,9E9,9E9,9E9]];\nENDMODULE\n",
     2, "not normalised"),
    (rapid, "MODULE M\n  PROC main()\n    MoveL p1, v100, fine, tool0;]\n  ENDPROC\nENDMODULE\n", 3, "closes nothing"),
    (urscript, "def m():\n  movel(p[0.4, 0.0, 0.3, 0, 3.14], a=1)\nend\n", 2, "6 numbers"),
    (urscript, "def m():\n  movel(p[0.4, 0.0, 0.3,\n   0, 3.14, zz], a=1)\nend\n", 3, "got 'zz'"),
    (urscript, "def m():\n  movel(p[0.4, 0.0, 0.3, 0, 3.14, 0], a=1\nend\n", 2, "never closed"),
    (krl, "DEF m( )\n  LIN {X 1,Y 2,Z 3,A 0,B 0,C q}\nEND\n", 2, "got 'q'"),
    (krl, "DEFDAT m\nDECL E6POS XP1={X 1,Y 2,Z 3,A 0,B 0,S 2,T 3}\nENDDAT\n", 2, "needs X, Y, Z, A, B and C"),
    (krl, "DEF m( )\n  PTP {X 1,Y 2,Z 3,A 0,B 0,C 0,S 2}\nEND\n", 2, "S and T go together"),
    (krl, "DEF m( )\n  PTP {X 1,Y 2,Z 3,A 0,B 0,C 0\nEND\n", 2, "never closed"),
])
def test_malformed_programs_name_the_line(language, program, line, message):
    with pytest.raises(ProgramError, match=re.escape(message)) as info:
        language.parse(program)
    assert info.value.line == line and str(info.value).startswith(f"line {line}: ")


def test_the_language_is_told_by_the_extension_or_named():
    assert language_for(None, "a/b/cell.MOD") is rapid and language_for(None, "x.script") is urscript
    assert language_for(None, "p.dat") is krl and language_for("krl", "whatever.txt") is krl
    with pytest.raises(ValueError, match="--format"):
        language_for(None, "program.xyz")
    with pytest.raises(ValueError, match="format: expected one of rapid, urscript, krl"):
        language_for("fanuc", None)


@pytest.mark.parametrize("key", list(LANGUAGES))
def test_a_written_campaign_reads_back_to_its_joints(key):
    robot = load_robot("irb120")
    q = np.degrees(np.random.default_rng(3).uniform(*(robot.joint_limits.T * 0.9), size=(7, 6)))
    table = read_campaign(table_csv(q), robot)
    for approach in (0.0, 3.0):
        program = write_program(LANGUAGES[key], table, robot, CampaignOptions(dwell=1.5), approach)
        back = LANGUAGES[key].read_joint_moves(program)
        measured = back if approach == 0 else back[1::2]
        np.testing.assert_allclose(measured, q, atol=1e-6)
        if approach:
            np.testing.assert_allclose(back[0::2], np.clip(q - approach, *np.degrees(robot.joint_limits.T)), atol=1e-6)
        assert program.count("pose 7 (row 7)") == (2 if approach else 1)
        dwell = {"rapid": "WaitTime 1.5;", "urscript": "sleep(1.5)", "krl": "WAIT SEC 1.5"}[key]
        assert program.count(dwell) == 7


def test_campaign_options_reach_the_program_and_bad_ones_are_refused():
    robot = load_robot("irb120")
    table = read_campaign("q1,q2,q3,q4,q5,q6\n0,10,20,0,45,0\n", robot)
    r = write_program(rapid, table, robot, CampaignOptions(speed="v50", tool="tSMR", wobj="wCell", name="Iso"))
    assert "MODULE Iso" in r and "MoveAbsJ armcal_p1\\NoEOffs, v50, fine, tSMR\\WObj:=wCell;" in r
    k = write_program(krl, table, robot, CampaignOptions(speed="15", tool="TOOL_DATA[2]", wobj="BASE_DATA[3]"))
    assert "$VEL_AXIS[ARMCAL_I] = 15" in k and "$TOOL = TOOL_DATA[2]" in k and "$BASE = BASE_DATA[3]" in k
    u = write_program(urscript, table, robot, CampaignOptions(speed="45"))
    assert "v=0.7854" in u
    with pytest.raises(ValueError, match="speed: KRL takes a percentage"):
        write_program(krl, table, robot, CampaignOptions(speed="150"))
    with pytest.raises(ValueError, match="tool: expected a letter"):
        write_program(rapid, table, robot, CampaignOptions(tool="my tool"))
    with pytest.raises(ValueError, match="dwell"):
        write_program(rapid, table, robot, CampaignOptions(dwell=-1))


def test_campaign_tables_name_the_bad_cell():
    robot = load_robot("irb120")
    with pytest.raises(DatasetError, match=r"row 2 \(line 3\), column 'q3'"):
        read_campaign("q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0\n0,0,abc,0,0,0\n", robot)
    with pytest.raises(DatasetError, match=r"row 1 \(line 2\), column 'q2': 200.0000 deg is outside"):
        read_campaign("q1,q2,q3,q4,q5,q6\n0,200,0,0,0,0\n", robot)
    with pytest.raises(DatasetError, match="missing q6"):
        read_campaign("q1,q2,q3,q4,q5\n0,0,0,0,0\n", robot)
    iso = read_campaign("cycle,pose,x_c,q1,q2,q3,q4,q5,q6\n1,5,0,0,0,0,0,45,0\n", robot)
    assert write_program(rapid, iso, robot, CampaignOptions()).count("ISO 9283 cycle 1, P5 (row 1)") == 1


def test_a_system_module_with_a_two_dimensional_array():
    p = rapid.parse(text("cell3_data.sys"))
    assert [(t.name, t.line) for t in p.targets] == [("pService", 8), ("pGrid{1,1}", 9), ("pGrid{1,2}", 10),
                                                     ("pGrid{2,1}", 11), ("pGrid{2,2}", 12)]
    np.testing.assert_allclose([t.frame[:3, 3] for t in p.targets],
                               [[250, 0, 500], [400, -50, 300], [400, 50, 300], [450, -50, 300], [450, 50, 300]])


def test_rewritten_targets_read_as_written_by_hand():
    """The first target of each fixture moved by (1, 2, 3) mm, its orientation kept: the expected lines
    are written here by hand (RAPID mm with 3 decimals and a quaternion with 7, URScript m and a rotation
    vector with 7 in the form written: 3.141593 rad about +y stays so, KRL mm with 4 and A, B, C in deg
    with 5)."""
    cases = [(rapid, "cell3.mod", 10, "    CONST robtarget pSeamA10:=[[401.000,2.000,403.000],[0.0000000,0.0000000,"
              "1.0000000,0.0000000],[0,0,0,0],[9E+09,9E+09,9E+09,9E+09,9E+09,9E+09]];"),
             (urscript, "cell3.script", 3, "  global seam_a_start = p[0.4010000, 0.0020000, 0.4030000, 0.0000000, "
              "3.1415930, 0.0000000]"),
             (krl, "cell3.src", 13, "  pSeamA10={X 401.0000,Y 2.0000,Z 403.0000,A 180.00000,B 0.00000,C 180.00000,"
              "S 2,T 13,E1 0.0,E2 0.0,E3 0.0,E4 0.0,E5 0.0,E6 0.0}")]
    for language, name, line, expected in cases:
        p = language.parse(text(name))
        frames = np.stack([t.frame for t in p.targets])
        frames[0, :3, 3] += [1.0, 2.0, 3.0]
        out = language.rewrite(p, frames).splitlines()
        assert out[line] == expected, name

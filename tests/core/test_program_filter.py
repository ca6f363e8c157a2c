"""Filtering robot programs through a calibrated model.

On simulated truth (laser-tracker preset, seed 3, phys with harmonics 1-3 fitted on its 240
training poses): a program of 40 taught targets, filtered, resolved by a nominal controller and
driven on the true robot lands within 1.15x the model's own true error and at most a quarter of
the unfiltered error, in all three languages. Then what the filter keeps (every other byte, line
endings, a Latin-1 file), what it flags and what it refuses (naming the line).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from calib_core.calibrate import run_calibration
from calib_core.use.model_file import CalibratedModel, model_document
from calib_core.use.nominal_ik import nominal_tool_frames
from calib_core.use.pose_compensate import default_tcp
from calib_core.robot.program_filter import FilterOptions, decode, filter_program, format_summary
from calib_core.robot.programs import LANGUAGES, ProgramError, krl, rapid, urscript
from calib_core.simulate.session import simulate
from calib_core.simulate.robot import SimulatedRobot
from calib_core.runspec import Identify

from .robot_side_truth import filter_on_truth, perturbed_model, program_text, rms, taught_path
from .test_robot_programs import text


@pytest.fixture(scope="module")
def world():
    data, truth = simulate("laser-tracker", seed=3)
    spec = replace(truth.run_spec, identify=Identify("auto")).with_method("phys", {"harmonics": [1, 2, 3]})
    run = run_calibration(data, truth.robot, spec)
    model = CalibratedModel(model_document(run))
    return model, SimulatedRobot(truth)


@pytest.mark.parametrize("language", list(LANGUAGES))
def test_filtered_programs_land_on_the_programmed_points_on_the_true_robot(world, language):
    model, robot = world
    q = taught_path(model.robot, default_tcp(model), 40, seed=77)
    r = filter_on_truth(language, model, robot, q, start=q[0])
    unfiltered, filtered, own = rms(r["unfiltered"]), rms(r["filtered"]), rms(r["model_own"])
    print(f"{language}: true RMS error unfiltered {unfiltered:.3f} mm, filtered {filtered:.3f} mm, the model's own "
          f"{own:.3f} mm (ratio {filtered / own:.4f}, {filtered / unfiltered:.3f} of unfiltered); orientation "
          f"{rms(r['orientation_unfiltered_deg']):.3f} -> {rms(r['orientation_filtered_deg']):.3f} deg")
    assert filtered <= 1.15 * own
    assert filtered <= 0.25 * unfiltered
    assert unfiltered > 1.0                                       # the nominal robot is mm off
    # the controller lands on the compensated joints: the round trip through the program text holds
    np.testing.assert_allclose(r["joints_filtered"], r["joints_compensated"], atol=1e-4)
    # orientation: the model's flange at its corrected joints (0.222 -> 0.132 deg RMS when measured)
    assert rms(r["orientation_filtered_deg"]) < 0.8 * rms(r["orientation_unfiltered_deg"])
    assert not any("configuration changed" in f or "other joints" in f
                   for t in r["result"].targets for f in t.flags)


@pytest.fixture(scope="module")
def model():
    return perturbed_model()


def _outside(program: str, parsed) -> list[str]:
    spans = sorted(s for t in parsed.targets for s in t.spans)
    out, last = [], 0
    for a, b in spans:
        out.append(program[last:a])
        last = b
    return out + [program[last:]]


@pytest.mark.parametrize("language, name", [(rapid, "cell3.mod"), (urscript, "cell3.script"), (krl, "cell3.src"),
                                            (krl, "cell3.dat")])
def test_the_filter_rewrites_the_targets_and_nothing_else(model, language, name):
    original = text(name)
    result = filter_program(model, original, language)
    before, after = language.parse(original), language.parse(result.text)
    assert _outside(original, before) == _outside(result.text, after)          # every other byte
    assert [t.config for t in after.targets] == [t.config for t in before.targets]
    moved = [np.linalg.norm(a.frame[:3, 3] - b.frame[:3, 3]) for a, b in zip(after.targets, before.targets)]
    assert 0.2 < min(moved) and max(moved) < 10.0                           # mm-sized corrections, all of them
    for t, a, b in zip(result.targets, after.targets, before.targets):
        np.testing.assert_allclose(t.correction_mm, a.frame[:3, 3] - b.frame[:3, 3], atol=1e-3)
    assert "targets" in format_summary(result) and len(result.to_dict()["targets"]) == len(before.targets)


def test_line_endings_and_a_latin1_file_are_kept():
    model = perturbed_model()
    program = text("cell3.mod").replace("Taught 2024-03-12", "Geschweißt 2024-03-12").replace("\n", "\r\n")
    content = program.encode("latin-1")
    decoded, encoding = decode(content)
    assert encoding == "latin-1"
    result = filter_program(model, decoded, rapid)
    out = result.text.encode(encoding)
    assert out.count(b"\r\n") == content.count(b"\r\n") and b"Geschwei\xdft" in out
    assert len(rapid.parse(result.text).targets) == 6


def test_flags_name_large_corrections_limits_and_singularities(model):
    robot = model.robot
    tcp = default_tcp(model)
    q = np.radians([[0, 20, -10, 0, 60, 0],            # ordinary
                    [0, 20, -10, 0, 1.5, 0],           # 1.5 deg from the wrist singularity
                    [0, 20, -10, 159.5, 60, 0]])       # joint 4 half a degree from its limit (160)
    program = program_text("rapid", robot, tcp, q)
    result = filter_program(model, program, rapid, FilterOptions(threshold_mm=1e6, threshold_deg=1e6))
    flags = {t.index: t.flags for t in result.targets}
    by_joint = {tuple(np.round(np.degrees(t.joints_nominal), 1)): t.flags for t in result.targets}
    assert not by_joint[(0.0, 20.0, -10.0, 0.0, 60.0, 0.0)]
    assert any("near a singularity" in f for f in by_joint[(0.0, 20.0, -10.0, 0.0, 1.5, 0.0)])
    assert any("near a joint limit: q4" in f for f in by_joint[(0.0, 20.0, -10.0, 159.5, 60.0, 0.0)])
    strict = filter_program(model, program, rapid, FilterOptions(threshold_mm=0.01))
    assert all(any("over the threshold" in f for f in t.flags) for t in strict.targets)
    assert len(flags) == 3


def test_unreachable_targets_and_impossible_configurations_name_the_line(model):
    far = ("MODULE M\n  CONST robtarget p1:=[[400,0,400],[0,0,1,0],[0,0,0,0],[9E9,9E9,9E9,9E9,9E9,9E9]];\n"
           "  CONST robtarget p2:=[[2400,0,400],[0,0,1,0],[0,0,0,0],[9E9,9E9,9E9,9E9,9E9,9E9]];\nENDMODULE\n")
    with pytest.raises(ProgramError, match=r"^line 3: p2 .*out of reach"):
        filter_program(model, far, rapid)
    behind = far.replace("[[2400,0,400],[0,0,1,0],[0,0,0,0]", "[[400,0,400],[0,0,1,0],[0,0,0,4]")
    with pytest.raises(ProgramError, match=r"^line 3: p2 \(configuration \[0, 0, 0, 4\]\): no solution with the "
                                           r"wanted shoulder/elbow configuration.*--branch nearest"):
        filter_program(model, behind, rapid)
    nearest = filter_program(model, behind, rapid, FilterOptions(branch="nearest"))
    assert len(nearest.targets) == 2
    with pytest.raises(ProgramError, match="no Cartesian target"):
        filter_program(model, "MODULE M\n  PROC main()\n    MoveAbsJ [[0,0,0,0,30,0],[9E9,9E9,9E9,9E9,9E9,9E9]]"
                              "\\NoEOffs, v100, fine, tool0;\n  ENDPROC\nENDMODULE\n", rapid)


def test_a_work_object_frame_and_another_tcp(model):
    """Targets written in a work object 100 mm up and turned 30 deg: the same joints as in the base frame."""
    robot = model.robot
    q = np.radians([[10, 20, -10, 5, 60, 0], [-15, 30, -5, 0, 50, 20]])
    tcp = default_tcp(model)
    frame = np.eye(4)
    frame[:3, :3] = [[np.cos(0.5), -np.sin(0.5), 0], [np.sin(0.5), np.cos(0.5), 0], [0, 0, 1]]
    frame[:3, 3] = [0, 0, 100]
    base = program_text("krl", robot, tcp, q)
    frames = np.linalg.inv(frame) @ nominal_tool_frames(robot, tcp, q)
    parsed = krl.parse(base)
    shifted = krl.rewrite(parsed, frames)
    a = filter_program(model, base, krl)
    b = filter_program(model, shifted, krl, FilterOptions(frame=frame))
    np.testing.assert_allclose([t.joints for t in a.targets], [t.joints for t in b.targets], atol=1e-5)

"""The session page's figures of a several-target and of a pose session through the real service
(HTTP on 127.0.0.1, SQLite): every target's x, y, z per point and its nominal points in 3-D, a
pose's position and orientation (rx, ry, rz in degrees) per point.

The several-target data are the real IRB120 laser-tracker poses (SMR1-3, SMR1's tool point given);
the pose data are simulated rows with ``rx, ry, rz`` columns (``target_data.pose_csv``).
"""
from __future__ import annotations

import numpy as np
import pytest

from .conftest import Service
from .target_data import lasertracker, long_csv, pose_angles, pose_csv, simulated_poses
from .test_targets import TOOL, _decoded

TARGETS = ("SMR1", "SMR2", "SMR3")


@pytest.fixture(scope="module")
def svc(tmp_path_factory):
    service = Service(tmp_path_factory.mktemp("session-figures"))
    yield service
    service.stop()


@pytest.fixture(scope="module")
def sessions(svc, tmp_path_factory):
    folder = tmp_path_factory.mktemp("files")
    smr = svc.upload(long_csv(folder / "smr.csv", step=16).read_bytes(), filename="smr.csv", robot="irb120_mdh",
                     tools=TOOL)
    pose = svc.upload(pose_csv(folder / "poses.csv", n=60, orientation="angles").read_bytes(), filename="poses.csv")
    assert smr.status_code == 201 and pose.status_code == 201, (smr.text, pose.text)
    return {"smr": smr.json()["id"], "pose": pose.json()["id"]}


def _figure(svc, session_id: int, kind: str) -> dict:
    r = svc.client.get(f"/sessions/{session_id}/plots/{kind}")
    assert r.status_code == 200, r.text
    return r.json()


def test_the_measurement_figure_draws_x_y_z_of_every_target(svc, sessions):
    data = lasertracker(step=16)
    fig = _figure(svc, sessions["smr"], "measurements")
    assert [t["name"] for t in fig["data"]] == [f"{t} {c}" for t in TARGETS for c in "xyz"]
    assert {t["type"] for t in fig["data"]} == {"scattergl"}
    assert [t["yaxis"] for t in fig["data"]] == [axis for axis in ("y", "y2", "y3") for _ in range(3)]
    assert [a["text"] for a in fig["layout"]["annotations"]] == [f"{t}: x, y, z" for t in TARGETS]
    points = data.points()                                                  # (N, 3, 3) mm
    for i, trace in enumerate(fig["data"]):
        assert np.allclose(_decoded(trace["y"]), points[:, i // 3, i % 3], rtol=0, atol=1e-9), trace["name"]


def test_the_positions_figure_draws_every_targets_nominal_points(svc, sessions):
    """One 3-D trace per target and split; each target at its own tool point (SMR1's given, the
    others guessed from the data): the nominal points of two targets are as far apart, pose by
    pose, as the tracker measured them (a distance on the flange does not depend on the frames)."""
    data = lasertracker(step=16)
    fig = _figure(svc, sessions["smr"], "positions")
    assert [t["name"] for t in fig["data"]] == [f"{t} ({s})" for t in TARGETS for s in ("train", "test")]
    drawn = np.zeros((len(data), 3, 3))
    for trace in fig["data"]:
        k = TARGETS.index(trace["name"].split()[0])
        index = _decoded(trace["customdata"]).astype(int)
        drawn[index, k] = np.column_stack([_decoded(trace[c]) for c in "xyz"])
    measured = data.points()
    for a, b in ((0, 1), (0, 2), (1, 2)):
        nominal = np.linalg.norm(drawn[:, a] - drawn[:, b], axis=1)
        tracker = np.linalg.norm(measured[:, a] - measured[:, b], axis=1)
        assert nominal.min() > 10 and np.abs(nominal - tracker).max() < 0.5, (a, b)
    summary = svc.client.get(f"/sessions/{sessions['smr']}/summary").json()
    ranges = {r["name"]: r for r in summary["tool_points_mm"]}
    assert list(ranges) == [f"{c}[{t}]" for t in TARGETS for c in "xyz"]
    assert ranges["z[SMR3]"]["min"] == pytest.approx(drawn[:, 2, 2].min(), abs=1e-9)


def test_the_pose_figure_draws_the_position_and_the_orientation_in_degrees(svc, sessions):
    _, positions, rotations = simulated_poses(60)
    angles = pose_angles(rotations)                                         # what the file says, deg
    fig = _figure(svc, sessions["pose"], "measurements")
    assert [t["name"] for t in fig["data"]] == ["x [mm]", "y [mm]", "z [mm]", "rx [deg]", "ry [deg]", "rz [deg]"]
    assert [t["yaxis"] for t in fig["data"]] == ["y"] * 3 + ["y2"] * 3
    assert {t["type"] for t in fig["data"]} == {"scattergl"}
    assert fig["layout"]["yaxis2"]["title"]["text"] == "orientation [deg]"
    for a, trace in enumerate(fig["data"][:3]):
        assert np.allclose(_decoded(trace["y"]), positions[:, a], rtol=0, atol=1e-9)
    for a, trace in enumerate(fig["data"][3:]):
        assert np.allclose(_decoded(trace["y"]), angles[:, a], rtol=0, atol=1e-6), trace["name"]

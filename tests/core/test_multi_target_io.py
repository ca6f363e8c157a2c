"""Tests of the long (one row per target) and 6-DoF pose CSV layouts: reading, writing, errors,
splits and the checks on their readings (issue 23)."""

import io
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calib_core.io.checks import check_dataset, check_distinct_poses, check_units
from calib_core.io.csv_reader import read_csv
from calib_core.io.dataset import DEFAULT_ORIENTATION_WEIGHT, MAX_TARGETS, ORIENTATION_SCALE, Dataset
from calib_core.io.errors import DatasetError
from calib_core.io.json_reader import read_json
from calib_core.io.lasertracker import read_lasertracker
from calib_core.io.read import read_dataset
from calib_core.io.split import split_indices
from calib_core.io.writer import write_csv

Q = "q1,q2,q3,q4,q5,q6"
LONG = f"{Q},target,x,y,z"


def csv_text(*lines):
    return "\n".join(lines) + "\n"


def long_dataset(n=12, targets=("SMR1", "2", "tip, left"), with_split=False, seed=0):
    """Random multi-target data set: joints in (-pi, pi) rad, points in (-2000, 2000) mm."""
    rng = np.random.default_rng(seed)
    split = np.where(np.arange(n) % 4 == 3, "test", "train") if with_split else None
    return Dataset(rng.uniform(-np.pi, np.pi, (n, 6)), rng.uniform(-2000, 2000, (n, 3 * len(targets))),
                   "position", split, targets=targets)


def pose_dataset(n=12, weight=DEFAULT_ORIENTATION_WEIGHT, with_split=False, seed=0):
    """Random 6-DoF data set with random rotations."""
    rng = np.random.default_rng(seed)
    R = Rotation.random(n, random_state=seed).as_matrix()
    split = np.where(np.arange(n) % 4 == 3, "test", "train") if with_split else None
    measurements = np.hstack([rng.uniform(-2000, 2000, (n, 3)), R.reshape(n, 9) * ORIENTATION_SCALE * weight])
    return Dataset(rng.uniform(-np.pi, np.pi, (n, 6)), measurements, "pose", split, orientation_weight=weight)


def assert_same(a, b, atol=1e-9):
    """Same kind, targets, split and weight; joints (rad) and measurements (mm) within ``atol``."""
    assert (a.measurement, a.targets, a.orientation_weight) == (b.measurement, b.targets, b.orientation_weight)
    assert (a.split is None) == (b.split is None)
    if a.split is not None:
        np.testing.assert_array_equal(a.split, b.split)
    np.testing.assert_allclose(a.joints, b.joints, rtol=0, atol=atol)
    np.testing.assert_allclose(a.measurements, b.measurements, rtol=0, atol=atol)


def error_of(text, **kw):
    with pytest.raises(DatasetError) as info:
        read_csv(text, **kw)
    return info.value


# --- round trips -----------------------------------------------------------------------------


@pytest.mark.parametrize("angle_unit, length_unit", [("deg", "mm"), ("rad", "mm"), ("deg", "m")])
@pytest.mark.parametrize("with_split", [False, True])
def test_long_csv_round_trip(tmp_path, angle_unit, length_unit, with_split):
    dataset = long_dataset(with_split=with_split)
    path = tmp_path / "long.csv"
    write_csv(dataset, path, angle_unit=angle_unit, length_unit=length_unit)
    lines = path.read_text().splitlines()
    assert lines[0] == LONG + (",split" if with_split else "")
    assert len(lines) == 1 + 3 * len(dataset)                       # one line per pose and target
    assert_same(read_csv(path, angle_unit=angle_unit, length_unit=length_unit), dataset)
    assert_same(read_dataset(path, angle_unit=angle_unit, length_unit=length_unit), dataset)


def test_one_named_target_round_trips_with_its_name():
    dataset = long_dataset(targets=("SMR2",))
    out = io.StringIO()
    write_csv(dataset, out)
    assert out.getvalue().startswith(LONG + "\n")
    assert_same(read_csv(out.getvalue()), dataset)


@pytest.mark.parametrize("with_split", [False, True])
def test_pose_csv_round_trip(with_split):
    dataset = pose_dataset(with_split=with_split)
    out = io.StringIO()
    write_csv(dataset, out)
    assert out.getvalue().splitlines()[0] == f"{Q},x,y,z,qw,qx,qy,qz" + (",split" if with_split else "")
    assert_same(read_dataset(out.getvalue()), dataset)


def test_pose_csv_round_trip_keeps_the_rotations_not_the_weight():
    dataset = pose_dataset(weight=2.5)
    out = io.StringIO()
    write_csv(dataset, out)
    back = read_csv(out.getvalue())
    assert back.orientation_weight == DEFAULT_ORIENTATION_WEIGHT
    np.testing.assert_allclose(back.rotations(), dataset.rotations(), rtol=0, atol=1e-12)
    assert_same(back, dataset.with_orientation_weight(DEFAULT_ORIENTATION_WEIGHT))


def test_writer_refuses_repeated_poses_of_named_targets():
    dataset = long_dataset()
    repeated = Dataset(dataset.joints[[0, 1, 2, 1]], dataset.measurements[:4], "position", targets=dataset.targets)
    with pytest.raises(ValueError, match="rows 2 and 4 have the same joints"):
        write_csv(repeated, io.StringIO())


# --- the long layout -------------------------------------------------------------------------


def test_long_rows_group_into_poses_in_order_of_first_appearance():
    text = csv_text(f"{Q},target,x,y,z,split",
                    "1,0,0,0,0,0, 7,11,12,13,test",
                    "2,0,0,0,0,0,7,21,22,23,train",
                    "2,0,0,0,0,0,B,24,25,26,train",
                    "1.0,0,0,0,0,0,B,14,15,16,test",     # 1.0 is the joint value 1: the first pose
                    "3,0,0,0,0,0,B,34,35,36,train",
                    "3,0,0,0,0,0,7,31,32,33,train")
    dataset = read_dataset(text)
    assert dataset.targets == ("7", "B")                            # a number is a name, as text
    np.testing.assert_allclose(np.degrees(dataset.joints[:, 0]), [1, 2, 3])
    np.testing.assert_array_equal(dataset.measurements, [[11, 12, 13, 14, 15, 16], [21, 22, 23, 24, 25, 26],
                                                         [31, 32, 33, 34, 35, 36]])
    np.testing.assert_array_equal(dataset.split, ["test", "train", "train"])
    np.testing.assert_array_equal(dataset.target("B").measurements, [[14, 15, 16], [24, 25, 26], [34, 35, 36]])


def test_long_csv_in_metres_and_radians_other_column_order():
    text = csv_text("TARGET; x; y; z; Q6; q5; q4; q3; q2; q1",
                    "a; 1; 2; 3; 0.6; 0.5; 0.4; 0.3; 0.2; 0.1",
                    "b; 4; 5; 6; 0.6; 0.5; 0.4; 0.3; 0.2; 0.1")
    dataset = read_csv(text, angle_unit="rad", length_unit="m")
    np.testing.assert_allclose(dataset.joints, [[0.1, 0.2, 0.3, 0.4, 0.5, 0.6]])
    np.testing.assert_allclose(dataset.measurements, [[1000, 2000, 3000, 4000, 5000, 6000]])


ROW_A = "1,2,3,4,5,6,A,10,20,30"
ROW_B = "1,2,3,4,5,6,B,11,21,31"


@pytest.mark.parametrize("lines, message, where", [
    ([LONG, ROW_A, ROW_B, "7,8,9,1,2,3,A,1,2,3"],
     "the pose of this row has no row for target 'B'; every pose needs one row for each target ('A', 'B')",
     {"row": 3, "line": 4, "column": "target"}),
    ([LONG, "7,8,9,1,2,3,A,1,2,3", ROW_A, ROW_B, "7,8,9,1,2,3,C,1,2,3"],
     "the pose of this row has no row for target 'B'", {"row": 1, "line": 2, "column": "target"}),
    ([LONG, ROW_A, ROW_B, ROW_A.replace(",10,", ",99,")],
     "target 'A' again for the pose of row 1 (row 1 has equal q1..q6 and this target); each pose has one "
     "row per target", {"row": 3, "line": 4, "column": "target"}),
    ([LONG + ",split", ROW_A + ",train", ROW_B + ",test"],
     "split 'test', but row 1 of the same pose (equal q1..q6) has 'train'; all rows of a pose share the split",
     {"row": 2, "line": 3, "column": "split"}),
    ([LONG + ",split", ROW_A + ",test", ROW_B + ",test"],
     "no row has split 'train'", {"column": "split"}),
    ([LONG, ROW_A, ROW_B.replace(",21,", ",nan,")], "NaN is not allowed: 'nan'",
     {"row": 2, "line": 3, "column": "y"}),
    ([LONG, ROW_A, ROW_B.replace("1,2,3,", "1,2,abc,", 1)], "not a number: 'abc'",
     {"row": 2, "line": 3, "column": "q3"}),
    ([LONG, ROW_A, ROW_B.replace(",B,", ", ,")], "empty target: give a name or a number",
     {"row": 2, "line": 3, "column": "target"}),
    ([LONG, ROW_A, ROW_B.replace(",B,", "," + "B" * 201 + ",")], "a target name of 201 characters; at most 200",
     {"row": 2, "line": 3, "column": "target"}),
    ([LONG, ROW_A, "1,2,3,4,5,6,B,11,21"], "expected 10 cells separated by commas (as in the header), got 9",
     {"row": 2, "line": 3}),
    ([f"{Q},target,x,y", ROW_A[:-3]], "missing column(s) 'z'", {"line": 1}),
    ([f"{Q},target,x,y,z,L", ROW_A + ",5"], "unknown column(s) 'L'; expected q1..q6 (n_joints=6), target, x, y, z, "
     "and optionally split", {"line": 1}),
    ([LONG], "no data rows after the header", {"line": 1}),
])
def test_long_csv_errors_name_row_and_column(lines, message, where):
    err = error_of(csv_text(*lines))
    assert message in str(err)
    assert {k: getattr(err, k) for k in ("row", "line", "column")} == {"row": None, "line": None, "column": None,
                                                                      **where}
    if "row" in where:
        assert str(err).startswith(f"row {where['row']} (line {where['line']})")


def test_long_csv_limits_the_targets():
    rows = [f"1,2,3,4,5,6,T{k},1,2,3" for k in range(MAX_TARGETS + 1)]
    err = error_of(csv_text(LONG, *rows))
    assert (err.row, err.column) == (MAX_TARGETS + 1, "target")
    assert f"target 'T{MAX_TARGETS}' is target {MAX_TARGETS + 1}; at most {MAX_TARGETS}" in str(err)


def test_long_csv_is_position_data():
    err = error_of(csv_text(LONG, ROW_A), measurement="cable")
    assert "holds positions (x, y, z per target), not measurement 'cable'" in str(err)
    assert read_csv(csv_text(LONG, ROW_A), measurement="position").targets == ("A",)


def test_later_checks_name_the_file_row_where_the_pose_starts():
    """A long CSV has a row per target: a joint beyond its limits, found after reading, is named by
    the file's data row of its pose's first target (not the pose's number), in a subset as well;
    JSON samples with a target by the sample number."""
    rng = np.random.default_rng(4)
    dataset = Dataset(rng.uniform(-1.0, 1.0, (6, 6)), rng.uniform(-2000, 2000, (6, 9)), "position",
                      targets=("A", "B", "C"))                      # joints within the IRB120's limits
    out = io.StringIO()
    write_csv(dataset, out, angle_unit="deg")
    header, *rows = out.getvalue().splitlines()
    for r in range(9, 12):                                          # pose 4 (rows 10-12): q2 150 deg
        cells = rows[r].split(",")
        rows[r] = ",".join(cells[:1] + ["150"] + cells[2:])
    rows = rows[:2] + rows[3:6] + rows[2:3] + rows[6:]              # pose 1's last row after pose 2's
    back = read_csv(csv_text(header, *rows), angle_unit="deg")
    np.testing.assert_array_equal(back.source_rows, [1, 3, 7, 10, 13, 16])
    limits = np.radians([[-165, 165], [-110, 110], [-110, 70], [-160, 160], [-120, 120], [-400, 400]])
    with pytest.raises(DatasetError) as info:
        check_dataset(back, joint_limits=limits)
    assert (info.value.row, info.value.column) == (10, "q2")
    assert "150 deg is outside the robot's limits [-110, 110] deg" in str(info.value)
    assert "1 pose(s) of 3 rows each in all are outside the limits" in str(info.value)
    part = back.subset(np.array([5, 3, 0]))
    np.testing.assert_array_equal(part.source_rows, [16, 10, 1])
    np.testing.assert_array_equal(part.target("B").source_rows, [16, 10, 1])
    with pytest.raises(DatasetError) as info:
        check_dataset(part, joint_limits=limits)
    assert info.value.row == 10
    # a pose taken twice (a resample) is named by its file row, the count by poses
    with pytest.raises(DatasetError, match=r"^row 16: it repeats row 16; only 2 distinct pose\(s\) \(18 readings\) "
                                           r"among 3 pose\(s\) of 3 rows each"):
        check_distinct_poses(back.subset(np.array([5, 3, 5])), 30)
    samples = [{"q": list(np.degrees(q)), "target": name, "xyz": [1.0, 2.0, 3.0]}
               for q in dataset.joints for name in ("A", "B")]
    samples[4]["q"][1] = samples[5]["q"][1] = 150.0                                          # pose 3, samples 5-6
    with pytest.raises(DatasetError) as info:
        check_dataset(read_json(json.dumps({"measurement": "position", "samples": samples}) + "\n"), joint_limits=limits)
    assert (info.value.row, info.value.column) == (5, "q2")
    # a data set of one row per pose numbers its rows; a bad row list is refused
    assert long_dataset(n=3).source_row(2) == 3 and long_dataset(n=3).rows_per_pose == 1
    with pytest.raises(ValueError, match="source_rows must be 3 positive integers"):
        Dataset(np.zeros((3, 6)), np.zeros((3, 3)), "position", source_rows=[1, 0, 2])


def test_random_split_keeps_every_pose_on_one_side():
    """A split of the rows of the read data set never puts two targets of one pose apart."""
    rng = np.random.default_rng(3)
    dataset = long_dataset(n=40, targets=("A", "B", "C"))
    out = io.StringIO()
    write_csv(dataset, out, angle_unit="rad")                        # rad: the joints read back exactly
    header, *rows = out.getvalue().splitlines()
    rows = [rows[i] for i in rng.permutation(len(rows))]            # the targets of a pose far apart
    back = read_csv(csv_text(header, *rows), angle_unit="rad")
    assert len(back) == 40 and sorted(back.targets) == ["A", "B", "C"]
    for seed in range(5):
        train, test = split_indices(len(back), test_fraction=0.25, seed=seed)
        sides = [set(map(tuple, back.joints[index])) for index in (train, test)]
        assert not sides[0] & sides[1] and len(sides[0]) + len(sides[1]) == 40
        for index in (train, test):
            part = back.subset(index)
            assert part.targets == back.targets
            original = [int(np.flatnonzero((dataset.joints == q).all(axis=1))[0]) for q in part.joints]
            for name in dataset.targets:                            # every target of each pose, on its side
                np.testing.assert_array_equal(part.target(name).measurements,
                                              dataset.subset(np.array(original)).target(name).measurements)


# --- the 6-DoF pose layout -------------------------------------------------------------------


def pose_text(angles_or_quaternions, columns, xyz=(1000.0, 200.0, 300.0)):
    rows = [",".join(map(repr, [10.0 * (i + 1), 20, 30, 40, 50, 60, *xyz, *values]))
            for i, values in enumerate(np.asarray(angles_or_quaternions).tolist())]
    return csv_text(f"{Q},x,y,z,{columns}", *rows)


def test_rx_ry_rz_are_fixed_axis_xyz_degrees():
    angles = np.random.default_rng(1).uniform(-180, 180, (20, 3))
    dataset = read_dataset(pose_text(angles, "rx,ry,rz"))
    assert dataset.measurement == "pose" and dataset.orientation_weight == DEFAULT_ORIENTATION_WEIGHT
    expected = Rotation.from_euler("xyz", angles, degrees=True).as_matrix()   # extrinsic x, then y, then z
    np.testing.assert_allclose(dataset.rotations(), expected, atol=1e-12)
    quarter = read_csv(pose_text([[0, 0, 90]], "rx,ry,rz")).rotations()[0]
    np.testing.assert_allclose(quarter @ [1, 0, 0], [0, 1, 0], atol=1e-12)   # rz 90 deg turns x into y
    in_rad = read_csv(pose_text(np.radians(angles), "rx,ry,rz").replace("10.0,", "0.17,"), angle_unit="rad")
    np.testing.assert_allclose(in_rad.rotations(), expected, atol=1e-12)


def test_quaternions_are_scalar_first_and_normalised():
    rotations = Rotation.random(20, random_state=2)
    xyzw = rotations.as_quat()
    wxyz = xyzw[:, [3, 0, 1, 2]] * np.linspace(1 - 9e-4, 1 + 9e-4, 20)[:, None]   # within the tolerance
    dataset = read_dataset(pose_text(wxyz, "qw,qx,qy,qz"))
    np.testing.assert_allclose(dataset.rotations(), rotations.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(dataset.points()[:, 0], [[1000.0, 200.0, 300.0]] * 20)
    flipped = read_csv(pose_text(-wxyz, "QW,QX,QY,QZ"))                           # q and -q: one rotation
    np.testing.assert_allclose(flipped.rotations(), rotations.as_matrix(), atol=1e-12)


def test_pose_csv_read_as_position_keeps_the_positions():
    dataset = read_dataset(pose_text([[0, 0, 90], [10, 0, 0]], "rx,ry,rz"), measurement="position")
    assert dataset.measurement == "position" and dataset.targets is None
    np.testing.assert_array_equal(dataset.measurements, [[1000, 200, 300]] * 2)


POSE = f"{Q},x,y,z,qw,qx,qy,qz"


@pytest.mark.parametrize("lines, kw, message, where", [
    ([POSE, "1,2,3,4,5,6,7,8,9,1,0,0,0", "2,2,3,4,5,6,7,8,9,1.0011,0,0,0"], {},
     "the quaternion has norm 1.0011, off 1 by more than 0.001; give a unit quaternion (1 row(s) in all)",
     {"row": 2, "line": 3, "column": "qw..qz"}),
    ([POSE, "1,2,3,4,5,6,7,8,9,0,0,0,0"], {}, "the quaternion has norm 0", {"row": 1, "line": 2,
                                                                            "column": "qw..qz"}),
    ([POSE, "1,2,3,4,5,6,7,8,9,1,0,nan,0"], {}, "NaN is not allowed", {"row": 1, "line": 2, "column": "qy"}),
    ([f"{Q},x,y,z,rx,ry,rz", "1,2,3,4,5,6,7,8,9,1,zz,0"], {}, "not a number: 'zz'",
     {"row": 1, "line": 2, "column": "ry"}),
    ([f"{Q},x,y,z,qw,qx,qy", "1,2,3,4,5,6,7,8,9,1,0,0"], {}, "missing column(s) 'qz'", {"line": 1}),
    ([f"{Q},x,y,z,qw,qx,qy,qz,rx", "1,2,3,4,5,6,7,8,9,1,0,0,0,0"], {},
     "give the orientation as qw, qx, qy, qz or as rx, ry, rz, not both", {"line": 1}),
    ([f"{Q},x,y,rx,ry,rz", "1,2,3,4,5,6,7,8,0,0,0"], {}, "missing column(s) 'z'", {"line": 1}),
    ([f"{Q},x,y,z", "1,2,3,4,5,6,7,8,9"], {"measurement": "pose"},
     "missing orientation column(s): qw, qx, qy, qz (quaternion) or rx, ry, rz (deg)", {"line": 1}),
    ([POSE, "1,2,3,4,5,6,7,8,9,1,0,0,0"], {"measurement": "cable"},
     "holds poses (or positions), not measurement 'cable'", {"line": 1}),
    ([POSE + ",split", "1,2,3,4,5,6,7,8,9,1,0,0,0,later"], {}, "split must be 'train' or 'test', got 'later'",
     {"row": 1, "line": 2, "column": "split"}),
])
def test_pose_csv_errors_name_row_and_column(lines, kw, message, where):
    err = error_of(csv_text(*lines), **kw)
    assert message in str(err)
    assert {k: getattr(err, k) for k in ("row", "line", "column")} == {"row": None, "line": None, "column": None,
                                                                      **where}


# --- checks on the readings ------------------------------------------------------------------


def test_readings_per_row():
    assert long_dataset(targets=("A", "B", "C")).readings_per_row == 9
    assert pose_dataset().readings_per_row == 6 and pose_dataset().dim == 12
    assert Dataset(np.zeros((1, 6)), [[1.0]], "cable").readings_per_row == 1


def test_enough_rows_counts_six_readings_per_pose_and_three_per_target():
    pose = pose_dataset(n=5)
    check_dataset(pose, n_parameters=30)                                # 5 poses x 6 readings
    with pytest.raises(DatasetError, match=r"too few readings: 4 rows \(24 readings, 6 per row\) for training "
                                           r"but 30 parameters to identify; need at least 5 training rows"):
        check_dataset(pose.subset(np.arange(4)), n_parameters=30)
    targets = long_dataset(n=4, targets=("A", "B", "C"))
    check_dataset(targets, n_parameters=36)
    with pytest.raises(DatasetError, match=r"3 rows \(27 readings, 9 per row\)"):
        check_dataset(targets.subset(np.arange(3)), n_parameters=36)


def test_distinct_poses_count_the_readings_of_the_kind():
    pose = pose_dataset(n=4)
    repeated = pose.subset(np.array([0, 1, 2, 2]))
    check_distinct_poses(repeated, 18)
    with pytest.raises(DatasetError, match=r"only 3 distinct pose\(s\) \(18 readings\) among 4 rows, 4 needed"):
        check_distinct_poses(repeated, 19)
    targets = long_dataset(n=4, targets=("A", "B")).subset(np.array([0, 1, 1, 1]))
    check_distinct_poses(targets, 12)
    with pytest.raises(DatasetError, match=r"only 2 distinct pose\(s\) \(12 readings\)"):
        check_distinct_poses(targets, 13)


def test_units_of_a_pose_are_its_positions():
    pose = pose_dataset()
    check_units(pose, angle_unit="rad", length_unit="mm")
    in_metres = Dataset(pose.joints, np.hstack([pose.measurements[:, :3] / 1000, pose.measurements[:, 3:]]), "pose")
    with pytest.raises(DatasetError, match="the lengths look like metres"):
        check_units(in_metres, angle_unit="rad", length_unit="mm")
    targets = long_dataset()
    check_units(targets, angle_unit="rad", length_unit="mm")
    with pytest.raises(DatasetError, match="the lengths look like metres") as info:
        check_units(Dataset(targets.joints, targets.measurements / 1000, "position", targets=targets.targets),
                    angle_unit="rad", length_unit="mm")
    assert info.value.column == "x,y,z"


# --- real data -------------------------------------------------------------------------------


@pytest.mark.parametrize("order", ["pose by pose", "target by target"])
def test_real_three_reflectors_as_a_long_csv(lasertracker_dir, tmp_path, order):
    joints = [line.split() for line in (lasertracker_dir / "joints_deg.txt").read_text().splitlines() if line.strip()]
    points = {k: [line.split() for line in (lasertracker_dir / f"smr{k}_mm.txt").read_text().splitlines()
                  if line.strip()] for k in (1, 2, 3)}
    cells = [(i, k) for i in range(len(joints)) for k in (1, 2, 3)]
    if order == "target by target":
        cells.sort(key=lambda cell: cell[1])
    path = tmp_path / "irb120-long.csv"
    path.write_text(csv_text(LONG, *(",".join(joints[i] + [f"SMR{k}"] + points[k][i]) for i, k in cells)))
    expected = read_lasertracker(lasertracker_dir, smr="all")
    back = read_dataset(path)
    assert back.targets == ("SMR1", "SMR2", "SMR3") and back.measurements.shape == (982, 9)
    assert_same(back, expected, atol=1e-12)
    write_csv(expected, tmp_path / "written.csv")
    assert_same(read_dataset(tmp_path / "written.csv"), expected, atol=1e-12)


# --- JSON ------------------------------------------------------------------------------------


def json_text(document):
    return json.dumps(document) + "\n"


def test_json_targets_equal_the_long_csv():
    dataset = long_dataset(with_split=True)
    q, points = np.degrees(dataset.joints), dataset.points()
    samples = [{"q": q[i].tolist(), "target": name, "xyz": points[i, k].tolist(), "split": str(dataset.split[i])}
               for k, name in enumerate(dataset.targets) for i in range(len(dataset))]   # target by target
    assert_same(read_dataset(json_text({"samples": samples})), dataset)
    numbered = [{"q": [1, 2, 3, 4, 5, 6], "target": k, "x": k, "y": 0, "z": 0} for k in (1, 2)]
    assert read_json(json_text(numbered)).targets == ("1", "2")


def test_json_poses_quat_and_rxyz():
    rotations = Rotation.random(10, random_state=4)
    angles = rotations.as_euler("xyz", degrees=True)                  # extrinsic x, y, z = Rz Ry Rx
    base = [{"q": [10.0 * (i + 1), 2, 3, 4, 5, 6], "xyz": [1000, 2, 3]} for i in range(10)]
    quat = [{**s, "quat": rotations[i].as_quat()[[3, 0, 1, 2]].tolist()} for i, s in enumerate(base)]
    rxyz = [{**s, "rxyz": angles[i].tolist()} for i, s in enumerate(base)]
    for samples in (quat, rxyz):
        dataset = read_dataset(json_text({"samples": samples}))
        assert dataset.measurement == "pose" and dataset.orientation_weight == DEFAULT_ORIENTATION_WEIGHT
        np.testing.assert_allclose(dataset.rotations(), rotations.as_matrix(), atol=1e-12)
    positions = read_json(json_text(quat), measurement="position")
    assert positions.measurement == "position"
    np.testing.assert_array_equal(positions.measurements, [[1000, 2, 3]] * 10)


def target_sample(q0=1, target="A", **rest):
    return {"q": [q0, 2, 3, 4, 5, 6], "target": target, "xyz": [1, 2, 3], **rest}


def pose_sample(**rest):
    return {"q": [1, 2, 3, 4, 5, 6], "xyz": [1, 2, 3], **rest}


@pytest.mark.parametrize("samples, kw, message, where", [
    ([target_sample(), target_sample(target="B"), target_sample(q0=7)], {},
     "the pose of this row has no row for target 'B'", {"row": 3, "column": "target", "field": "[2]"}),
    ([target_sample(), target_sample()], {}, "target 'A' again for the pose of row 1",
     {"row": 2, "column": "target", "field": "[1]"}),
    ([target_sample(split="train"), target_sample(target="B", split="test")], {},
     "split 'test', but row 1 of the same pose (equal q1..q6) has 'train'",
     {"row": 2, "column": "split", "field": "[1]"}),
    ([target_sample(), {"q": [1, 2, 3, 4, 5, 6], "xyz": [1, 2, 3]}], {},
     "'target' must be given in all samples or in none (the first sample has 'target')", {"row": 2, "field": "[1]"}),
    ([target_sample(target=["A"])], {}, "a target is a name or a number, got ['A']",
     {"row": 1, "column": "target", "field": "[0].target"}),
    ([target_sample(quat=[1, 0, 0, 0])], {}, "unknown key(s) 'quat'", {"row": 1, "field": "[0]"}),
    ([target_sample()], {"measurement": "cable"}, "samples with a 'target' hold positions",
     {"row": 1, "field": "[0]"}),
    ([pose_sample(quat=[1, 0, 0, 0]), pose_sample(quat=[0.5, 0.5, 0.5, 0.6])], {},
     "the quaternion has norm 1.05357, off 1 by more than 0.001", {"row": 2, "column": "qw..qz",
                                                                   "field": "[1].quat"}),
    ([pose_sample(rxyz=[1, "x", 0])], {}, "not a number: 'x'", {"row": 1, "column": "ry", "field": "[0].rxyz[1]"}),
    ([pose_sample(quat=[1, 0, 0, 0]), pose_sample(rxyz=[0, 0, 0])], {},
     "'quat' must be given in all samples or in none", {"row": 2, "field": "[1]"}),
    ([pose_sample(quat=[1, 0, 0, 0], rxyz=[0, 0, 0])], {}, "give either 'quat' or 'rxyz', not both",
     {"row": 1, "field": "[0]"}),
    ([pose_sample()], {"measurement": "pose"}, "missing key 'quat' ([w, x, y, z]) or 'rxyz' (deg)",
     {"row": 1, "field": "[0]"}),
    ([pose_sample(quat=[1, 0, 0], L=1)], {}, "unknown key(s) 'L'", {"row": 1, "field": "[0]"}),
])
def test_json_errors_name_sample_and_field(samples, kw, message, where):
    with pytest.raises(DatasetError) as info:
        read_json(json_text(samples), **kw)
    err = info.value
    assert message in str(err)
    assert {k: getattr(err, k) for k in ("row", "column", "field")} == {"row": None, "column": None, "field": None,
                                                                       **where}

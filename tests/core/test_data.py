"""Tests of calib_core.io: reading, writing, splitting and checking measurement data."""

import io
import json
import pickle

import numpy as np
import pytest

from calib_core.io.checks import check_dataset, check_distinct_poses
from calib_core.io.csv_reader import read_csv
from calib_core.io.dataset import MEASUREMENT_COLUMNS, Dataset
from calib_core.io.errors import DatasetError
from calib_core.io.json_reader import read_json
from calib_core.io.read import read_dataset
from calib_core.io.split import split_indices
from calib_core.io.writer import write_csv

from tests.conftest import LASERTRACKER as REAL_DATA
HEADER_CABLE = "q1,q2,q3,q4,q5,q6,L"
ROW_CABLE = "1,2,3,4,5,6,1000"


def make_dataset(measurement="position", n=20, with_split=False, seed=0):
    """Random data set: joints in (-pi, pi) rad, measurements in (-2000, 2000) mm."""
    rng = np.random.default_rng(seed)
    m = len(MEASUREMENT_COLUMNS[measurement])
    split = np.where(np.arange(n) % 4 == 3, "test", "train") if with_split else None
    return Dataset(rng.uniform(-np.pi, np.pi, (n, 6)), rng.uniform(-2000, 2000, (n, m)), measurement, split)


def csv_text(*lines):
    return "\n".join(lines) + "\n"


def sample(q=(10, 20, 30, 40, 50, 60), **rest):
    return {"q": list(q) if isinstance(q, tuple) else q, **rest}


def json_text(document):
    return json.dumps(document, indent=1) + "\n"


def assert_location(err, *, row=None, line=None, column=None, field=None):
    """Check the error's attributes and that its message names them."""
    assert (err.row, err.line, err.column, err.field) == (row, line, column, field)
    message = str(err)
    if row is not None:
        assert message.startswith(f"row {row}" + (f" (line {line})" if line is not None else ""))
    elif line is not None:
        assert message.startswith(f"line {line}")
    if column is not None:
        assert f"column '{column}'" in message
    if field is not None:
        assert f"field {field}" in message


# --- round trips -----------------------------------------------------------------------------


@pytest.mark.parametrize("measurement", ["cable", "position"])
@pytest.mark.parametrize("angle_unit, length_unit", [("deg", "mm"), ("rad", "mm"), ("deg", "m"), ("rad", "m")])
@pytest.mark.parametrize("with_split", [False, True])
def test_csv_round_trip(tmp_path, measurement, angle_unit, length_unit, with_split):
    dataset = make_dataset(measurement, with_split=with_split)
    path = tmp_path / "data.csv"
    write_csv(dataset, path, angle_unit=angle_unit, length_unit=length_unit)
    back = read_csv(path, angle_unit=angle_unit, length_unit=length_unit)
    assert back.measurement == measurement
    if (angle_unit, length_unit) == ("rad", "mm"):
        np.testing.assert_array_equal(back.joints, dataset.joints)
        np.testing.assert_array_equal(back.measurements, dataset.measurements)
    else:
        np.testing.assert_allclose(back.joints, dataset.joints, rtol=1e-15, atol=0)
        np.testing.assert_allclose(back.measurements, dataset.measurements, rtol=1e-15, atol=0)
    if with_split:
        np.testing.assert_array_equal(back.split, dataset.split)
    else:
        assert back.split is None


def test_write_csv_header_units_and_file_object():
    dataset = Dataset([[np.pi, 0, 0, 0, 0, -np.pi / 2]], [[1500.0, 0.0, -1.0]], "position", ["test"])
    out = io.StringIO()
    write_csv(dataset, out, length_unit="m")
    header, row = out.getvalue().splitlines()
    assert header == "q1,q2,q3,q4,q5,q6,x,y,z,split"
    assert row.split(",") == ["180.0", "0.0", "0.0", "0.0", "0.0", "-90.0", "1.5", "0.0", "-0.001", "test"]


@pytest.mark.parametrize("angle_unit, length_unit", [("deg", "mm"), ("rad", "m")])
def test_json_round_trip(tmp_path, angle_unit, length_unit):
    dataset = make_dataset("position", with_split=True)
    q = dataset.joints if angle_unit == "rad" else np.rad2deg(dataset.joints)
    xyz = dataset.measurements / (1000.0 if length_unit == "m" else 1.0)
    document = {
        "measurement": "position",
        "angle_unit": angle_unit,
        "length_unit": length_unit,
        "samples": [sample(qi.tolist(), xyz=p.tolist(), split=s) for qi, p, s in zip(q, xyz, dataset.split)],
    }
    path = tmp_path / "data.json"
    path.write_text(json_text(document))
    back = read_json(path)
    np.testing.assert_allclose(back.joints, dataset.joints, rtol=1e-15, atol=0)
    np.testing.assert_allclose(back.measurements, dataset.measurements, rtol=1e-15, atol=0)
    np.testing.assert_array_equal(back.split, dataset.split)


def test_json_forms_agree():
    xyz = {"samples": [sample(xyz=[1, 2, 3]), sample(xyz=[4, 5, 6])]}
    keys = [sample(x=1, y=2, z=3), sample(x=4, y=5, z=6)]
    a, b = read_json(json_text(xyz)), read_json(json_text(keys))
    assert a.measurement == b.measurement == "position" and a.split is None
    np.testing.assert_array_equal(a.joints, b.joints)
    np.testing.assert_array_equal(a.measurements, [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_array_equal(b.measurements, a.measurements)
    np.testing.assert_allclose(a.joints[0], np.deg2rad([10, 20, 30, 40, 50, 60]))


def test_json_keywords_win_over_document_units():
    document = {"angle_unit": "rad", "length_unit": "m", "samples": [sample(L=2)]}
    from_document = read_json(json_text(document))
    from_keywords = read_json(json_text(document), angle_unit="deg", length_unit="mm")
    np.testing.assert_allclose(from_document.joints[0], [10, 20, 30, 40, 50, 60])
    assert from_document.measurements[0, 0] == 2000.0
    np.testing.assert_allclose(from_keywords.joints[0], np.deg2rad([10, 20, 30, 40, 50, 60]))
    assert from_keywords.measurements[0, 0] == 2.0


def test_measurement_keyword_ignores_other_kind():
    text = csv_text("q1,q2,q3,q4,q5,q6,L,x,y,z", "1,2,3,4,5,6,7,8,9,10")
    np.testing.assert_array_equal(read_csv(text, measurement="cable").measurements, [[7]])
    np.testing.assert_array_equal(read_csv(text, measurement="position").measurements, [[8, 9, 10]])
    both = json_text([sample(L=7, xyz=[8, 9, 10])])
    np.testing.assert_array_equal(read_json(both, measurement="cable").measurements, [[7]])
    document = json_text({"measurement": "position", "samples": [sample(L=7, xyz=[8, 9, 10])]})
    np.testing.assert_array_equal(read_json(document).measurements, [[8, 9, 10]])


def test_csv_dialect_variants():
    reference = read_csv(csv_text(HEADER_CABLE, ROW_CABLE))
    variants = [
        csv_text(HEADER_CABLE.replace(",", ";"), ROW_CABLE.replace(",", ";")),
        csv_text(HEADER_CABLE.replace(",", "\t"), ROW_CABLE.replace(",", "\t")),
        csv_text("# robot: irb120", "", " Q1 , q2,q3 ,q4,q5,q6, l ", "", " 1, 2 ,3,4,5,6 , 1000 "),
        csv_text("L,q6,q5,q4,q3,q2,q1", "1000,6,5,4,3,2,1"),
        "\ufeff" + HEADER_CABLE + "\r\n" + ROW_CABLE + "\r\n",
        csv_text(HEADER_CABLE.replace(",", " "), ROW_CABLE.replace(",", " ")),
        csv_text("  q1   q2 q3 q4 q5 q6   L ", " 1  2 3    4 5 6   1000"),   # runs of spaces
    ]
    for text in variants:
        dataset = read_csv(text)
        np.testing.assert_array_equal(dataset.joints, reference.joints)
        np.testing.assert_array_equal(dataset.measurements, reference.measurements)
    spaced = csv_text(HEADER_CABLE.replace(",", " "), ROW_CABLE.replace(",", " "))
    np.testing.assert_array_equal(read_dataset(spaced).measurements, reference.measurements)   # sniffed as CSV


@pytest.mark.parametrize("text, message", [
    (csv_text("q1 q2,q3,q4,q5,q6,L", ROW_CABLE),
     "unknown column(s) 'q1 q2'; expected q1..q6 (n_joints=6), then L (cable) or x, y, z (position), and "
     "optionally split; the header was split at commas, but the cells hold spaces"),
    (csv_text("q1;q2;q3;q4;q5,q6;L", ROW_CABLE.replace(",", ";")),
     "the header was split at semicolons, but the cells hold commas"),
    (csv_text(HEADER_CABLE, ROW_CABLE.replace(",", ";")),
     "row 1 (line 2): expected 7 cells separated by commas (as in the header), got 1"),
    (csv_text(HEADER_CABLE.replace(",", " "), ROW_CABLE),
     "row 1 (line 2): expected 7 cells separated by spaces (as in the header), got 1"),
])
def test_csv_errors_name_the_delimiter(text, message):
    with pytest.raises(DatasetError) as info:
        read_csv(text)
    assert message in str(info.value)


def test_n_joints_keyword():
    dataset = read_csv(csv_text("q1,q2,q3,L", "1,2,3,4"), n_joints=3, angle_unit="rad")
    assert dataset.n_joints == 3 and dataset.dim == 1
    np.testing.assert_array_equal(dataset.joints, [[1, 2, 3]])


@pytest.mark.parametrize("kind", ["str path", "Path", "bytes", "text", "text file", "binary file"])
def test_sources(tmp_path, kind):
    text = csv_text(HEADER_CABLE, ROW_CABLE)
    path = tmp_path / "data.csv"
    path.write_text(text)
    source = {
        "str path": str(path),
        "Path": path,
        "bytes": text.encode(),
        "text": text,
        "text file": io.StringIO(text),
        "binary file": io.BytesIO(text.encode()),
    }[kind]
    np.testing.assert_array_equal(read_csv(source).measurements, [[1000.0]])


def test_missing_file_and_bad_source_type(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_csv(tmp_path / "absent.csv")
    with pytest.raises(TypeError, match="source must be"):
        read_csv(42)


# --- read_dataset ----------------------------------------------------------------------------


def test_read_dataset_dispatch(tmp_path):
    csv_content = csv_text(HEADER_CABLE, ROW_CABLE)
    json_content = json_text([sample(q=[1, 2, 3, 4, 5, 6], L=1000)])
    (tmp_path / "a.csv").write_text(csv_content)
    (tmp_path / "a.JSON").write_text(json_content)
    (tmp_path / "a.txt").write_text(json_content)
    results = [
        read_dataset(tmp_path / "a.csv"),
        read_dataset(tmp_path / "a.JSON"),
        read_dataset(tmp_path / "a.txt"),
        read_dataset(csv_content.encode()),
        read_dataset("  \n" + json_content),
        read_dataset(json_content.encode(), filename="upload.json"),
    ]
    for dataset in results:
        np.testing.assert_array_equal(dataset.measurements, [[1000.0]])
        np.testing.assert_array_equal(dataset.joints, np.deg2rad([[1, 2, 3, 4, 5, 6]]))


def test_read_dataset_filename_wins_and_forwards_keywords():
    json_content = json_text([sample(L=1)])
    with pytest.raises(DatasetError, match="no header|unknown column"):
        read_dataset(json_content.encode(), filename="upload.csv")
    dataset = read_dataset(csv_text(HEADER_CABLE, ROW_CABLE), angle_unit="rad", length_unit="m")
    np.testing.assert_array_equal(dataset.joints, [[1, 2, 3, 4, 5, 6]])
    assert dataset.measurements[0, 0] == 1e6


@pytest.mark.parametrize(
    "content, line, message",
    [
        (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", None, "not a CSV or JSON file"),
        (b"\xff\xfe\xfa binary", None, "not a CSV or JSON file"),
        (b"q1,q2\x00\x01\x02\n", None, "not a CSV or JSON file"),
        ("-1.0\n", 1, "not a CSV or JSON file"),
        ("-1.0 2.0 3.0 4.0 5.0 6.0 7.0\n", 1, "no header: the first line holds numbers"),   # space-separated CSV
        ("hello world\nthis is prose\n", 1, "not a CSV or JSON file"),
    ],
)
def test_read_dataset_rejects_other_content(tmp_path, content, line, message):
    path = tmp_path / "data.bin"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    with pytest.raises(DatasetError, match=message) as info:
        read_dataset(path)
    assert_location(info.value, line=line)


# --- CSV errors ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, message, where",
    [
        ("\n", "empty file", {}),
        ("# only a comment\n\n", "empty file", {}),
        (csv_text("1,2,3,4,5,6,7"), "no header", {"line": 1}),
        (csv_text(HEADER_CABLE, "# no rows"), "no data rows", {"line": 1}),
        (csv_text("q1,q2,q3,q4,L", "1,2,3,4,5"), "missing column(s) 'q5', 'q6'", {"line": 1}),
        (csv_text("q1,q2,q3,q4,q5,q6", ROW_CABLE[:-5]), "missing measurement column(s)", {"line": 1}),
        (csv_text("q1,q2,q3,q4,q5,q6,x,y", ROW_CABLE), "missing column(s) 'z' for measurement 'position'",
         {"line": 1}),
        (csv_text("# header next", "q1,q2,q3,q4,q5,q6,L,x,y,z", ROW_CABLE + ",1,2,3"), "both measurement columns",
         {"line": 2}),
        (csv_text(HEADER_CABLE + ",Q3", ROW_CABLE + ",1"), "duplicate column 'q3'", {"line": 1, "column": "q3"}),
        (csv_text(HEADER_CABLE + ",temp,q7", ROW_CABLE + ",1,2"), "unknown column(s) 'temp', 'q7'", {"line": 1}),
        (csv_text(HEADER_CABLE + ",", ROW_CABLE + ","), "header cell 8 is empty", {"line": 1}),
        (csv_text(HEADER_CABLE, ROW_CABLE, "1,2,3,4,5,6"), "expected 7 cells separated by commas (as in the header), got 6",
         {"row": 2, "line": 3}),
        (csv_text(HEADER_CABLE, ROW_CABLE, "", "# pose 2", "1,2,abc,4,5,6,7"), "not a number: 'abc'",
         {"row": 2, "line": 5, "column": "q3"}),
        (csv_text(HEADER_CABLE, "1,,3,4,5,6,7"), "not a number: ''", {"row": 1, "line": 2, "column": "q2"}),
        (csv_text(HEADER_CABLE, "1,2,3,4,5,6,NaN"), "NaN is not allowed: 'NaN'", {"row": 1, "line": 2, "column": "L"}),
        (csv_text(HEADER_CABLE, "1,2,3,4,5,-inf,7"), "infinite value is not allowed: '-inf'",
         {"row": 1, "line": 2, "column": "q6"}),
        (csv_text(HEADER_CABLE, "1,2,3,4,5,6,1e999"), "infinite value is not allowed",
         {"row": 1, "line": 2, "column": "L"}),
        (csv_text(HEADER_CABLE + ",split", ROW_CABLE + ",train", ROW_CABLE + ",val"),
         "split must be 'train' or 'test', got 'val'", {"row": 2, "line": 3, "column": "split"}),
        (csv_text(HEADER_CABLE + ",split", ROW_CABLE + ",test", ROW_CABLE + ",TEST"), "no row has split 'train'",
         {"column": "split"}),
        (csv_text(HEADER_CABLE, '1,2,"3,4,5,6,7'), "cannot parse the line as CSV", {"row": 1, "line": 2}),
    ],
)
def test_csv_errors(tmp_path, text, message, where):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(DatasetError) as info:
        read_csv(path)
    assert message in str(info.value)
    assert_location(info.value, **where)


def test_csv_measurement_keyword_requires_its_columns():
    with pytest.raises(DatasetError, match="missing column\\(s\\) 'x', 'y', 'z' for measurement 'position'"):
        read_csv(csv_text(HEADER_CABLE, ROW_CABLE), measurement="position")


def test_csv_names_expected_columns_for_n_joints():
    with pytest.raises(DatasetError, match=r"unknown column\(s\) 'q7'; expected q1..q6 \(n_joints=6\)"):
        read_csv(csv_text("q1,q2,q3,q4,q5,q6,q7,L", "1,2,3,4,5,6,7,8"))


@pytest.mark.parametrize(
    "keywords, message",
    [
        ({"angle_unit": "grad"}, "angle_unit must be 'deg' or 'rad', got 'grad'"),
        ({"length_unit": "cm"}, "length_unit must be 'mm' or 'm', got 'cm'"),
        ({"measurement": "laser"}, "measurement must be 'cable', 'position' or 'pose', got 'laser'"),
        ({"n_joints": 0}, "n_joints must be an integer >= 1, got 0"),
    ],
)
@pytest.mark.parametrize("reader", [read_csv, read_json])
def test_bad_keywords(reader, keywords, message):
    with pytest.raises(ValueError) as info:
        reader(csv_text(HEADER_CABLE, ROW_CABLE), **keywords)
    assert not isinstance(info.value, DatasetError)
    assert str(info.value) == message


# --- JSON errors -----------------------------------------------------------------------------

GOOD = [sample(L=1), sample(L=2)]


@pytest.mark.parametrize(
    "document, message, where",
    [
        ('{"samples": [\n  {"q": ]}\n', "not valid JSON", {"line": 2}),
        (42, "expected a JSON object with 'samples' or a list of samples, got 42", {}),
        ({"samples": GOOD, "angle_units": "rad"}, "unknown key(s) 'angle_units'", {}),
        ({"measurement": "cable"}, "missing key 'samples'", {"field": "samples"}),
        ({"samples": {"q": []}}, "expected a list of samples", {"field": "samples"}),
        ({"samples": []}, "no samples", {"field": "samples"}),
        ([], "no samples", {}),
        ({"samples": [sample(L=1), [1, 2]]}, "expected an object", {"row": 2, "field": "samples[1]"}),
        ({"samples": [sample(L=1, temp=20)]}, "unknown key(s) 'temp'", {"row": 1, "field": "samples[0]"}),
        ({"samples": [{"L": 1}]}, "missing key 'q'", {"row": 1, "field": "samples[0].q"}),
        ({"samples": [sample(q=[1, 2, 3, 4, 5], L=1)]}, "expected a list of 6 numbers, got a list of 5",
         {"row": 1, "field": "samples[0].q"}),
        ({"samples": [sample(q="1 2 3 4 5 6", L=1)]}, "expected a list of 6 numbers, got '1 2 3 4 5 6'",
         {"row": 1, "field": "samples[0].q"}),
        ({"samples": GOOD * 2 + [sample(q=[1, 2, "abc", 4, 5, 6], L=1)]}, "not a number: 'abc'",
         {"row": 5, "column": "q3", "field": "samples[4].q[2]"}),
        ({"samples": [sample(q=[1, True, 3, 4, 5, 6], L=1)]}, "not a number: True",
         {"row": 1, "column": "q2", "field": "samples[0].q[1]"}),
        ('[{"q": [1, 2, 3, 4, 5, 6], "L": NaN}]\n', "NaN is not allowed", {"row": 1, "column": "L", "field": "[0].L"}),
        ('[{"q": [1, 2, 3, 4, 5, 6], "L": 1' + "0" * 400 + "}]\n", "infinite value is not allowed",
         {"row": 1, "column": "L", "field": "[0].L"}),
        ([sample(xyz=[1, 2, "3"])], "not a number: '3'", {"row": 1, "column": "z", "field": "[0].xyz[2]"}),
        ([sample(x=1, y=2, z=None)], "not a number: None", {"row": 1, "column": "z", "field": "[0].z"}),
        ([sample(xyz=[1, 2, 3], x=1)], "either 'xyz' or 'x', 'y', 'z'", {"row": 1, "field": "[0]"}),
        ([sample(xyz=[1, 2])], "expected a list of 3 numbers, got a list of 2", {"row": 1, "field": "[0].xyz"}),
        ([sample(L=1), sample(xyz=[1, 2, 3])], "missing key(s) 'L' for measurement 'cable'",
         {"row": 2, "field": "[1]"}),
        ([sample(x=1, y=2)], "missing key(s) 'z' for measurement 'position'", {"row": 1, "field": "[0]"}),
        ([sample(L=1, xyz=[1, 2, 3])], "both measurement keys", {"row": 1, "field": "[0]"}),
        ([sample()], "missing measurement key(s)", {"row": 1, "field": "[0]"}),
        ([sample(L=1, split="train"), sample(L=2)], "'split' must be given in all samples or in none",
         {"row": 2, "field": "[1]"}),
        ([sample(L=1), sample(L=2, split="test")], "'split' must be given in all samples or in none",
         {"row": 2, "field": "[1]"}),
        ({"samples": [sample(L=1, split="train"), sample(L=2, split="dev")]},
         "split must be 'train' or 'test', got 'dev'", {"row": 2, "column": "split", "field": "samples[1].split"}),
        ({"samples": [sample(L=1, split="test")]}, "no sample has split 'train'",
         {"column": "split", "field": "samples"}),
        ({"angle_unit": "grad", "samples": GOOD}, "angle_unit must be 'deg' or 'rad', got 'grad'",
         {"field": "angle_unit"}),
        ({"length_unit": ["mm"], "samples": GOOD}, "length_unit must be 'mm' or 'm'", {"field": "length_unit"}),
        ({"measurement": "laser", "samples": GOOD}, "measurement must be 'cable', 'position' or 'pose'",
         {"field": "measurement"}),
        ({"measurement": "position", "samples": GOOD}, "missing key(s) 'x', 'y', 'z' for measurement 'position'",
         {"row": 1, "field": "samples[0]"}),
    ],
)
def test_json_errors(tmp_path, document, message, where):
    path = tmp_path / "bad.json"
    path.write_text(document if isinstance(document, str) else json_text(document))
    with pytest.raises(DatasetError) as info:
        read_json(path)
    assert message in str(info.value)
    assert_location(info.value, **where)


def test_json_error_message_format():
    document = {"samples": GOOD * 2 + [sample(q=[1, 2, "abc", 4, 5, 6], L=1)]}
    with pytest.raises(DatasetError) as info:
        read_json(json_text(document))
    assert str(info.value) == "row 5, column 'q3', field samples[4].q[2]: not a number: 'abc'"


def test_dataset_error_pickles():
    err = DatasetError("not a number: 'abc'", row=5, line=6, column="q3")
    assert str(err) == "row 5 (line 6), column 'q3': not a number: 'abc'"
    copy = pickle.loads(pickle.dumps(err))
    assert str(copy) == str(err)
    assert (copy.row, copy.line, copy.column, copy.field, copy.reason) == (5, 6, "q3", None, err.reason)


# --- Dataset ---------------------------------------------------------------------------------


def test_dataset_copies_read_only_float64():
    joints = np.zeros((2, 6), dtype=int)
    dataset = Dataset(joints, [[1.0], [2.0]], "cable", ["train", "test"])
    joints[0, 0] = 7
    assert dataset.joints.dtype == np.float64 and dataset.joints[0, 0] == 0
    assert (len(dataset), dataset.n_joints, dataset.dim) == (2, 6, 1)
    for array in (dataset.joints, dataset.measurements, dataset.split):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = array[1]


@pytest.mark.parametrize(
    "arguments, message",
    [
        (([[0.0] * 6], [[1.0]], "laser"), "measurement must be 'cable', 'position' or 'pose'"),
        (([0.0] * 6, [[1.0]], "cable"), "joints must have shape (N, n_joints), got (6,)"),
        (([[0.0] * 6] * 2, [[1.0, 2.0, 3.0]], "position"), "measurements must have shape (2, 3), got (1, 3)"),
        (([[0.0] * 6], [[1.0, 2.0, 3.0]], "cable"), "measurements must have shape (1, 1), got (1, 3)"),
        (([["a"] * 6], [[1.0]], "cable"), "joints must be a real array of shape (N, n_joints)"),
        (([[0.0, np.nan, 0, 0, 0, 0]], [[1.0]], "cable"), "joints must be finite; element (0, 1) is nan"),
        (([[0.0] * 6], [[1.0]], "cable", ["train", "test"]), "split must have shape (1,), got (2,)"),
        (([[0.0] * 6], [[1.0]], "cable", ["Train"]), "split must hold only 'train' or 'test'; element 0 is"),
    ],
)
def test_dataset_validation(arguments, message):
    with pytest.raises(ValueError) as info:
        Dataset(*arguments)
    assert message in str(info.value)


def test_subset_keeps_split():
    dataset = make_dataset("cable", n=8, with_split=True)
    by_index = dataset.subset(np.array([7, 0, 3]))
    np.testing.assert_array_equal(by_index.joints, dataset.joints[[7, 0, 3]])
    np.testing.assert_array_equal(by_index.split, ["test", "train", "test"])
    mask = dataset.split == "train"
    by_mask = dataset.subset(mask)
    assert len(by_mask) == 6 and set(by_mask.split) == {"train"}
    np.testing.assert_array_equal(by_mask.measurements, dataset.measurements[mask])
    assert make_dataset(n=3).subset([2]).split is None


@pytest.mark.parametrize("index", [np.ones(3, dtype=bool), [0.0, 1.0], [[0, 1]]])
def test_subset_rejects_bad_index(index):
    with pytest.raises(ValueError, match="index"):
        make_dataset(n=4).subset(index)


# --- split_indices ---------------------------------------------------------------------------


def test_split_indices_seeded_disjoint_covering():
    train, test = split_indices(50, test_fraction=0.2, seed=3)
    again = split_indices(50, test_fraction=0.2, seed=3)
    other = split_indices(50, test_fraction=0.2, seed=4)
    np.testing.assert_array_equal(train, again[0])
    np.testing.assert_array_equal(test, again[1])
    assert not np.array_equal(test, other[1])
    assert len(test) == 10 and len(train) == 40
    assert np.intersect1d(train, test).size == 0
    np.testing.assert_array_equal(np.union1d(train, test), np.arange(50))
    assert np.all(np.diff(train) > 0) and np.all(np.diff(test) > 0)
    assert train.dtype.kind == "i" and test.dtype.kind == "i"


def test_split_indices_edge_fractions():
    train, test = split_indices(5, test_fraction=0.0)
    np.testing.assert_array_equal(train, np.arange(5))
    assert test.size == 0
    train, test = split_indices(7, test_fraction=0.85, seed=np.random.default_rng(1))  # ceil(5.95)
    assert (train.size, test.size) == (1, 6)


def test_split_indices_uses_given_split():
    dataset = make_dataset(n=8, with_split=True)
    train, test = split_indices(8, test_fraction=0.5, seed=1, split=dataset.split)
    np.testing.assert_array_equal(train, [0, 1, 2, 4, 5, 6])
    np.testing.assert_array_equal(test, [3, 7])


@pytest.mark.parametrize(
    "n, keywords, message",
    [
        (10, {"test_fraction": 1.0}, "test_fraction must be a number with 0 <= test_fraction < 1, got 1.0"),
        (10, {"test_fraction": -0.1}, "test_fraction must be a number with 0 <= test_fraction < 1"),
        (10, {"test_fraction": float("nan")}, "test_fraction must be a number with 0 <= test_fraction < 1"),
        (10, {"test_fraction": "0.2"}, "test_fraction must be a number with 0 <= test_fraction < 1"),
        (1, {"test_fraction": 0.9}, "test_fraction=0.9 leaves no training row out of n=1"),
        (0, {}, "n must be an integer >= 1, got 0"),
        (3, {"split": ["train", "test"]}, "split must have shape (3,), got (2,)"),
        (2, {"split": ["test", "test"]}, "split has no 'train' entry"),
    ],
)
def test_split_indices_errors(n, keywords, message):
    with pytest.raises(ValueError) as info:
        split_indices(n, **keywords)
    assert message in str(info.value)


# --- check_dataset ---------------------------------------------------------------------------

LIMITS_DEG = np.array([[-165, 165], [-110, 110], [-110, 70], [-160, 160], [-120, 120], [-400, 400]])


def limits_dataset(q3_deg):
    joints = np.zeros((len(q3_deg), 6))
    joints[:, 2] = np.deg2rad(q3_deg)
    return Dataset(joints, np.ones((len(q3_deg), 1)), "cable")


def test_check_dataset_accepts_good_data():
    check_dataset(limits_dataset([-110, 0, 70]), joint_limits=np.deg2rad(LIMITS_DEG), n_parameters=3)
    unlimited = np.tile([-np.inf, np.inf], (6, 1))
    check_dataset(limits_dataset([1e4]), joint_limits=unlimited)


def test_check_dataset_names_first_row_outside_limits():
    dataset = limits_dataset([0] * 11 + [75.2, -120, 80])
    with pytest.raises(DatasetError) as info:
        check_dataset(dataset, joint_limits=np.deg2rad(LIMITS_DEG))
    assert str(info.value).startswith(
        "row 12, column 'q3': 75.2 deg is outside the robot's limits [-110, 70] deg (5.2 deg above the limit; "
        "3 row(s) in all are outside the limits)"
    )
    assert_location(info.value, row=12, column="q3")
    names = ["axis1", "axis2", "axis3", "axis4", "axis5", "axis6"]
    with pytest.raises(DatasetError, match=r"row 1, column 'axis3': -120 deg .* \(10 deg below the limit"):
        check_dataset(limits_dataset([-120]), joint_limits=np.deg2rad(LIMITS_DEG), joint_names=names)


@pytest.mark.parametrize(
    "keywords, message",
    [
        ({"joint_limits": np.zeros((5, 2))}, "joint_limits must have shape (6, 2), got (5, 2)"),
        ({"joint_limits": np.tile([1.0, -1.0], (6, 1))}, "joint_limits row 1 has lower > upper"),
        ({"joint_limits": np.full((6, 2), np.nan)}, "joint_limits must be free of NaN"),
        ({"n_parameters": -1}, "n_parameters must be an integer >= 0, got -1"),
        ({"joint_names": ["a", "b"]}, "joint_names must have 6 names, got 2"),
    ],
)
def test_check_dataset_bad_arguments(keywords, message):
    with pytest.raises(ValueError) as info:
        check_dataset(limits_dataset([0]), **keywords)
    assert not isinstance(info.value, DatasetError)
    assert message in str(info.value)


def test_check_dataset_too_few_training_rows():
    with pytest.raises(DatasetError) as info:
        check_dataset(make_dataset("cable", n=10), n_parameters=24)
    assert str(info.value) == ("too few readings: 10 rows (10 readings) for training but 24 parameters to "
                               "identify; need at least 24 training rows (24 readings)")
    with_split = make_dataset("cable", n=12, with_split=True)  # 9 train, 3 test
    check_dataset(with_split, n_parameters=9)
    with pytest.raises(DatasetError, match=r"9 rows \(9 readings\) for training but 10 parameters .* split 'test' not counted"):
        check_dataset(with_split, n_parameters=10)


def test_position_rows_count_three_readings():
    """30 poses of 3-D data: 24 training rows give 72 readings, enough for 33 parameters."""
    rng = np.random.default_rng(0)
    data = Dataset(rng.uniform(-1, 1, (30, 6)), rng.normal(0, 100, (30, 3)), "position",
                   split=np.array(["train"] * 24 + ["test"] * 6, dtype=object))
    check_dataset(data, n_parameters=33)
    check_dataset(data, n_parameters=72)
    with pytest.raises(DatasetError) as info:
        check_dataset(data, n_parameters=73)
    assert str(info.value).startswith("too few readings: 24 rows (72 readings, 3 per row) for training but 73 "
                                      "parameters to identify; need at least 25 training rows (73 readings)")
    with pytest.raises(DatasetError, match=r"only 3 distinct pose\(s\) \(9 readings\) among 4 rows, 4 needed "
                                           r"\(10 readings\)"):
        check_distinct_poses(Dataset(data.joints[[0, 1, 2, 2]], data.measurements[:4], "position"), 10)
    check_distinct_poses(Dataset(data.joints[[0, 1, 2, 2]], data.measurements[:4], "position"), 9)


# --- real data -------------------------------------------------------------------------------


def test_reads_real_laser_tracker_data(lasertracker_dir):
    joint_lines = (REAL_DATA / "joints_deg.txt").read_text().split("\n")
    smr_lines = (REAL_DATA / "smr1_mm.txt").read_text().split("\n")
    rows = [",".join(q.split() + p.split()) for q, p in zip(joint_lines, smr_lines) if q.strip()]
    text = csv_text("q1,q2,q3,q4,q5,q6,x,y,z", *rows)
    dataset = read_csv(text)
    assert dataset.measurement == "position"
    assert dataset.joints.shape == (982, 6) and dataset.measurements.shape == (982, 3)
    np.testing.assert_allclose(dataset.joints, np.deg2rad(np.loadtxt(REAL_DATA / "joints_deg.txt")), rtol=1e-15)
    np.testing.assert_array_equal(dataset.measurements, np.loadtxt(REAL_DATA / "smr1_mm.txt"))
    assert np.all(np.abs(dataset.joints) < 2 * np.pi)
    check_dataset(dataset, joint_limits=np.deg2rad(LIMITS_DEG), n_parameters=24)

"""Results are checked before they are reported or stored: non-finite or absurd is a failure."""
import numpy as np
import pytest

from calib_core.calibrate import ResultError, check_run, run_calibration
from calib_core.io.checks import check_distinct_poses, check_measurement_values, check_units
from calib_core.io.dataset import Dataset
from calib_core.io.errors import DatasetError
from calib_core.simulate.session import simulate


@pytest.fixture(scope="module")
def run():
    data, truth = simulate("paper", seed=0)
    return run_calibration(data, truth.robot, truth.run_spec)


def test_a_good_run_passes(run):
    check_run(run)


def test_non_finite_estimate_fails_naming_the_parameter(run):
    values = run.calibrator.result_.values
    i = int(np.flatnonzero(run.prepared.model.mask)[0])
    saved = values[i]
    values[i] = np.nan
    try:
        with pytest.raises(ResultError, match=f"non-finite estimates for {run.prepared.model.params.names[i]}"):
            check_run(run)
    finally:
        values[i] = saved


@pytest.mark.parametrize("value, message", [(np.nan, "predicts non-finite values for 1 test point"),
                                            (2.3e149, "test RMSE .* mm is absurd")])
def test_non_finite_or_absurd_errors_fail(run, value, message):
    errors = run.errors["after"]["test"]
    saved = errors.copy()
    errors[0] = value
    try:
        with pytest.raises(ResultError, match=message):
            check_run(run)
    finally:
        errors[:] = saved


def _cable(joints_deg, lengths):
    return Dataset(np.radians(np.asarray(joints_deg, float)), np.asarray(lengths, float)[:, None], "cable")


def test_non_positive_cable_length_names_row():
    d = _cable([[10 * i, 20, 30, 40, 50, 60] for i in range(4)], [500, 0, 600, -1])
    with pytest.raises(DatasetError, match=r"row 2, column 'L': a cable length must be positive, got 0 mm \(2 row"):
        check_measurement_values(d)


def test_repeated_poses_name_the_first_repeat():
    d = _cable([[10, 20, 30, 40, 50, 60]] * 5 + [[11, 20, 30, 40, 50, 60]], [500] * 6)
    with pytest.raises(DatasetError, match=r"row 2: it repeats row 1; only 2 distinct pose\(s\) among 6 rows, 3 needed"):
        check_distinct_poses(d, 3)
    check_distinct_poses(d, 2)


@pytest.mark.parametrize("joints, lengths, units, message", [
    ([[0.1, 0.2, -0.3, 1.0, 2.0, -3.0]] * 2, [500, 600], ("deg", "mm"), "look like radians"),
    ([[10, 20, 30, 40, 50, 60]] * 2, [0.5, 0.6], ("deg", "mm"), "look like metres"),
    ([[10, 20, 30, 40, 50, 60]] * 2, [500e3, 6e5], ("deg", "m"), "look like mm"),
])
def test_unit_plausibility(joints, lengths, units, message):
    d = _cable(joints, lengths)
    if units[1] == "m":
        d = Dataset(d.joints, d.measurements * 1000, "cable")
    with pytest.raises(DatasetError, match=message):
        check_units(d, angle_unit=units[0], length_unit=units[1])


def test_plausible_units_pass():
    check_units(_cable([[10, -20, 30, 40, 50, 60], [0, 5, 0, 0, 0, 0]], [500, 620]), angle_unit="deg", length_unit="mm")

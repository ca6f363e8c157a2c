"""On the real IRB120 tracker data, phys's URDF is no worse than lm's on held-out rows.

The URDF is read back with the test's own forward kinematics, the tracker frame registered on the
training rows (Kabsch + LM refine), the RMSE taken on the test rows; both splits of
benchmarks/bench_export.py (random 785/197, and rows 1-800 / 801-982).
"""
import numpy as np
import pytest

from calib_core.calibrate import run_calibration
from calib_core.use.export import export
from calib_core.use.model_file import CalibratedModel, model_document
from calib_core.use.registration import register_frame
from calib_core.models.robots import load_robot
from calib_core.runspec import RunSpec, Split
from tests.core.urdf_reference import first_rows_split, held_out_rmse


@pytest.mark.parametrize("split", ["random", "rows"])
def test_phys_urdf_is_no_worse_than_lm_urdf_on_held_out_rows(real_position, split):
    if split == "random":
        data, options = real_position, RunSpec(split=Split(seed=0))
    else:
        data = first_rows_split(real_position)
        options = RunSpec(split=Split(test_fraction=None))
    scores = {}
    for key in ("lm", "phys"):
        run = run_calibration(data, load_robot("irb120"), options.with_method(key))
        model = CalibratedModel(model_document(run))
        scores[key] = held_out_rmse(export(model, "urdf"), run.prepared.train, run.prepared.test)
        if key == "phys":
            # what phys's URDF held before: its geometric part alone, far worse than lm's
            train, test = run.prepared.train, run.prepared.test
            frame = register_frame(model.tool_positions_geometric(train.joints), train.measurements)
            e = np.linalg.norm(frame.apply(model.tool_positions_geometric(test.joints)) - test.measurements, axis=1)
            assert np.sqrt(np.mean(e ** 2)) > scores["lm"] + 0.05
            assert model.document["export_geometry"]["candidates"]["lm"]["test"]["rmse"] == \
                pytest.approx(scores["lm"], abs=1e-6)
    print(split, scores)
    assert scores["phys"] <= scores["lm"] + 1e-6

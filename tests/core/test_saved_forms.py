"""Each method owns its saved form: the block a model file loads is the fitted method's own
predictor (same classes, same code), so a file predicts exactly what the method does."""
import json
from dataclasses import replace

import numpy as np
import pytest

from calib_core.methods import algorithm_keys
from calib_core.calibrate import run_calibration
from calib_core.use.model_file import CalibratedModel, model_document
from calib_core.simulate.presets import PRESETS
from calib_core.simulate.session import simulate
from tests.core.test_contract import FAST


@pytest.fixture(scope="module")
def session():
    return simulate(replace(PRESETS["laser-tracker"], n_poses=60), seed=11)


def _tree(block) -> list:
    """The block classes of a predictor, depth first (its non-geometric parts and the block itself)."""
    return [type(block)] + [type(b) for b in block.blocks()]


@pytest.mark.parametrize("key", algorithm_keys())
def test_the_file_loads_the_methods_own_predictor(key, session):
    data, truth = session
    run = run_calibration(data, truth.robot, truth.run_spec.with_method(key, FAST.get(key, {})))
    fitted = run.calibrator.predictor()
    loaded = CalibratedModel(json.loads(json.dumps(model_document(run)))).predictor
    assert _tree(loaded) == _tree(fitted)
    q = run.prepared.train.joints          # inside the calibrated region: nothing is held at a range end
    np.testing.assert_array_equal(loaded.predict(q), run.calibrator.predict(q))

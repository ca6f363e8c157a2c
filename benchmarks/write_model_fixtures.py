"""Write the model-file fixtures of tests/core/test_model_file_fixtures.py (run once per format change).

For every method and both measurements: fit on a simulated 60-pose session (seed 7, the contract
suite's fast options), save the model file, and store 50 joint vectors with the prediction the
fitted estimator gave for them. The test loads these files with today's code and checks the
predictions to 1e-9 mm, so a refactor of the saved forms cannot change what an old file predicts.

    PYTHONPATH=. python benchmarks/write_model_fixtures.py tests/core/fixtures/model_files_2026-12-18
"""
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from calib_core.methods import algorithm_keys
from calib_core.calibrate import run_calibration
from calib_core.use.model_file import model_document
from calib_core.simulate.presets import PRESETS
from calib_core.simulate.session import simulate
from tests.core.test_contract import FAST


def main(out_dir: str) -> None:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    q = np.random.default_rng(1).uniform(-1.0, 1.0, size=(50, 6))
    for measurement, preset in (("cable", "paper"), ("position", "laser-tracker")):
        data, truth = simulate(replace(PRESETS[preset], n_poses=60), seed=7)
        for key in algorithm_keys():
            run = run_calibration(data, truth.robot, truth.run_spec.with_method(key, FAST.get(key, {})))
            doc = model_document(run)
            check = {"joints_rad": q.tolist(), "predict": run.calibrator.predict(q).tolist()}
            (out / f"{key}-{measurement}.json").write_text(json.dumps(doc))
            (out / f"{key}-{measurement}.check.json").write_text(json.dumps(check))
            print(key, measurement, flush=True)


if __name__ == "__main__":
    main(sys.argv[1])

"""The geometry a URDF or DH table holds for a method whose correction is not geometric.

A URDF joint origin and a DH row hold geometry only. A method's own geometric part is not the
best such geometry: ``phys`` splits its correction between the kinematics and joint-angle terms,
a network method between a first-order term ``J(q) beta`` and the network, so the geometric part
alone can be worse than the nominal robot. Two candidates, computed when the model file is saved:

* ``fitted``: every identified parameter of the geometric model (kinematics, tool, and the
  tracker frame or the cable anchor and offset) fitted by Levenberg-Marquardt (analytic Jacobian,
  all poses in one batch) to the whole model's own predicted measurements over the training
  poses and a dense uniform sample of the calibrated region (the per-joint ranges of the training
  joints); the sample weighs ``dense_share`` of the training poses in all. For tracker data the
  fit to predicted tracker coordinates with a free frame is the fit to the model's tool points in
  the base frame up to a rigid motion.
* ``lm``: the Levenberg-Marquardt geometry of the training measurements (same start, same
  identified parameters), as ``armcal calibrate --algorithm lm`` gives it.

Each is scored the way its URDF is used: the sensor set-up (tracker frame, or anchor and offset)
registered on the training rows, then the errors on the training and the test rows. The lower
training RMSE is exported; the test rows are only reported.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from calib_core.analysis import metrics
from calib_core.io.dataset import Dataset
from calib_core.models.kinematics import forward_tools
from calib_core.methods.least_squares import levenberg_marquardt
from calib_core.models.measurement import CalibrationModel
from calib_core.use.registration import euler_zyx, register_anchor, register_frame

N_DENSE = 2000
DENSE_SHARE = 0.1


def tool_points(geometry: CalibrationModel, values: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """Every target's point (N, K, 3) mm, base frame, of the geometric model at full ``values``."""
    k = geometry.n_kin
    tools = values[k:k + 3 * geometry.n_targets].reshape(-1, 3)
    return forward_tools(geometry.chain, values[:k], joints, tools)[1]


def registered_values(geometry: CalibrationModel, values: np.ndarray, data: Dataset) -> np.ndarray:
    """``values`` (n_full,) with the sensor set-up registered on ``data`` (kinematics and tools kept;
    the tracker frame on every target's point, a pose's orientation left out)."""
    k, out = geometry.n_kin, np.array(values, dtype=float)
    points = tool_points(geometry, out, data.joints)
    if geometry.measurement != "cable":
        frame = register_frame(points.reshape(-1, 3), data.points().reshape(-1, 3))
        out[-6:-3] = euler_zyx(geometry.base2tracker.T @ frame.M)
        out[-3:] = frame.t
    else:
        points = points[:, 0]
        fit_offset = bool(geometry.mask[k + 6])
        anchor = register_anchor(points, data.measurements, out[k + 3:k + 6], out[k + 6], fit_offset=fit_offset)
        out[k + 3:k + 6], out[k + 6] = anchor.anchor, anchor.offset
    return out


def fit_to_predictions(geometry: CalibrationModel, predict: Callable[[np.ndarray], np.ndarray],
                       train_joints: np.ndarray, *, n_dense: int = N_DENSE, dense_share: float = DENSE_SHARE,
                       seed: int = 0, max_iter: int = 100) -> np.ndarray:
    """Full values (n_full,) of ``geometry``'s identified parameters fitted to ``predict(q)``.

    Parameters
    ----------
    geometry : CalibrationModel
        Start values and the identified mask.
    predict : callable
        The whole model's measurements (N, dim) mm for joints (N, nj) rad.
    train_joints : ndarray (N, nj) rad
        The training poses; their per-joint ranges bound the dense sample.
    n_dense, dense_share : int, float
        Size of the dense sample and its total weight relative to the training poses.
    """
    rng = np.random.default_rng(seed)
    lo, hi = train_joints.min(axis=0), train_joints.max(axis=0)
    joints = np.vstack([train_joints, rng.uniform(lo, hi, size=(n_dense, train_joints.shape[1]))])
    weight = np.concatenate([np.ones(len(train_joints)),
                             np.full(n_dense, dense_share * len(train_joints) / max(n_dense, 1))])
    target = predict(joints)
    sw = np.sqrt(weight)[:, None]

    def fun_jac(x):
        pred, J = geometry.jacobian(x, joints)
        r = (sw * (pred - target)).ravel()
        return r, (sw[:, :, None] * J).reshape(len(r), -1)

    return geometry.full(levenberg_marquardt(fun_jac, geometry.x0, max_iter=max_iter).x)


def urdf_errors(geometry: CalibrationModel, values: np.ndarray, register_on: Dataset,
                data: Dataset) -> np.ndarray:
    """Errors (N K,) mm on ``data`` (every target's reading, a pose's position) of the geometry at
    ``values`` with its set-up registered on ``register_on`` (what a URDF of it scores once the
    sensor is registered)."""
    v = registered_values(geometry, values, register_on)
    return np.ravel(metrics.target_errors(data.measurements, geometry.predict_full(v, data.joints),
                                          measurement=geometry.measurement, n_targets=geometry.n_targets))


def choose(geometry: CalibrationModel, predict: Callable[[np.ndarray], np.ndarray], lm_values: np.ndarray,
           train: Dataset, test: Dataset, **fit_options) -> dict:
    """The exported geometry: ``{"source": "fitted"|"lm", "values", "candidates": {name: {"train":
    M, "test": M}}, "dense": {...}}``, M the metrics (mm) with the set-up registered on ``train``."""
    fitted = fit_to_predictions(geometry, predict, train.joints, **fit_options)
    candidates, scores = {"fitted": fitted, "lm": np.asarray(lm_values, float)}, {}
    for name, values in candidates.items():
        scores[name] = {split: metrics.summarize(urdf_errors(geometry, values, train, data))
                        for split, data in (("train", train), ("test", test))}
    source = min(candidates, key=lambda name: scores[name]["train"]["rmse"])
    return {"source": source, "values": registered_values(geometry, candidates[source], train),
            "candidates": scores,
            "dense": {"n": int(fit_options.get("n_dense", N_DENSE)),
                      "share": float(fit_options.get("dense_share", DENSE_SHARE)),
                      "region": "per-joint ranges of the training joints"}}


__all__ = ["choose", "fit_to_predictions", "urdf_errors", "registered_values", "tool_points",
           "N_DENSE", "DENSE_SHARE"]

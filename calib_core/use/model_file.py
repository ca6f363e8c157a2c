"""The calibrated model file: everything needed to predict, as portable versioned JSON.

A model file (``format: "armcal-model"``, ``version: 1``; no pickle) holds

* ``robot``: the nominal robot model file (mm, deg; :func:`robots.parse_robot` reads it);
* ``parameters``: the full parameter vector's ``names``, ``units`` ('mm' or 'rad'), ``groups``,
  ``nominal`` and ``identified`` flags, and ``base2tracker_fixed`` (3x3, the fixed part of a
  tracker rotation; identity for cable data);
* ``geometry``: the calibrated geometric model, ``values`` in the order of ``parameters.names``
  (mm, rad; kinematics, then one tool point per target, then the setup: anchor and cable offset,
  or a pose model's tool frame and the tracker frame);
* ``setup``: the same setup in readable form (mm): ``tool`` (one unnamed target) or ``tools``
  (``{name: [x, y, z]}``, every target's point in the flange frame; three or more fix the
  flange frame), a pose model's ``tool_frame`` (4x4, the measured frame in the flange frame),
  ``base2tracker`` (4x4) or the cable's ``anchor`` and ``cable_offset``;
* ``predictor``: a tree of typed blocks that gives the method's prediction of the measurement;
  ``non_geometric``: one line per block that is not plain geometry (type, name, what it corrects);
* ``metrics``: ``after`` (the whole predictor) and ``geometric`` (``geometry`` alone) on the
  training and test splits (mm), so an export can say what leaving out a block costs.

Fields added within version 1 (a file without them still loads; its exports and validations
fall back to ``geometry`` and the nominal parameters):

* ``parameters.targets`` (the K target names of a multi-target model; absent or null: one
  unnamed target) and ``parameters.orientation_weight`` (a pose model's mm per degree, see
  :mod:`calib_core.io.dataset`; absent: 1);
* ``region``: the calibrated region, ``unit`` 'rad', ``joint_min`` and ``joint_max`` (nj,) and
  ``training_joints`` (N, nj): where the model was fitted (validation warns on repeated poses);
* ``baseline``: ``values`` (n_full,) of the nominal robot with the set-up fitted on the training
  rows (the run's "before" model), the reference a validation shows beside the model;
* ``export_geometry``: what a URDF or DH table holds (:mod:`export_geometry`): ``source``
  'method' (the geometry above; a geometric method), 'fitted' or 'lm', ``values`` (n_full,),
  ``candidates`` (each one's metrics, set-up registered on the training rows) and ``dense``.

Blocks (``{"type": ..., "name": ...}``; arrays as nested lists, internal units mm and rad):

``kinematic``
    ``values`` (n_full,): a geometric model; the prediction is the measurement model's.
``residual_network``
    ``base`` block plus ``y_scale * mean_k net_k(features(q))`` plus ``basis(q) @ beta`` (the
    geometric term ``J(q) scale`` of ``basis.values`` in the ``basis.mask`` parameters).
``rbf_network``
    ``base`` block plus Gaussian units on standardised features, linear ``coef`` (+ basis).
``joint_error_network``
    ``kinematic`` ``values`` at the corrected joints ``q + angle_scale * net(features(q))``,
    plus the geometric basis term.
``weighted_median``
    per measurement coordinate, the median of the ``members``' predictions weighted by ``votes``.
``joint_errors``
    ``kinematic`` ``values`` at the corrected joints ``q + dq(q)``, ``dq_j = sum_k value_k f_k(q)``
    over ``terms``: named physical parameters ``{name, joint, function, unit, value, std}``
    (``phys``: gravity compliance of joints 2-3 and joint-angle harmonics; ``function`` such as
    ``cos(q2)``, ``sin(2q4)`` or ``cos((q2+q3))``, ``unit`` 'deg' or 'rad', ``joint`` from 1);
    optionally ``tool_tilt`` ``{model, unit, names, values, std}``: the tool's tilt under its
    weight (:mod:`calib_core.models.tool_tilt`; phys on several reflectors), which moves every tool
    point (a file without it has none).
``shifted_joints``
    the ``network`` block evaluated at ``q + dq(q)``, dq from the ``joint_errors`` block (plus that
    block's tool tilt).
``robot_model``
    the ``block`` on another parameterisation of the same arm: its own ``robot`` and ``parameters``
    (as the file's), the same measurement and set-up (an ``em`` member on the MDH file).
``stack``
    ``sum_m weight_m member_m(q)`` over ``members`` (``{name, weight, block}``; ``em``'s
    cross-validated stacking or selection).

The network blocks and ``joint_errors`` carry ``ranges_deg`` ([[low, high], ...] per joint, deg):
the calibrated region of the method. Outside it a network is evaluated at the joints held within
the ranges (its correction is held at their ends; the geometric term is not) and ``joint_errors``
holds its harmonics there; a block without ``ranges_deg`` (older files) does neither.

This module is the envelope (the document's fields, set-up, region, layout, loading and saving);
each block type is read, written and evaluated by its method's own code, next to the method
(:mod:`calib_core.methods.blocks` is their registry): a fitted method's ``predictor()`` is the
same block object a file loads, ``to_block()`` writes it and ``from_dict(d, ctx, where)`` reads it.
A new method defines its block class with :func:`register_block` and returns it from its
``predictor()`` (a method composing a block of other fitted parts may instead override
``model_block(encode)``, ``encode(other)`` encoding a nested calibrator or model); nothing here
changes. A block type a reader does not know is an error naming it, never a silent fallback.
"""
from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np

from calib_core.use import export_geometry as _export_geometry
from calib_core.analysis import metrics as _metrics
from calib_core.methods.blocks import (Context, KinematicBlock, ModelFileError, layout, load_block,
    read_array, read_field, register_block)
from calib_core.methods.lm import LevenbergMarquardt
from calib_core.jsonable import jsonable
from calib_core.io.dataset import ORIENTATION_SCALE
from calib_core.models.frames import make_frames
from calib_core.models.kinematics import forward, forward_frames, forward_tools
from calib_core.models.measurement import CalibrationModel, kabsch, nearest_rotation, tracker_rotation
from calib_core.models.parameters import to_display
from calib_core.analysis.region import Region

FORMAT = "armcal-model"
VERSION = 1


def encode(fitted) -> dict:
    """The block dictionary (JSON types) of a fitted method (its ``model_block(encode)``: every
    calibrator's is its predictor's ``to_block()``) or of a CalibrationModel (``kinematic``).

    Raises
    ------
    ModelFileError
        For a method with no block (naming it): its prediction would not travel.
    """
    if isinstance(fitted, CalibrationModel):
        return jsonable(KinematicBlock(fitted).to_block())
    return jsonable(fitted.model_block(encode))


# ---------------------------------------------------------------------------------------------
# the loaded model

def _describe(block) -> str:
    what = {"residual_network": "a network of the joint angles adds a correction to each measurement",
            "rbf_network": "an RBF network of the joint angles adds a correction to each measurement",
            "joint_error_network": "a network of the joint angles corrects the joint angles before the "
                                   "kinematics, plus a first-order geometric term",
            "weighted_median": "the prediction is the weighted median of several members"}
    return what.get(block.type_name, getattr(block, "description", f"a {block.type_name} block"))


def each_once(texts: list[str]) -> str:
    """The texts joined by '; ', each once in first-seen order, a repeated one with its count: the
    blocks of an ensemble's members (:attr:`CalibratedModel.non_geometric`, ``.transfer``) often
    say the same."""
    return "; ".join(text if n == 1 else f"{text} ({n} such blocks)" for text, n in Counter(texts).items())


class CalibratedModel:
    """A calibrated model read from a model file: predicts measurements and tool points.

    Attributes
    ----------
    geometry : CalibrationModel
        The calibrated geometric model (robot, measurement, parameter values, identified mask).
    predictor : block
        The method's whole prediction (see the module docstring).
    document : dict
        The file's content (JSON types).
    """

    def __init__(self, document: dict):
        self.document = document
        if not isinstance(document, dict) or document.get("format") != FORMAT:
            raise ModelFileError(f"format: expected {FORMAT!r} (an ArmCal model file)")
        version = document.get("version")
        if version != VERSION:
            raise ModelFileError(f"version: this reader knows version {VERSION}, the file is {version!r}")
        measurement = read_field(document, "measurement", "model file")
        template = layout(document.get("robot"), measurement, read_field(document, "parameters", "model file"))
        self.context = Context(template)
        geometry = read_field(document, "geometry", "model file")
        self.geometry = self.context.model(read_field(geometry, "values", "geometry"))
        self.predictor = load_block(read_field(document, "predictor", "model file"), self.context)
        self.region = _region(document.get("region"), template.robot.n_joints)
        self.calibrated_region = None if self.region is None else Region.fit(self.region["training_joints"])
        baseline = document.get("baseline")
        self.baseline = None if baseline is None else \
            self.context.model(read_field(baseline, "values", "baseline"))
        exported = document.get("export_geometry")
        if exported is None or exported.get("source") == "method":
            self.export_geometry = self.geometry
        else:
            self.export_geometry = self.context.model(read_field(exported, "values", "export_geometry"))

    @classmethod
    def load(cls, path) -> "CalibratedModel":
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise ModelFileError(f"{path}: {exc.strerror}") from None
        try:
            return cls(json.loads(text))
        except json.JSONDecodeError as exc:
            raise ModelFileError(f"{path}: not JSON ({exc.msg} at line {exc.lineno})") from None

    @property
    def robot(self):
        return self.geometry.robot

    @property
    def measurement(self) -> str:
        return self.geometry.measurement

    @property
    def non_geometric(self) -> list[dict]:
        """The blocks that are not plain geometry: ``{"type", "name", "corrects"}``."""
        return [{"type": b.type_name, "name": b.name, "corrects": _describe(b)} for b in self.predictor.blocks()]

    @property
    def transfer(self) -> list[dict]:
        """What carries to another tool point: per non-geometric block ``{"type", "name",
        "transfer"}`` (the geometry always moves with the tool)."""
        return [{"type": b.type_name, "name": b.name, "transfer": b.transfer} for b in self.predictor.blocks()
                if b.type_name not in ("stack", "weighted_median")]

    def in_region(self, joints: np.ndarray) -> np.ndarray | None:
        """True (N,) for poses inside the calibrated region (:meth:`Region.inside`); None for a
        file written before ArmCal stored its training joints."""
        if self.calibrated_region is None:
            return None
        return self.calibrated_region.inside(_joints(joints, self.robot.n_joints))

    @property
    def is_geometric(self) -> bool:
        return isinstance(self.predictor, KinematicBlock)

    @property
    def tool(self) -> np.ndarray:
        """Calibrated tool point in the flange frame (3,), mm (the first target's)."""
        return self.geometry.values[self.geometry.n_kin:self.geometry.n_kin + 3].copy()

    @property
    def targets(self) -> tuple:
        """The targets' names; ``('tool',)`` for one unnamed target."""
        return self.geometry.target_names

    @property
    def tools(self) -> np.ndarray:
        """Every target's calibrated point in the flange frame (K, 3), mm."""
        return self.geometry.tools

    def target_index(self, target: str | None) -> int:
        """The column of target ``target`` (None: the first); ValueError naming the targets."""
        if target is None:
            return 0
        if target not in self.targets:
            raise ValueError(f"target: the model has no target {target!r}; it has {', '.join(self.targets)}")
        return self.targets.index(target)

    @property
    def kinematics(self) -> np.ndarray:
        """Calibrated kinematic parameter vector (n_kin,), mm and rad."""
        return self.geometry.values[:self.geometry.n_kin].copy()

    def base2tracker(self) -> tuple[np.ndarray, np.ndarray]:
        """Tracker frame: ``y = M p + t`` with M (3, 3), t (3,) mm (position and pose data only)."""
        v = self.geometry.values
        return self.geometry.base2tracker @ tracker_rotation(v[-6:-3]), v[-3:].copy()

    def predict(self, joints: np.ndarray) -> np.ndarray:
        """The method's predicted measurements (N, dim) mm for joints (N, nj) rad."""
        return self.predictor.predict(_joints(joints, self.robot.n_joints))

    def predict_geometric(self, joints: np.ndarray) -> np.ndarray:
        """Measurements (N, dim) of the calibrated geometry alone."""
        return self.geometry.predict(None, _joints(joints, self.robot.n_joints))

    def tool_positions_geometric(self, joints: np.ndarray) -> np.ndarray:
        """Tool points (N, 3) mm in the robot base frame from the calibrated geometry (the first target's)."""
        return forward(self.geometry.chain, self.kinematics, _joints(joints, self.robot.n_joints), self.tool)

    def target_positions(self, joints: np.ndarray, *, geometric: bool = False) -> np.ndarray:
        """Every target's point (N, K, 3) mm in the robot base frame, as calibrated (see
        :attr:`tool_prediction`), or with ``geometric`` from the calibrated geometry alone."""
        q = _joints(joints, self.robot.n_joints)
        if geometric or self.is_geometric or self.tool_prediction == "geometric":
            return forward_tools(self.geometry.chain, self.kinematics, q, self.tools)[1]
        if hasattr(self.predictor, "tool_points"):
            return np.stack([self.predictor.tool_points(q, tool) for tool in self.tools], axis=1)
        M, t = self.base2tracker()
        K = len(self.targets)
        return (self.predict(q)[:, :3 * K].reshape(len(q), K, 3) - t) @ M

    @property
    def flange_prediction(self) -> str:
        """How :meth:`flange_poses` gets the flange orientation: 'measured' from the predicted
        measured frame (pose model) or from three or more targets' predicted points (a rigid fit),
        'joints' the geometry at the predictor's corrected joints (``phys``), else 'geometric'."""
        if self.tool_prediction == "full" and (self.measurement == "pose" or len(self.targets) >= 3):
            return "measured"
        return "joints" if self.is_geometric or hasattr(self.predictor, "tool_points") else "geometric"

    def flange_poses(self, joints: np.ndarray) -> np.ndarray:
        """Calibrated flange poses (N, 4, 4) mm in the robot base frame (see :attr:`flange_prediction`)."""
        q = _joints(joints, self.robot.n_joints)
        if self.flange_prediction != "measured":
            shift = self.predictor.joint_errors(q) if hasattr(self.predictor, "tool_points") else 0.0
            return forward_frames(self.geometry.chain, self.kinematics, q + shift)
        points = self.target_positions(q)
        if self.measurement == "pose":
            M, _ = self.base2tracker()
            frame = self.predict(q)[:, 3:].reshape(len(q), 3, 3) / (ORIENTATION_SCALE * self.geometry.orientation_weight)
            R = M.T @ nearest_rotation(frame) @ self.geometry.tool_rotation.T
            return make_frames(R, points[:, 0] - R @ self.tool)
        R, t = kabsch(np.broadcast_to(self.tools, points.shape), points)
        return make_frames(R, t)

    def flange_frames(self, joints: np.ndarray) -> np.ndarray:
        """Flange poses (N, 4, 4) mm in the base frame from the calibrated geometry."""
        return forward_frames(self.geometry.chain, self.kinematics, _joints(joints, self.robot.n_joints))

    @property
    def tool_prediction(self) -> str:
        """'full' when :meth:`tool_positions` carries every block's correction, else 'geometric'.

        A 3-D tracker model maps its predicted measurement back to the base frame, so every
        block counts; a cable model's corrections act on lengths, which give no point, except
        joint-angle corrections alone (``joint_errors``), which give the point at the corrected joints.
        """
        return "full" if self.measurement in ("position", "pose") or self.is_geometric or \
            hasattr(self.predictor, "tool_points") else "geometric"

    def tool_positions(self, joints: np.ndarray, tool=None, target: str | None = None) -> np.ndarray:
        """Tool points (N, 3) mm in the robot base frame, as calibrated (see :attr:`tool_prediction`):
        of the target named ``target`` (default the first) of a multi-target or pose model.

        A predictor that corrects the joints only (``joint_errors``) gives its points directly,
        the forward kinematics at the corrected joints, for cable and tracker data alike. With
        ``tool`` (3,) mm in the flange frame: the points of that other tool from what transfers
        (:attr:`transfer`; for a cable model's length corrections: the geometry's).
        """
        q = _joints(joints, self.robot.n_joints)
        k = self.target_index(target)
        if tool is not None:
            tool = np.asarray(tool, dtype=float)
            if tool.shape != (3,) or not np.all(np.isfinite(tool)):
                raise ValueError(f"tool: expected three finite numbers (mm, flange frame), got {tool!r}")
            if hasattr(self.predictor, "tool_points"):
                return self.predictor.tool_points(q, tool)
            if self.measurement == "cable":
                return forward(self.geometry.chain, self.kinematics, q, tool)
            M, t = self.base2tracker()
            return (self.predictor.predict_for_tool(q, tool) - t) @ M
        if len(self.targets) > 1 or self.measurement == "pose":
            return self.target_positions(q)[:, k]
        if self.is_geometric or self.tool_prediction == "geometric":
            return self.tool_positions_geometric(q)
        if hasattr(self.predictor, "tool_points"):
            return self.predictor.tool_points(q)
        M, t = self.base2tracker()
        return (self.predict(q) - t) @ M

    @property
    def metrics(self) -> dict:
        return self.document.get("metrics", {})

    def nominal_model(self) -> CalibrationModel:
        """The nominal robot: the stored ``baseline`` (nominal kinematics, set-up fitted on the
        training rows), or for an older file the nominal parameters with the calibrated set-up."""
        if self.baseline is not None:
            return self.baseline
        k = self.geometry.n_kin
        values = self.geometry.values.copy()
        t = k + 3 * len(self.targets)
        values[:t] = self.geometry.params.nominal[:t]
        return self.geometry.with_values(values)


def _region(d, n_joints: int) -> dict | None:
    """The ``region`` field checked: joint_min, joint_max (nj,) and training_joints (N, nj), rad."""
    if d is None:
        return None
    if d.get("unit", "rad") != "rad":
        raise ModelFileError(f"region.unit: expected 'rad', got {d.get('unit')!r}")
    out = {k: read_array(read_field(d, k, "region"), f"region.{k}", (n_joints,)) for k in ("joint_min", "joint_max")}
    joints = read_array(read_field(d, "training_joints", "region"), "region.training_joints")
    if joints.ndim != 2 or joints.shape[1] != n_joints:
        raise ModelFileError(f"region.training_joints: expected rows of {n_joints} joint angles")
    return {**out, "training_joints": joints}


def _joints(joints, n_joints: int) -> np.ndarray:
    q = np.asarray(joints, dtype=float)
    if q.ndim != 2 or q.shape[1] != n_joints:
        raise ValueError(f"joints: expected shape (N, {n_joints}), got {q.shape}")
    return q


# ---------------------------------------------------------------------------------------------
# writing

def _setup(model: CalibrationModel) -> dict:
    v, k = model.values, model.n_kin
    tools = model.tools
    out = {"tool": tools[0]} if model.targets is None else {"tools": dict(zip(model.targets, tools))}
    if model.measurement == "cable":
        out.update(anchor=v[k + 3:k + 6], cable_offset=float(v[k + 6]))
        return out
    if model.measurement == "pose":
        out["tool_frame"] = make_frames(model.tool_rotation, tools[0])
    out["base2tracker"] = make_frames(model.base2tracker @ tracker_rotation(v[-6:-3]), v[-3:])
    return out


def pooled_metrics(measured: np.ndarray, predicted: np.ndarray, model: CalibrationModel) -> dict:
    """The metrics (mm) over every target's reading (positions only for pose rows), as a run's."""
    return _metrics.summarize(np.ravel(_metrics.target_errors(measured, predicted, measurement=model.measurement,
                                                              n_targets=model.n_targets)))


def _document(geometry: CalibrationModel, predictor: dict, *, algorithm: str, kind: str, options: dict,
              metrics: dict, training: dict, extra: dict | None = None) -> dict:
    p = geometry.params
    doc = jsonable({
        "format": FORMAT, "version": VERSION,
        "algorithm": algorithm, "kind": kind, "options": options,
        **geometry.layout(), "measurement": geometry.measurement,
        "geometry": {"values": geometry.values,
                     "display": [{"name": n, "unit": to_display(0, u)[1], "value": float(to_display(v, u)[0])}
                                 for n, u, v in zip(p.names, p.units, geometry.values)]},
        "setup": _setup(geometry),
        "predictor": predictor,
        "metrics": metrics,
        "training": training,
        **(extra or {}),
    })
    loaded = CalibratedModel(doc)      # the file must read back
    doc["non_geometric"] = loaded.non_geometric
    doc["tool_prediction"] = loaded.tool_prediction
    return doc


def geometric_document(geometry: CalibrationModel, algorithm: str = "manual") -> dict:
    """The model file of a plain geometric model (e.g. the nominal robot, or values from elsewhere)."""
    return _document(geometry, encode(geometry), algorithm=algorithm, kind="geometric", options={},
                     metrics={}, training={})


def model_document(run) -> dict:
    """The model file of a finished :class:`calibrate.CalibrationRun` (JSON types).

    Raises ModelFileError when the method's prediction has no block (see :func:`encode`), or
    when the file read back does not reproduce the fitted method to 1e-6 mm.
    """
    cal, prepared = run.calibrator, run.prepared
    geometry = prepared.model.with_values(cal.result_.values)
    geometric = {split: pooled_metrics(data.measurements, geometry.predict(None, data.joints), geometry)
                 for split, data in (("train", prepared.train), ("test", prepared.test))}
    q = prepared.train.joints
    region = {"unit": "rad", "joint_min": q.min(axis=0), "joint_max": q.max(axis=0), "training_joints": q}
    doc = _document(geometry, encode(cal), algorithm=cal.key, kind=cal.kind, options=cal.get_params(),
                    metrics={"after": run.metrics["after"], "before": run.metrics["before"],
                             "geometric": geometric},
                    training={"n_train": len(prepared.train), "n_test": len(prepared.test),
                              "seed": prepared.spec.split.seed, "test_fraction": prepared.test_fraction},
                    extra={"region": region, "baseline": {"name": "nominal robot, set-up fitted on the "
                                                                  "training rows", "values": prepared.model.values}})
    loaded = CalibratedModel(doc)
    gap = float(np.max(np.abs(loaded.predict(q[:20]) - cal.predict(q[:20])))) if len(q) else 0.0
    if not gap <= 1e-6:
        raise ModelFileError(f"{cal.key}: the saved model predicts {gap:.3g} mm away from the fitted method")
    doc["export_geometry"] = _export_geometry_field(loaded, run)
    return doc


def _export_geometry_field(model: CalibratedModel, run) -> dict:
    """The ``export_geometry`` field: the method's geometry for a geometric method, else the better
    on the training rows of a geometry fitted to the model's predictions and lm's
    (:func:`export_geometry.choose`)."""
    if model.is_geometric:
        return {"source": "method"}
    prepared = run.prepared
    lm = LevenbergMarquardt().fit(prepared.train, prepared.model)
    chosen = _export_geometry.choose(model.geometry, model.predict, lm.result_.values, prepared.train, prepared.test)
    return jsonable(chosen)


def save_model(run, path) -> dict:
    """Write the model file of a run to ``path`` (atomically); returns the document."""
    doc = model_document(run)
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc))
    tmp.replace(path)
    return doc


__all__ = ["CalibratedModel", "ModelFileError", "model_document", "geometric_document", "save_model", "register_block", "encode",
           "FORMAT", "VERSION"]

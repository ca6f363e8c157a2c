"""One calibration run, the same for the CLI, the service and the benchmarks.

split -> start model (setup initialised) -> "before": nominal kinematics with
only the setup unknowns fitted by LM -> identifiability on the training
poses -> the method's fit -> metrics before/after on train and test. The test
split never enters any fitting step.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from calib_core.analysis import metrics, stats
from calib_core.methods import make_calibrator
from calib_core.methods.base import Calibrator, Progress, notify
from calib_core.methods.lm import LevenbergMarquardt
from calib_core.io.checks import check_dataset
from calib_core.io.dataset import Dataset
from calib_core.io.errors import DatasetError
from calib_core.io.split import split_indices
from calib_core.analysis.identifiability import IdentifiabilityReport, analyse
from calib_core.jsonable import jsonable
from calib_core.models.measurement import CalibrationModel, build_model
from calib_core.analysis.observability import diagnose
from calib_core.models.parameters import to_display
from calib_core.models.robots import RobotModel
from calib_core.analysis.plausibility import judge
from calib_core.io.dataset import ORIENTATION_SCALE
from calib_core.runspec import RunSpec, Setup, SpecError


@dataclass
class Prepared:
    """Everything a method needs, before it runs."""

    train: Dataset
    test: Dataset
    train_index: np.ndarray
    test_index: np.ndarray
    model: CalibrationModel          # the "before" model with the identified mask
    identifiability: IdentifiabilityReport
    spec: RunSpec                    # what the run was asked for
    test_fraction: float             # the random split's held-out share (ignored for a split column)


@dataclass
class CalibrationRun:
    """A finished run: the prepared problem, the fitted calibrator, the errors."""

    prepared: Prepared
    calibrator: Calibrator
    robot_key: str
    errors: dict = field(default_factory=dict)   # stage -> split -> (N,) errors per pose (metrics.pose_errors)
    rounds: list | None = None                   # ensembles: metrics after each round
    warnings: list = field(default_factory=list)  # plausibility.judge's, for the method and its parts
    target_errors: dict = field(default_factory=dict)       # stage -> split -> (N, K) mm
    orientation_errors: dict = field(default_factory=dict)  # stage -> split -> (N,) deg; {} without orientation

    @property
    def status(self) -> str:
        """'succeeded', or 'succeeded with warnings' (non-convergence, implausible estimates)."""
        return "succeeded with warnings" if self.warnings else "succeeded"

    @property
    def metrics(self) -> dict:
        """stage -> split -> summary (mm), pooled over every target's readings."""
        source = self.target_errors or self.errors
        return {stage: {split: metrics.summarize(np.ravel(e)) for split, e in by_split.items()}
                for stage, by_split in source.items()}

    def target_metrics(self) -> dict | None:
        """target -> stage -> split -> summary (mm) for several targets, else None."""
        names = self.prepared.model.target_names
        if len(names) < 2:
            return None
        return {name: {stage: {split: metrics.summarize(e[:, k]) for split, e in by_split.items()}
                       for stage, by_split in self.target_errors.items()}
                for k, name in enumerate(names)}

    def orientation_metrics(self) -> dict | None:
        """stage -> split -> summary (deg) of the flange orientation error (pose data, or three or
        more targets), else None."""
        if not self.orientation_errors:
            return None
        return {stage: {split: metrics.summarize(e) for split, e in by_split.items()}
                for stage, by_split in self.orientation_errors.items()}

    def parameters(self) -> list[dict]:
        """Identified parameters, edge units (mm, deg).

        ``nominal`` is a data-sheet value or the user's setup guess, and null for a value the
        run made up from the data (``source`` 'fitted start': a multilaterated anchor, the
        cable offset, the tracker frame); ``start`` is where the method began (nominal
        kinematics with the setup fitted).
        """
        model, result = self.prepared.model, self.calibrator.result_
        sources = start_sources(model, self.prepared.spec.setup)
        rows = []
        for i in np.flatnonzero(model.mask):
            unit = model.params.units[i]
            nominal, shown = to_display(model.params.nominal[i], unit)
            estimate, _ = to_display(result.values[i], unit)
            start, _ = to_display(model.values[i], unit)
            std = result.std[i]
            rows.append({"name": model.params.names[i], "unit": shown,
                         "nominal": None if sources[i] == "fitted start" else float(nominal),
                         "start": float(start), "source": sources[i], "estimate": float(estimate),
                         "std": None if not np.isfinite(std) else float(to_display(std, unit)[0])})
        return rows

    def diagnostics(self) -> dict:
        """:func:`observability.diagnose` at the estimate on the training poses, with the method's
        training residuals for the pose-clustered correlation (for a hybrid or a network: the
        geometric parameters' regressor under the error the method leaves)."""
        p = self.prepared
        values = self.calibrator.result_.values
        if not np.all(np.isfinite(values)):
            values = p.model.values
        residuals = p.train.measurements - self.calibrator.predict(p.train.joints)
        return diagnose(p.model, p.train.joints, values,
                        residuals=residuals if np.all(np.isfinite(residuals)) else None)

    def to_dict(self, points: bool = False) -> dict:
        """The ``armcal calibrate --json`` object (a stable contract for lab scripts).

        With ``points``, adds per-point errors and the identifiability report. Values that
        are not finite (e.g. metrics of an empty split) are null.
        """
        p, result = self.prepared, self.calibrator.result_
        out = {
            "algorithm": self.calibrator.key,
            "measurement": p.model.measurement,
            "robot": self.robot_key,
            "n_train": len(p.train),
            "n_test": len(p.test),
            "fit_seconds": result.fit_seconds,
            "metrics": self.metrics,
            "targets": self.target_metrics(),
            "orientation": self.orientation_metrics(),
            "test_rmse_interval": stats.bootstrap_rmse(self.errors["after"]["test"]),
            "parameters": self.parameters(),
            "dropped": list(p.identifiability.dropped),
            "seed": p.spec.split.seed,
            "condition_number": p.identifiability.condition_number,
            "iterations": result.n_iter,
            "status": self.status,
            "success": not self.warnings,
            "converged": bool(result.success),
            "warnings": list(self.warnings),
            "message": result.message,
            "diagnostics": self.diagnostics(),
            "region": self.region(),
        }
        if self.rounds is not None:
            out["ensemble_rounds"] = self.rounds
        if (result.extra or {}).get("tool_tilt"):
            out["tool_tilt"] = result.extra["tool_tilt"]      # phys on several targets: what they buy
        if points:
            out["identifiability"] = p.identifiability.to_dict()
            out["points"] = self.points()
            out["extra"] = result.extra
        return jsonable(out)

    def region(self) -> dict:
        """The calibrated region (:meth:`Region.to_dict`, deg) and how many test points lie outside."""
        region = self.calibrator.region_
        test = self.prepared.test.joints
        return {**region.to_dict(), "test_out_of_region": int((~region.inside(test)).sum()) if len(test) else 0}

    def points(self) -> list[dict]:
        """Per-point errors (mm): index in the data set, split, before, after, ``in_region``; for 3-D
        data also ``dx, dy, dz``, measured - predicted after calibration (tracker frame, the first
        target's); for several targets ``targets`` ``{name: {"before", "after"}}`` (``before`` and
        ``after`` are then the RMS over the pose's targets); with orientation
        ``orientation_before``, ``orientation_after`` (deg)."""
        p = self.prepared
        names = p.model.target_names
        rows = []
        for split, index, data in (("train", p.train_index, p.train), ("test", p.test_index, p.test)):
            diff = data.measurements - self.calibrator.predict(data.joints) \
                if data.measurement != "cable" and len(data) else None
            inside = self.calibrator.region_.inside(data.joints) if len(data) else []
            for k, i in enumerate(index):
                row = {"index": int(i), "split": split, "before": float(self.errors["before"][split][k]),
                       "after": float(self.errors["after"][split][k]), "in_region": bool(inside[k])}
                if diff is not None:
                    row.update(dx=float(diff[k, 0]), dy=float(diff[k, 1]), dz=float(diff[k, 2]))
                if len(names) > 1:
                    row["targets"] = {name: {stage: float(self.target_errors[stage][split][k, t])
                                             for stage in ("before", "after")} for t, name in enumerate(names)}
                if self.orientation_errors:
                    row.update(orientation_before=float(self.orientation_errors["before"][split][k]),
                               orientation_after=float(self.orientation_errors["after"][split][k]))
                rows.append(row)
        return sorted(rows, key=lambda r: r["index"])


def start_sources(model: CalibrationModel, setup: Setup) -> list[str]:
    """Per parameter of ``model.params``: 'nominal' (robot file), 'guess' (given by the user)
    or 'fitted start' (initialised from the data: multilateration, mean offset, Kabsch)."""
    out = []
    guessed = model.measurement == "pose" or model.n_targets > 1       # tool points from the data
    given = dict(setup.tools or ())
    for index, group in enumerate(model.params.groups):
        if group in ("cable", "tracker_rotation", "tracker_translation", "tool_rotation"):
            out.append("fitted start")
        elif group == "anchor":
            out.append("fitted start" if setup.anchor is None else "guess")
        elif group == "tool" and guessed:
            target = model.target_names[(index - model.n_kin) // 3]
            out.append("guess" if target in given or (setup.tool is not None and model.n_targets == 1)
                       else "fitted start")
        elif group == "tool":
            out.append("nominal" if setup.tool is None else "guess")
        else:
            out.append("nominal")
    return out


def prepare(dataset: Dataset, robot: RobotModel, spec: RunSpec = RunSpec(),
            progress: Progress | None = None) -> Prepared:
    """Split, initialise the setup, fit it on nominal kinematics, check identifiability.

    ``spec``'s setup, split, identify and checks are used (its method is :func:`run_calibration`'s);
    SpecError naming the field for a bad one, or for a test fraction given for data with a split
    column.
    """
    spec.check()
    test_fraction = spec.split.fraction_for(dataset.split is not None)
    check_dataset(dataset, joint_limits=robot.joint_limits)
    if dataset.n_joints != robot.n_joints:
        raise DatasetError(f"the data has {dataset.n_joints} joint columns but {robot.key} has "
                           f"{robot.n_joints} joints")
    train_index, test_index = split_indices(len(dataset), test_fraction=test_fraction,
                                            seed=spec.split.seed, split=dataset.split)
    setup = spec.setup
    try:
        check_targets_setup(setup, dataset)
    except ValueError as exc:
        raise SpecError(str(exc)) from None
    weight = setup.orientation_weight
    if dataset.measurement == "pose" and weight == "auto":
        notify(progress, 0.0, "weighing orientation against position")
        weight = estimate_orientation_weight(dataset.subset(train_index), robot, setup)
    if dataset.measurement == "pose":
        dataset = dataset.with_orientation_weight(weight)
    train, test = dataset.subset(train_index), dataset.subset(test_index)
    start, before = fit_setup(train, robot, setup, progress)
    report = analyse(before.with_mask(start.mask), train.joints)
    noise = None if spec.identify.drop_near_degenerate in (None, "off") else spec.identify.drop_near_degenerate
    if noise == "auto":          # (spec.check() refused any other text)
        # the residual per reading of an LM fit of the exactly identifiable set
        residual = LevenbergMarquardt().fit(train, before.with_mask(report.mask)).result_.residuals
        noise = float(np.sqrt(np.mean(residual ** 2)))
    if noise is not None:
        report = analyse(before.with_mask(start.mask), train.joints, noise_sd=noise)
    model = replace(before.with_mask(report.mask), identify_noise=noise)
    return Prepared(train, test, train_index, test_index, model, report, spec, test_fraction)


def check_targets_setup(setup: Setup, dataset: Dataset) -> None:
    """ValueError naming ``tool`` / ``tools`` when the tool guesses do not fit the data's targets."""
    names = dataset.target_names
    if setup.tools is not None:
        unknown = [t for t, _ in setup.tools if t not in names]
        if unknown:
            raise ValueError(f"tools: no target named {unknown[0]!r}; the data has {', '.join(names)}")
    if setup.tool is not None and len(names) > 1:
        raise ValueError(f"tool: the data has {len(names)} targets ({', '.join(names)}); give a tool "
                         "point per target (tools, --tool NAME=X,Y,Z)")


def fit_setup(train: Dataset, robot: RobotModel, setup: Setup,
              progress: Progress | None = None) -> tuple[CalibrationModel, CalibrationModel]:
    """The start model (all candidates) and the "before" model: nominal kinematics with only the
    setup unknowns fitted by LM on ``train``."""
    start = build_model(robot, train.measurement, train.joints, train.measurements,
                        tool=setup.tool_guess(), fit_tool=not setup.fix_tool, anchor=setup.anchor,
                        fix_anchor=setup.fix_anchor, fit_offset=setup.fit_offset, targets=train.targets,
                        orientation_weight=train.orientation_weight)
    # Fewer rows than candidates would make the rank test drop parameters for want of data.
    check_dataset(train, n_parameters=int(start.mask.sum()))
    notify(progress, 0.0, "fitting the setup unknowns on the nominal model")
    setup_mask = start.mask & ~start.params.group_mask("kinematic")
    return start, LevenbergMarquardt().fit(train, start.with_mask(setup_mask)).model_


WEIGHT_RANGE = (1e-3, 1e3)     # mm per degree an estimated orientation weight is held in


def estimate_orientation_weight(train: Dataset, robot: RobotModel, setup: Setup) -> float:
    """mm per degree that levels a pose fit's two residuals: the RMS position residual (mm) over
    the RMS orientation residual (deg) of an LM fit of the exactly identifiable parameters at
    weight 1, held in ``WEIGHT_RANGE``."""
    train = train.with_orientation_weight(1.0)
    start, before = fit_setup(train, robot, setup)
    report = analyse(before.with_mask(start.mask), train.joints)
    fitted = LevenbergMarquardt().fit(train, before.with_mask(report.mask))
    predicted = fitted.predict(train.joints)
    position = metrics.target_errors(train.measurements, predicted, measurement="pose")
    angle = metrics.orientation_errors(train.measurements, predicted, ORIENTATION_SCALE)
    ratio = float(np.sqrt(np.mean(position ** 2)) / max(np.sqrt(np.mean(angle ** 2)), 1e-12))
    return float(np.clip(ratio, *WEIGHT_RANGE))


def orientation_error(data: Dataset, predicted: np.ndarray) -> np.ndarray | None:
    """Flange orientation errors (N,) deg of a prediction: a pose data set's orientation, or the
    frame of three or more targets; None for other data."""
    if data.measurement == "pose":
        return metrics.orientation_errors(data.measurements, predicted, ORIENTATION_SCALE * data.orientation_weight)
    if data.measurement == "position" and data.n_targets >= 3:
        return metrics.frame_errors(data.points(), np.asarray(predicted).reshape(len(data), data.n_targets, 3))
    return None


def evaluate(prepared: Prepared, calibrator: Calibrator, robot_key: str) -> CalibrationRun:
    """Errors of the before model and of the fitted calibrator on both splits."""
    errors = {"before": {}, "after": {}}
    by_target = {"before": {}, "after": {}}
    orientation = {"before": {}, "after": {}}
    for split, data in (("train", prepared.train), ("test", prepared.test)):
        for stage, predicted in (("before", prepared.model.predict(None, data.joints)),
                                 ("after", calibrator.predict(data.joints))):
            by_target[stage][split] = metrics.target_errors(data.measurements, predicted,
                                                            measurement=data.measurement,
                                                            n_targets=data.n_targets)
            errors[stage][split] = metrics.pose_errors(by_target[stage][split])
            angles = orientation_error(data, predicted) if len(data) else np.zeros(0)
            if angles is not None:
                orientation[stage][split] = angles
    rounds = None
    if hasattr(calibrator, "staged_predict"):
        staged = {split: list(calibrator.staged_predict(data.joints))
                  for split, data in (("train", prepared.train), ("test", prepared.test))}
        rounds = [{"round": t + 1, "method": key,
                   **{split: metrics.summarize(np.ravel(metrics.target_errors(
                       data.measurements, staged[split][t], measurement=data.measurement, n_targets=data.n_targets)))
                      for split, data in (("train", prepared.train), ("test", prepared.test))}}
                  for t, key in enumerate(calibrator.round_methods_)]
    return CalibrationRun(prepared, calibrator, robot_key, errors, rounds,
                          target_errors=by_target,
                          orientation_errors=orientation if orientation["after"] else {})


class ResultError(ValueError):
    """A fit whose result is not usable (non-finite or absurd); the text gives the reason."""


ABSURD_RMSE_MM = 1e5          # 100 m: no arm's calibrated error is this large
ABSURD_GROWTH = 100.0         # after / before RMSE on a split: a fit does not make it 100x worse


def check_run(run: CalibrationRun) -> None:
    """ResultError when an estimate or an error is not finite, or an error is absurd.

    Checked before a result is reported or stored, so that garbage never counts as success.
    """
    model, result = run.prepared.model, run.calibrator.result_
    bad = [model.params.names[i] for i in np.flatnonzero(model.mask) if not np.isfinite(result.values[i])]
    if bad:
        raise ResultError(f"result: {run.calibrator.key} gave non-finite estimates for "
                          f"{', '.join(bad[:5])}{' ...' if len(bad) > 5 else ''}")
    for split, errors in run.errors["after"].items():
        if len(errors) and not np.all(np.isfinite(errors)):
            n = int(np.count_nonzero(~np.isfinite(errors)))
            raise ResultError(f"result: {run.calibrator.key} predicts non-finite values for {n} "
                              f"{split} point(s)")
        if not len(errors):
            continue
        after = float(np.sqrt(np.mean(errors ** 2)))
        before = float(np.sqrt(np.mean(run.errors["before"][split] ** 2)))
        if after > ABSURD_RMSE_MM or after > ABSURD_GROWTH * before + 1.0:
            raise ResultError(f"result: {run.calibrator.key}'s {split} RMSE {after:.3g} mm is absurd "
                              f"(before calibration {before:.3g} mm); the options or the data are wrong")


def fitted_parts(calibrator: Calibrator) -> dict:
    """``{label: fitted calibrator}`` whose own parameters are judged: the calibrator itself, or
    for an ensemble the distinct bases of the members its prediction uses (a network on a fitted
    member reports that member's parameters)."""
    parts = getattr(calibrator, "judged_parts", None)
    return parts() if parts is not None else {"": calibrator}


def plausibility_warnings(run: CalibrationRun) -> list[dict]:
    """:func:`plausibility.judge` over :func:`fitted_parts` (each in its own parameter layout)."""
    spec, start = run.prepared.spec, run.prepared.model
    out = []
    for label, part in fitted_parts(run.calibrator).items():
        model, result = part.model_, part.result_
        out += judge(model, result.values, result.std, start_sources(model, spec.setup), bool(result.success),
                     result.message, spec.checks, label, dict(zip(start.params.names, start.values)))
    return out


def run_calibration(dataset: Dataset, robot: RobotModel, spec: RunSpec = RunSpec(),
                    progress: Progress | None = None) -> CalibrationRun:
    """Calibrate ``dataset`` as ``spec`` says: its method (key and options), seeded with its split's seed."""
    prepared = prepare(dataset, robot, spec, progress)
    calibrator = make_calibrator(spec.method.key, **spec.method.options)
    calibrator.set_params(random_state=spec.split.seed)
    calibrator.fit(prepared.train, prepared.model, progress=progress)
    run = evaluate(prepared, calibrator, robot.key)
    check_run(run)
    run.warnings = plausibility_warnings(run)
    return run

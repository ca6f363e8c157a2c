"""Pose planning: which poses to measure so that the identified parameters are well determined.

The information of a set of poses about the identified parameters is
``M = P + sum_i G_i^T G_i`` with ``G_i`` (dim, k) pose i's rows of the scaled
regressor (:mod:`observability`) at the start model (nominal kinematics, the
setup guesses) and P a prior (zero for the geometric model). A D-optimal plan
maximises ``log det M``; for a fixed number of readings and parameters that is
the same as maximising O1, so the two criteria give one plan (``criterion='A'``
minimises ``trace M^-1`` instead). Poses satisfy the joint limits, the floor
height and (cable) the sensor's length range:

1. greedy from a pool of random feasible candidates: add the candidate with the largest
   ``log det(I + G_c M^-1 G_c^T)``, from the existing session's poses (or a tiny ridge),
   several times with random first picks (restarts), keeping the best;
2. exchange (DETMAX-style excursions): add the best candidate, remove the planned pose
   whose removal costs least; keep the swap while ``log det M`` grows;
3. refinement (:func:`refine_poses`): projected gradient ascent of the criterion in the
   planned poses' joint angles, inside the limits, floor and cable range.

Every step is batched over all candidates or poses (one ``einsum`` per step).

A pose's rows are all its readings (:mod:`calib_core.planning.readings`): 3 per target of a
multi-target position plan (one tool point per target, ``setup.tools``; each target stays above
the floor), or a pose's position and orientation rows (the latter at the model's
``orientation_weight``, 12 rows that are 6 readings).

``model`` says which fit the plan is for. ``physical`` (default): the geometry and setup
unknowns and ``phys``'s gravity-compliance and joint-harmonic coefficients
(:class:`PlanningRows`), with phys's Gaussian prior as P, so that the plan also separates the
non-geometric joint errors from the geometry (for ``phys`` and ``em``, whose members include
it). ``geometric``: the geometry and setup unknowns alone (``lm`` and the other geometric
methods). The physical model is the default because a real arm has those errors and a
D-optimal plan for the geometry alone puts poses where they are largest (below).

The measured effect (``python benchmarks/bench_planning.py --n N --method M [--criterion A]``,
planned against random poses on the ``realistic`` preset) is in the README, "Planning a
measurement campaign".

With an lm fit the preset's gravity compliance (which lm cannot model) is largest at the
stretched poses a D-optimal plan favours: lm's residual there is larger than on random poses,
which eats part of the sd gain, and the geometry bent to those poses can predict random test
poses worse. Planning for (and fitting) the physical model
removes that error source; the A criterion spreads the poses more evenly.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from calib_core.jsonable import jsonable
from calib_core.io.dataset import MEASUREMENT_WIDTH, Dataset
from calib_core.analysis.identifiability import analyse
from calib_core.calibrate import check_targets_setup
from calib_core.models.measurement import CalibrationModel, build_model
from calib_core.analysis.observability import indices
from calib_core.models.robots import RobotModel
from calib_core.runspec import Setup
from calib_core.models.measurement import joint_columns
from calib_core.methods.physical import joint_error_basis, joint_error_terms
from calib_core.planning.design import information, refine_poses, ridge, select_poses
from calib_core.planning.poses import feasible, pose_bounds, sample_poses
from calib_core.planning.readings import (given_tools, nominal_readings, orientation_weight, readings_per_pose,
    target_names)

DEFAULT_CABLE_RANGE = (150.0, 1000.0)
MODELS = ("geometric", "physical")
MEASUREMENTS = tuple(MEASUREMENT_WIDTH)          # what a plan can be for
# phys's defaults: coefficients ~ N(0, 0.1 deg^2), harmonics once and twice per turn; the prior
# weighs as readings of this residual sd (mm), about phys's geometric-stage residual on cable data
PHYSICAL_PRIOR_SD_DEG = 0.1
PHYSICAL_HARMONICS = (1, 2)
PHYSICAL_RESIDUAL_MM = 0.2


@dataclass(frozen=True)
class PlanSetup:
    """Where poses may go and what is fitted; lengths mm (base / flange frame).

    Attributes
    ----------
    measurement : {'cable', 'position', 'pose'}
    setup : Setup
        The run's setup (:class:`~calib_core.runspec.Setup`): ``anchor``, the cable exit point in
        the base frame (required for cable, or multilaterated from existing cable data), ``tool``
        in the flange frame (None: the robot file's), for several targets ``tools`` (a tool point
        per target name; position only), for pose data ``orientation_weight`` (mm per degree;
        'auto': estimated from existing pose data, else 1), and which of them, with the cable
        offset, are identified with the kinematics (as in a run).
    floor : float
        The tool point stays above this base-frame height.
    cable_range : (2,)
        Shortest and longest cable length the sensor reads.
    limit_share : float
        Share of each joint's range used (the last joint also within +-180 deg).
    model : {'geometric', 'physical'}
        The model the data will be fitted with: the geometry and setup (``lm`` and the other
        geometric methods) or also ``phys``'s gravity compliance and joint harmonics.
    """

    measurement: str = "cable"
    setup: Setup = Setup()
    floor: float = 80.0
    cable_range: tuple = DEFAULT_CABLE_RANGE
    limit_share: float = 0.9
    model: str = "physical"

    def check(self) -> "PlanSetup":
        if self.measurement not in MEASUREMENTS:
            raise ValueError(f"measurement: expected one of {', '.join(MEASUREMENTS)}, got {self.measurement!r}")
        if self.setup.tools is not None and self.measurement != "position":
            raise ValueError(f"tools: a tool point per target needs position data, not {self.measurement} "
                             "(one target: --tool X,Y,Z)")
        if self.setup.tools is not None and self.setup.tool is not None:
            raise ValueError("tool: give either one tool point (tool) or tool points per target (tools)")
        if self.measurement == "cable" and self.setup.anchor is None:
            raise ValueError("anchor: cable planning needs the cable exit point (--anchor X,Y,Z)")
        lo, hi = self.cable_range
        if not 0 <= lo < hi:
            raise ValueError(f"cable_range: expected 0 <= shortest < longest, got {self.cable_range}")
        if self.model not in MODELS:
            raise ValueError(f"model: expected one of {', '.join(MODELS)}, got {self.model!r}")
        if not 0 < self.limit_share <= 1:
            raise ValueError(f"limit_share: expected a share in (0, 1], got {self.limit_share}")
        return self


@dataclass
class Plan:
    """A proposed set of poses and how it compares with random poses.

    Attributes
    ----------
    joints : ndarray, shape (n_new, nj), rad
        The proposed poses, in the order to measure them.
    names : list of str
        Identified parameters the plan is for (physical model: the last ``n_joint_terms``
        are phys's joint-error coefficients).
    plan_indices, random_indices : dict
        :func:`observability.indices` of (existing +) planned and (existing +) random poses
        (physical model: the prior counted as one reading per coefficient).
    plan_mean_sd, random_mean_sd : float
        Predicted mean parameter sd in units of the noise and of each parameter's typical error.
    targets : tuple of str, optional
        The targets each pose measures (None: one unnamed target).
    readings_per_pose : int
        Independent readings a pose gives (:func:`~calib_core.planning.readings.readings_per_pose`).
    measurement : str
    orientation_weight : float, optional
        Pose plans: mm per degree the orientation readings were weighed with.
    """

    joints: np.ndarray
    names: list
    plan_indices: dict
    random_indices: dict
    plan_mean_sd: float
    random_mean_sd: float
    n_existing: int = 0
    n_candidates: int = 0
    history: list = field(default_factory=list)
    n_joint_terms: int = 0          # physical model: the last names are phys's coefficients
    targets: tuple | None = None
    readings_per_pose: int = 1
    measurement: str = "cable"
    orientation_weight: float | None = None

    def to_dict(self) -> dict:
        return jsonable({"joints_deg": np.degrees(self.joints), "names": self.names,
                         "measurement": self.measurement,
                         "targets": None if self.targets is None else list(self.targets),
                         "readings_per_pose": self.readings_per_pose, "orientation_weight": self.orientation_weight,
                         "n_joint_terms": self.n_joint_terms, "n_existing": self.n_existing, "n_candidates": self.n_candidates,
                         "plan": {**self.plan_indices, "mean_relative_sd": self.plan_mean_sd},
                         "random": {**self.random_indices, "mean_relative_sd": self.random_mean_sd}})


def pose_rows(model: CalibrationModel, joints: np.ndarray) -> np.ndarray:
    """Scaled regressor rows per pose, shape (N, dim, n): mm per typical error."""
    _, J = model.jacobian_full(model.values, joints)
    return J[:, :, model.mask] * model.params.scale[model.mask]


@dataclass
class PlanningRows:
    """The regressor a plan is for: ``rows(q)`` (N, dim, k) and the prior information (k, k).

    Geometric: :func:`pose_rows`, no prior. Physical: also ``phys``'s joint-error terms
    (:func:`~calib_core.methods.physical.joint_error_terms`): their columns are the joint
    columns of the Jacobian times the basis, in units of the prior sd, and the prior adds
    ``PHYSICAL_RESIDUAL_MM^2`` on their diagonal (phys fits them with that Gaussian prior).
    """

    model: CalibrationModel
    terms: list = field(default_factory=list)
    scale: float = 1.0
    residual: float = PHYSICAL_RESIDUAL_MM

    @classmethod
    def for_setup(cls, model: CalibrationModel, setup: PlanSetup) -> "PlanningRows":
        if setup.model == "geometric":
            return cls(model)
        terms = joint_error_terms(model.robot.n_joints, True, PHYSICAL_HARMONICS)
        return cls(model, terms, np.radians(PHYSICAL_PRIOR_SD_DEG))

    @property
    def names(self) -> list:
        return list(self.model.names) + [t.name for t in self.terms]

    def __call__(self, joints: np.ndarray) -> np.ndarray:
        if not self.terms:
            return pose_rows(self.model, joints)
        _, J = self.model.jacobian_full(self.model.values, joints)
        extra = np.einsum("ndj,njk->ndk", J[:, :, joint_columns(self.model)],
                          joint_error_basis(self.terms, joints)) * self.scale
        return np.concatenate([J[:, :, self.model.mask] * self.model.params.scale[self.model.mask], extra],
                              axis=2)

    def prior(self) -> np.ndarray:
        k, m = len(self.names), len(self.terms)
        P = np.zeros((k, k))
        P[k - m:, k - m:] = self.residual ** 2 * np.eye(m)
        return P



def _anchor(setup: PlanSetup):
    return setup.setup.anchor if setup.measurement == "cable" else None


def planning_model(robot: RobotModel, setup: PlanSetup, joints: np.ndarray,
                   existing: Dataset | None = None) -> CalibrationModel:
    """The start model (nominal kinematics, setup guesses) with the identifiable mask.

    With ``existing`` data the setup (and the tool points not given) is initialised from it as a
    run would (multilateration/Kabsch); otherwise from the guesses, the tracker frame the identity.
    Several targets give one tool point each (``setup.tools``), pose data the orientation rows at
    ``setup.orientation_weight`` (mm/deg; 'auto' counts as the default here, :func:`plan_poses`
    resolves it first).
    """
    given = setup.setup
    weight = orientation_weight(robot, given)
    targets = target_names(given, existing)
    if existing is not None and len(existing) >= 4:
        existing = existing.with_orientation_weight(weight)
        data_q, data_y = existing.joints, existing.measurements
    else:
        data_q = joints
        data_y = nominal_readings(robot, setup.measurement, joints, given_tools(robot, given, targets),
                                  given.anchor, weight)
    model = build_model(robot, setup.measurement, data_q, data_y, tool=given.tool_guess(),
                        fit_tool=not given.fix_tool, anchor=given.anchor, fix_anchor=given.fix_anchor, fit_offset=given.fit_offset,
                        targets=targets, orientation_weight=weight)
    return model.with_mask(analyse(model, joints).mask)


def _mean_relative_sd(M: np.ndarray) -> float:
    """Mean predicted sd per unit noise, in each parameter's typical error: sqrt(diag M^-1)."""
    try:
        return float(np.mean(np.sqrt(np.clip(np.diag(np.linalg.inv(M)), 0, None))))
    except np.linalg.LinAlgError:
        return float("inf")


def plan_poses(robot: RobotModel, setup: PlanSetup, n: int, existing: Dataset | None = None,
               seed: int = 0, n_candidates: int = 3000, restarts: int = 4, criterion: str = "D",
               refine: bool = True, progress: Callable[[float, str], None] | None = None) -> Plan:
    """Propose ``n`` poses (optionally added to ``existing`` measured poses).

    The random comparison takes ``n`` poses of the same feasible pool's distribution
    (same limits, floor and cable range), drawn with the same seed. Without an anchor,
    cable data in ``existing`` gives one (multilateration). Several targets (``setup.setup.tools``
    or the existing data's) and pose data count all readings of a pose in its information; every
    target stays above the floor. ``progress(fraction, message)`` is called after each phase
    (candidates, selection, refinement), as a method's progress is.
    """
    report = progress or (lambda fraction, message: None)
    if setup.measurement == "cable" and setup.setup.anchor is None and existing is not None and len(existing) >= 4:
        guess = build_model(robot, "cable", existing.joints, existing.measurements, tool=setup.setup.tool)
        anchor = tuple(guess.values[guess.params.group_mask("anchor")])
        setup = replace(setup, setup=replace(setup.setup, anchor=anchor))
    setup.check()
    _check_existing(robot, setup, existing)
    setup = replace(setup, setup=replace(setup.setup, orientation_weight=orientation_weight(robot, setup.setup,
                                                                                            existing)))
    rng = np.random.default_rng(seed)
    tools, anchor = _tools(robot, setup, existing), _anchor(setup)
    candidates, random_poses = _pool(robot, setup, n, rng, n_candidates, tools)
    report(0.1, f"{len(candidates)} candidate poses drawn")
    known = existing.joints if existing is not None else np.zeros((0, robot.n_joints))
    model = planning_model(robot, setup, np.vstack([known, candidates]), existing)
    rows_of = PlanningRows.for_setup(model, setup)
    rows = rows_of(candidates)
    k = rows.shape[2]
    prior = rows_of.prior()
    old = rows_of(known) if len(known) else np.zeros((0,) + rows.shape[1:])
    M_old = information(old) + prior
    chosen, history = select_poses(rows, n, old if len(old) else None, criterion=criterion, prior=prior,
                                   restarts=restarts, rng=rng)
    planned, planned_rows = candidates[chosen], rows[chosen]
    report(0.6, f"{n} poses selected")
    if refine:
        planned, info = refine_poses(rows_of, planned, M_old + ridge(rows), pose_bounds(robot, setup.limit_share),
                                     lambda q: feasible(robot, q, tools, setup.floor, anchor, setup.cable_range),
                                     criterion)
        planned_rows = rows_of(planned)
        history.update(info)
        report(0.95, "poses refined")
    random_rows = rows_of(random_poses)
    prior_G = np.sqrt(prior)[k - len(rows_of.terms):]      # the prior as readings
    per_pose = readings_per_pose(setup.measurement, model.n_targets)
    return Plan(joints=planned, names=rows_of.names, plan_indices=plan_indices(old, planned_rows, prior_G, per_pose),
                random_indices=plan_indices(old, random_rows, prior_G, per_pose),
                plan_mean_sd=_mean_relative_sd(M_old + information(planned_rows)),
                random_mean_sd=_mean_relative_sd(M_old + information(random_rows)),
                n_existing=len(known), n_candidates=len(candidates), history=[history],
                n_joint_terms=len(rows_of.terms), targets=model.targets, readings_per_pose=per_pose,
                measurement=setup.measurement,
                orientation_weight=model.orientation_weight if setup.measurement == "pose" else None)


def plan_indices(old: np.ndarray, new: np.ndarray, prior_rows: np.ndarray, per_pose: int) -> dict:
    """:func:`observability.indices` of the existing and new poses' rows (E, dim, k), (n, dim, k)
    and the prior's (p, k), with O1 per independent reading (``per_pose`` a pose, one a prior row:
    a pose row's 12 rows are 6 readings)."""
    k = new.shape[2]
    G = np.vstack([old.reshape(-1, k), new.reshape(-1, k), prior_rows])
    out = indices(G)
    n_readings = (len(old) + len(new)) * per_pose + len(prior_rows)
    if out["O1"] is not None:
        out["O1"] *= np.sqrt(len(G) / n_readings)
    return out


def _check_existing(robot: RobotModel, setup: PlanSetup, existing: Dataset | None) -> None:
    """ValueError naming ``existing`` or ``tools`` when the measured data do not fit the plan."""
    if existing is None:
        return
    if existing.n_joints != robot.n_joints:
        raise ValueError(f"existing: the data has {existing.n_joints} joint columns but {robot.key} "
                         f"has {robot.n_joints} joints")
    if existing.measurement != setup.measurement:
        raise ValueError(f"existing: the data is {existing.measurement} data, the plan is for "
                         f"{setup.measurement}")
    check_targets_setup(setup.setup, existing)


def _tools(robot: RobotModel, setup: PlanSetup, existing: Dataset | None = None) -> np.ndarray:
    """Tool points (K, 3) mm the floor applies to: the given ones, or the start model's from
    existing data (which guesses those not given)."""
    if existing is not None and len(existing) >= 4:
        return planning_model(robot, setup, existing.joints, existing).tools
    return given_tools(robot, setup.setup, target_names(setup.setup, existing))


def random_poses(robot: RobotModel, setup: PlanSetup, n: int, seed: int = 0,
                 n_candidates: int = 3000, existing: Dataset | None = None) -> np.ndarray:
    """The ``n`` random poses :func:`plan_poses` compares against (same seed, same pool)."""
    return _pool(robot, setup, n, np.random.default_rng(seed), n_candidates, _tools(robot, setup, existing))[1]


def _pool(robot: RobotModel, setup: PlanSetup, n: int, rng: np.random.Generator,
          n_candidates: int, tools: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Feasible random poses (every tool point (K, 3) above the floor): ``n_candidates`` candidates
    (rad) and the ``n`` random ones after them."""
    pool = sample_poses(robot, n_candidates + n, rng, tools, setup.floor, anchor=_anchor(setup),
                        cable_range=setup.cable_range, limit_share=setup.limit_share)
    return pool[:n_candidates], pool[n_candidates:]


def format_plan(plan: Plan) -> str:
    """The plan's indices against random poses, one line each."""
    p, r = plan.plan_indices, plan.random_indices
    lines = [f"{len(plan.joints)} planned poses ({plan.n_existing} existing, {plan.n_candidates} "
             f"candidates) for {len(plan.names)} identified parameters"
             + (f" ({plan.n_joint_terms} of them phys's joint-error coefficients)" if plan.n_joint_terms else ""),
             _readings_line(plan),
             f"{'index':<34}{'plan':>12}{'random':>12}"]
    for key, label in (("O1", "O1 (D-optimality)"), ("O3", "O3 (smallest singular value)"),
                       ("O4", "O4 (noise amplification)"),
                       ("condition_number_unit_columns", "condition number (unit columns)"),
                       ("log_det", "log det information")):
        lines.append(f"{label:<34}{p[key]:>12.4g}{r[key]:>12.4g}")
    lines.append(f"{'mean sd / (noise x typical error)':<34}{plan.plan_mean_sd:>12.4g}{plan.random_mean_sd:>12.4g}")
    return "\n".join(lines)


def _readings_line(plan: Plan) -> str:
    """What each planned pose measures, e.g. '3 targets (SMR1, SMR2, SMR3): 9 readings per pose'."""
    per = plan.readings_per_pose
    if plan.measurement == "pose":
        return (f"pose data: {per} readings per pose (3 position, 3 orientation at "
                f"{plan.orientation_weight:.4g} mm per degree)")
    if plan.targets is not None and len(plan.targets) > 1:
        return f"{len(plan.targets)} targets ({', '.join(plan.targets)}): {per} readings per pose"
    return f"{plan.measurement} data: {per} reading{'s' if per > 1 else ''} per pose"

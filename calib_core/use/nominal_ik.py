"""Inverse kinematics of the nominal model: what a controller with data-sheet kinematics does.

A robot program's Cartesian target is resolved by the controller with its nominal kinematics on
the branch its configuration data names (ABB ``confdata``, KUKA ``S``/``T``) or, with none
(URScript), on the solution nearest the current joints. :func:`solve_nominal` does the same for a
batch of targets: damped least squares (:func:`pose_solver.solve_poses`) from ``n_seeds`` random
starts per target at once, then, per target, the converged solution on the wanted branch
(:class:`BranchRequest`: the shoulder and elbow flags of :mod:`arm_configuration` and an interval
per joint, which carries a quadrant, a sign or a wrist flip), a joint turned by whole revolutions
where its range allows, nearest to the reference joints.

``calib_core.use.compensate`` (positions only) starts from nominal solutions too; both should use this
module once compensation takes nominal poses (see the report of issue 24).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib_core.models.arm_configuration import ConfigurationGeometry
from calib_core.models.frames import make_frames
from calib_core.models.kinematics import Chain, forward_pose_jacobian
from calib_core.use.pose_solver import PoseFunction, solve_poses
from calib_core.models.robots import RobotModel

TWO_PI = 2.0 * np.pi
_TURNS = np.arange(-2, 3)          # whole revolutions tried per joint
# a solution is one within 1 um and 1 urad: near a singularity damped least squares converges only
# linearly, and a controller's own solution is no closer than that
TOL_MM, TOL_RAD = 1e-3, 1e-6
MAX_CONTINUATIONS = 25


def chain_pose_function(chain: Chain, kin: np.ndarray, tcp: np.ndarray) -> PoseFunction:
    """``pose(q) -> (R, p, J)`` of the tool frame ``flange @ tcp`` (tcp (4, 4) mm) on one chain."""
    R_tcp, t_tcp = tcp[:3, :3], tcp[:3, 3]

    def pose(q):
        R, p, J = forward_pose_jacobian(chain, kin, q, t_tcp)
        return R @ R_tcp, p, J
    return pose


def nominal_tool_frames(robot: RobotModel, tcp: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """Tool frames (N, 4, 4) mm of the nominal model at joints (N, nj) rad (what a controller shows)."""
    R, p, _ = chain_pose_function(Chain.from_robot(robot), robot.parameter_vector, tcp)(np.asarray(joints, float))
    return make_frames(R, p)


@dataclass
class BranchRequest:
    """The branch wanted for each of N targets.

    Attributes
    ----------
    flags : ndarray (N, 2) int
        Wanted ``shoulder, elbow`` flags (:class:`ConfigurationGeometry`); -1 for any.
    lower, upper : ndarray (N, nj) rad
        Each joint must lie in ``[lower, upper)`` (``-inf``/``inf`` for no constraint).
    """

    flags: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    @classmethod
    def any(cls, n: int, n_joints: int) -> "BranchRequest":
        return cls(np.full((n, 2), -1), np.full((n, n_joints), -np.inf), np.full((n, n_joints), np.inf))


@dataclass
class NominalSolution:
    """Joint solutions of N targets and which were found.

    Attributes
    ----------
    joints : ndarray (N, nj) rad
        NaN where none was found.
    found : ndarray (N,) bool
    reasons : list of str
        Why a target has no solution ('' when it has one).
    flags : ndarray (N, 2) int
        Shoulder and elbow flags of the solutions (-1 where none).
    """

    joints: np.ndarray
    found: np.ndarray
    reasons: list
    flags: np.ndarray


def _fit_turns(cand: np.ndarray, lower, upper, lo, hi, ref) -> tuple[np.ndarray, np.ndarray]:
    """Turn each joint of candidates (N, S, nj) by whole revolutions into its wanted interval and
    the limits, nearest to ``ref`` (N, 1, nj); returns the turned joints and which fit (N, S)."""
    shifted = cand[..., None] + TWO_PI * _TURNS                    # (N, S, nj, 5)
    inside = (shifted >= np.maximum(lower, lo)[:, None, :, None] - 1e-12) & \
             (shifted < np.minimum(upper, hi + 1e-12)[:, None, :, None])
    cost = np.where(inside, np.abs(shifted - ref[..., None]), np.inf)
    pick = np.argmin(cost, axis=-1)
    turned = np.take_along_axis(shifted, pick[..., None], axis=-1)[..., 0]
    return turned, np.all(np.isfinite(np.take_along_axis(cost, pick[..., None], axis=-1)[..., 0]), axis=-1)


def _choose(cand, ok, flags, request: BranchRequest, rows, lo, hi, ref):
    """Best candidate per target of ``rows``: (joints (n, nj), found (n,), reason codes (n,))."""
    lower, upper, want = request.lower[rows], request.upper[rows], request.flags[rows]
    turned, fits = _fit_turns(cand, lower, upper, lo, hi, ref)
    same = np.all((want[:, None, :] < 0) | (flags == want[:, None, :]), axis=-1)
    valid = ok & same & fits
    cost = np.where(valid, np.sum((turned - ref) ** 2, axis=-1), np.inf)
    best = np.argmin(cost, axis=1)
    found = np.isfinite(cost[np.arange(len(rows)), best])
    joints = turned[np.arange(len(rows)), best]
    code = np.where(found, 0, np.where(~ok.any(axis=1), 1, np.where(~(ok & same).any(axis=1), 2, 3)))
    return joints, found, code


def _seeds(request: BranchRequest, rows, lo, hi, n_seeds: int, rng) -> np.ndarray:
    """Random starts (n, S, nj) inside each target's wanted joint intervals and the limits."""
    a = np.maximum(request.lower[rows], lo)
    b = np.minimum(request.upper[rows], hi)
    a = np.where(np.isfinite(a), a, np.maximum(lo, -np.pi))
    b = np.where(np.isfinite(b), b, np.minimum(hi, np.pi))
    empty = a >= b
    a, b = np.where(empty, lo, a), np.where(empty, hi, b)
    return rng.uniform(a[:, None, :], b[:, None, :], size=(len(a), n_seeds, a.shape[1]))


def solve_nominal(robot: RobotModel, tcp: np.ndarray, targets: np.ndarray, *,
                  request: BranchRequest | None = None, reference: np.ndarray | None = None,
                  sequential: bool = False, n_seeds: int = 16, seed: int = 0,
                  limits: np.ndarray | None = None, retry: bool = True) -> NominalSolution:
    """Nominal joint solutions (N, nj) rad of tool frames ``targets`` (N, 4, 4) mm, base frame.

    Parameters
    ----------
    tcp : ndarray (4, 4)
        The controller's tool frame in the flange frame (mm).
    request : BranchRequest, optional
        The wanted branch per target (default: any).
    reference : ndarray (N, nj) or (nj,) rad, optional
        Among the solutions on the branch, the one nearest this (default the zero pose). It is
        also tried as a start.
    sequential : bool
        Each target's reference is the previous target's solution (the first one's is
        ``reference``): a controller that goes to the nearest solution from where it is. The
        previous solution is then tried as a start too.
    n_seeds : int
        Random starts per target in the first pass (inside the wanted joint intervals, from
        ``seed``); with ``retry``, a target without a solution gets four times as many in a second
        pass.
    limits : ndarray (nj, 2) rad, optional
        Default the robot's joint limits.
    """
    targets = np.asarray(targets, dtype=float)
    n, nj = len(targets), robot.n_joints
    limits = robot.joint_limits if limits is None else np.asarray(limits, dtype=float)
    lo, hi = limits.T
    request = BranchRequest.any(n, nj) if request is None else request
    ref = np.zeros((n, nj)) if reference is None else np.broadcast_to(np.asarray(reference, float), (n, nj)).copy()
    rng = np.random.default_rng(seed)
    pose = chain_pose_function(Chain.from_robot(robot), robot.parameter_vector, tcp)
    geometry = ConfigurationGeometry.of(robot)
    pool = [np.empty((n, 0, nj)), np.empty((n, 0), bool), np.empty((n, 0, 2), int)]
    closest = np.full(n, np.inf)        # the smallest position error any start reached (mm)

    def add(rows, starts):
        """Solve from starts (len(rows), S, nj) and add the results to the rows' candidates."""
        k = starts.shape[1]
        rep = np.repeat(targets[rows], k, axis=0)
        sol = solve_poses(pose, rep[:, :3, :3], rep[:, :3, 3], starts.reshape(-1, nj), limits, tol_mm=TOL_MM,
                          tol_rad=TOL_RAD)
        cand = np.full((n, k, nj), np.nan)
        ok = np.zeros((n, k), bool)
        flags = np.full((n, k, 2), -1)
        cand[rows] = sol.joints.reshape(-1, k, nj)
        ok[rows] = sol.converged.reshape(-1, k)
        flags[rows] = geometry.flags(sol.joints).reshape(-1, k, 2)
        closest[rows] = np.minimum(closest[rows], sol.position_error.reshape(-1, k).min(axis=1))
        for i, part in enumerate((np.nan_to_num(cand), ok, flags)):
            pool[i] = np.concatenate([pool[i], part], axis=1)

    def choose():
        cand, ok, flags = pool
        if not sequential:
            return _choose(cand, ok, flags, request, np.arange(n), lo, hi, ref[:, None, :])
        joints, found, code = np.zeros((n, nj)), np.zeros(n, bool), np.zeros(n, int)
        previous = ref[0]
        for i in range(n):          # light: the solves are batched; only the choice is serial
            q, f, c = _choose(cand[i:i + 1], ok[i:i + 1], flags[i:i + 1], request, [i], lo, hi,
                              previous[None, None, :])
            joints[i], found[i], code[i] = q[0], f[0], c[0]
            if f[0]:
                previous = q[0]
        return joints, found, code

    add(np.arange(n), np.concatenate([np.clip(ref, lo, hi)[:, None], _seeds(request, np.arange(n), lo, hi,
                                                                           n_seeds, rng)], axis=1))
    joints, found, code = choose()
    missing = np.flatnonzero(~found)
    if len(missing) and retry:
        add(missing, _seeds(request, missing, lo, hi, 4 * n_seeds, rng))
        joints, found, code = choose()
    if sequential and n > 1:
        # continuation: start each target from the solution chosen for the one before it, again
        # where that choice changed, until the chain is stable (a pass fixes it one step at least)
        tried = np.full((n, nj), np.nan)
        for _ in range(MAX_CONTINUATIONS):
            starts = np.vstack([ref[:1], np.where(found[:-1, None], joints[:-1], ref[1:])])
            rows = np.flatnonzero(~np.all(np.isclose(starts, tried), axis=1))
            if not len(rows):
                break
            tried[rows] = starts[rows]
            add(rows, starts[rows][:, None])
            joints, found, code = choose()
    texts = {0: "", 2: "no solution with the wanted shoulder/elbow configuration",
             3: "no solution with the wanted joint quadrants or signs inside the joint limits"}
    reasons = [texts[int(c)] if c != 1 else
               "no solution inside the joint limits (" + ("out of reach" if d > 1.0 else
                                                          f"the search ends {d:.2g} mm away: a singular pose") + ")"
               for c, d in zip(code, closest)]
    joints[~found] = np.nan
    out_flags = geometry.flags(np.where(found[:, None], joints, 0.0))
    out_flags[~found] = -1
    return NominalSolution(joints, found, reasons, out_flags)


__all__ = ["BranchRequest", "NominalSolution", "solve_nominal", "chain_pose_function", "nominal_tool_frames"]

"""The ISO 9283 test poses: the cube, its measuring plane, P1-P5 and the cycle order.

ISO 9283:1998, clause 6 (test conditions): the test cube has its edges parallel to the base
frame and the largest volume that fits in the working space; the measuring plane is one of its
four diagonal planes (two opposite edges); P1 is the cube's centre (the intersection of the
plane's diagonals) and P2-P5 lie on the plane's diagonals at 10 % of the diagonal's length from
its corners; each cycle visits P1, P5, P4, P3, P2, and the test has 30 cycles. The tool's
orientation is held at every point.

Corners: C1-C4 the bottom face counter-clockwise from (x_min, y_min), C5-C8 above them (C5 over
C1). The measuring planes are named by their corners in order around the rectangle:
``C1-C2-C7-C8`` (the default), ``C2-C3-C8-C5``, ``C3-C4-C5-C6``, ``C4-C1-C6-C7``; P2 is near the
first corner, P3 the second, P4 the third, P5 the fourth.

"Fits" is checked, not assumed: a cube is inside the working space here when every point of an
n x n x n grid over it (corners, edges, faces and inside; 5 per edge by default) and P1-P5 has a
nominal inverse-kinematics solution with the held orientation, on the branch of the centre's
solution, inside ``limit_share`` of every joint range, above ``floor``, and away from
singularities (inverse condition of the Jacobian, orientation rows times 200 mm, at least
``singular``). The largest cube is searched over centres in the vertical half-plane through the
robot's front (the azimuth of its zero pose's tool point): a grid of radii and heights, a
bisection of the edge at each (on a 3 x 3 x 3 grid), then two finer grids around the best, then
a bisection of the best cube's edge on the full grid.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from calib_core.models.arm_configuration import ConfigurationGeometry
from calib_core.models.frames import make_frames, matrix_to_abc
from calib_core.models.kinematics import Chain
from calib_core.use.nominal_ik import chain_pose_function, nominal_tool_frames, solve_nominal
from calib_core.use.pose_solver import solve_poses
from calib_core.robot.programs.base import fmt
from calib_core.models.robots import RobotModel, parse_robot

CORNERS = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                    [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], dtype=float) / 2.0
PLANES = {"C1-C2-C7-C8": (1, 2, 7, 8), "C2-C3-C8-C5": (2, 3, 8, 5),
          "C3-C4-C5-C6": (3, 4, 5, 6), "C4-C1-C6-C7": (4, 1, 6, 7)}
CYCLE_ORDER = (1, 5, 4, 3, 2)
ORIENTATION_SCALE = 200.0
SEARCH_GRID = 3             # points per edge while searching (the cube found is checked on ``grid``)
CHECK_ITERATIONS = 30       # a point of a cube is solved from the centre's joints: near, so few iterations


def measuring_points(centre: np.ndarray, size: float, plane: str = "C1-C2-C7-C8") -> np.ndarray:
    """P1-P5 (5, 3) mm of the cube of edge ``size`` around ``centre`` on ``plane``."""
    if plane not in PLANES:
        raise ValueError(f"plane: expected one of {', '.join(PLANES)}, got {plane!r}")
    c = np.asarray(centre, dtype=float)
    corner = [c + size * CORNERS[k - 1] for k in PLANES[plane]]
    near = [corner[i] + 0.1 * (corner[(i + 2) % 4] - corner[i]) for i in range(4)]
    return np.array([c, *near])


def cube_grid(centre: np.ndarray, size: float, n: int) -> np.ndarray:
    """An n x n x n grid (n^3, 3) mm over the cube (corners included)."""
    t = np.linspace(-0.5, 0.5, n)
    g = np.stack(np.meshgrid(t, t, t, indexing="ij"), axis=-1).reshape(-1, 3)
    return np.asarray(centre, dtype=float) + size * g


@dataclass
class CubeCheck:
    """What a cube's feasibility check found."""

    feasible: bool
    joints: np.ndarray          # (K, nj) rad of the checked points (NaN where none)
    points: np.ndarray          # (K, 3) mm
    reason: str


@dataclass
class IsoPlan:
    """An ISO 9283 test plan.

    Attributes
    ----------
    centre, size : ndarray (3,) mm, float mm
        The cube.
    plane : str
    points : ndarray (5, 3) mm
        P1-P5 in the base frame.
    orientation : ndarray (3, 3)
        The held tool orientation (base frame).
    joints : ndarray (5, nj) rad
        Nominal joints of P1-P5 (one branch).
    cycles : int
    largest : float
        Edge of the largest cube found at this centre (>= size).
    grid_joints : ndarray (K, nj) rad
        Joints of the checked grid (the evidence that the cube fits).
    """

    robot: RobotModel
    tcp: np.ndarray
    centre: np.ndarray
    size: float
    plane: str
    points: np.ndarray
    orientation: np.ndarray
    joints: np.ndarray
    cycles: int
    largest: float
    grid_points: np.ndarray
    grid_joints: np.ndarray

    def rows(self) -> list[tuple[int, int]]:
        """(cycle, pose) in test order: every cycle P1, P5, P4, P3, P2."""
        return [(c + 1, p) for c in range(self.cycles) for p in CYCLE_ORDER]

    def to_csv(self) -> str:
        """The plan table: ``cycle, pose, x_c, y_c, z_c, a_c, b_c, c_c`` (mm, deg) and ``q1..qn`` (deg)."""
        from_abc = _abc(self.orientation)
        nj = self.joints.shape[1]
        lines = [",".join(["cycle", "pose", "x_c", "y_c", "z_c", "a_c", "b_c", "c_c"] +
                          [f"q{j + 1}" for j in range(nj)])]
        for cycle, pose in self.rows():
            p, q = self.points[pose - 1], np.degrees(self.joints[pose - 1])
            lines.append(",".join([str(cycle), str(pose)] + [fmt(v, 4) for v in p] + [fmt(v, 6) for v in from_abc]
                                  + [fmt(v, 6) for v in q]))
        return "\n".join(lines) + "\n"

    def to_dict(self) -> dict:
        """JSON types (mm, deg; values within 1e-9 of zero written as 0)."""
        def clean(a):
            return np.where(np.abs(a) < 1e-9, 0.0, a).tolist()
        return {"standard": "ISO 9283:1998", "robot": self.robot.key, "centre_mm": clean(self.centre),
                "size_mm": self.size, "largest_mm": self.largest, "plane": self.plane, "cycles": self.cycles,
                "cycle_order": [f"P{p}" for p in CYCLE_ORDER], "tcp": self.tcp.tolist(),
                "orientation_abc_deg": _abc(self.orientation).tolist(),
                "points": [{"pose": f"P{i + 1}", "xyz_mm": clean(p), "joints_deg": clean(np.degrees(q))}
                           for i, (p, q) in enumerate(zip(self.points, self.joints))],
                "checked_points": int(len(self.grid_points))}


def _abc(R: np.ndarray) -> np.ndarray:
    return matrix_to_abc(R[None])[0]


class CubeFinder:
    """Checks cubes of one robot, tool and held orientation (batched over cubes)."""

    def __init__(self, robot: RobotModel, tcp: np.ndarray, orientation: np.ndarray, *, limit_share: float = 0.95,
                 floor: float = 80.0, singular: float = 0.005, grid: int = 5):
        if not 0 < limit_share <= 1:
            raise ValueError(f"limit_share: expected a share in (0, 1], got {limit_share!r}")
        if not 2 <= grid <= 9:
            raise ValueError(f"grid: expected 2 to 9 points per edge, got {grid!r}")
        self.robot, self.tcp, self.R = robot, np.asarray(tcp, float), np.asarray(orientation, float)
        self.floor, self.singular, self.grid = floor, singular, grid
        lo, hi = robot.joint_limits.T
        mid, half = (lo + hi) / 2, (hi - lo) / 2 * limit_share
        self.limits = np.column_stack([mid - half, mid + half])
        self.chain = Chain.from_robot(robot)
        self.pose = chain_pose_function(self.chain, robot.parameter_vector, self.tcp)
        self.geometry = ConfigurationGeometry.of(robot)

    def centre_solutions(self, centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joints (M, nj) of cube centres (M, 3) nearest the zero pose, and which were found."""
        T = make_frames(np.broadcast_to(self.R, (len(centres), 3, 3)), centres)
        sol = solve_nominal(self.robot, self.tcp, T, limits=self.limits, n_seeds=6, retry=False)
        return sol.joints, sol.found

    def check(self, centres: np.ndarray, sizes: np.ndarray, start: np.ndarray, plane: str,
              grid: int | None = None) -> list[CubeCheck]:
        """Feasibility (see the module docstring) of cubes (M) from their centres' joints (M, nj),
        on a ``grid`` (default the finder's) per edge."""
        m = len(centres)
        grid = self.grid if grid is None else grid
        pts = np.stack([np.vstack([cube_grid(c, s, grid), measuring_points(c, s, plane)])
                        for c, s in zip(centres, sizes)])                         # (M, K, 3)
        k = pts.shape[1]
        flat = pts.reshape(-1, 3)
        starts = np.repeat(start, k, axis=0)
        R = np.broadcast_to(self.R, (len(flat), 3, 3))
        sol = solve_poses(self.pose, R, flat, starts, self.limits, max_iter=CHECK_ITERATIONS)
        joints = sol.joints.reshape(m, k, -1)
        ok = sol.converged.reshape(m, k)
        same = np.all(self.geometry.flags(sol.joints).reshape(m, k, 2) ==
                      self.geometry.flags(start)[:, None, :], axis=-1)
        wrist = np.sign(joints[..., 4]) == np.sign(start[:, None, 4])
        _, _, J = self.pose(sol.joints)
        J[:, 3:] *= ORIENTATION_SCALE
        sv = np.linalg.svd(J, compute_uv=False)
        regular = (sv[:, -1] / sv[:, 0] >= self.singular).reshape(m, k)
        high = pts[..., 2] >= self.floor
        out = []
        for i in range(m):
            good = ok[i] & same[i] & wrist[i] & regular[i] & high[i]
            if good.all():
                out.append(CubeCheck(True, joints[i], pts[i], ""))
                continue
            j = int(np.flatnonzero(~good)[0])
            why = ("below the floor" if not high[i, j] else "no solution inside the joint limits with the held "
                   "orientation" if not ok[i, j] else "another configuration than the centre's"
                   if not (same[i, j] and wrist[i, j]) else "near a singularity")
            out.append(CubeCheck(False, np.where(good[:, None], joints[i], np.nan), pts[i],
                                 f"point {np.round(pts[i, j], 1).tolist()} mm: {why}"))
        return out

    def largest(self, centres: np.ndarray, plane: str, upper: float, steps: int = 9, lower: float = 0.0,
                grid: int | None = None, start: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Largest feasible edge (M,) mm in [lower, upper] at each centre (0 where the centre fails)
        by bisection on a ``grid`` per edge, and the centres' joints (M, nj)."""
        if start is None:
            start, found = self.centre_solutions(centres)
        else:
            found = np.ones(len(centres), bool)
        lo = np.full(len(centres), float(lower))
        hi = np.full(len(centres), float(upper))
        alive = found.copy()
        for _ in range(steps):
            idx = np.flatnonzero(alive)
            if not len(idx):
                break
            mid = (lo[idx] + hi[idx]) / 2
            checks = self.check(centres[idx], mid, start[idx], plane, grid)
            fits = np.array([c.feasible for c in checks])
            lo[idx[fits]] = mid[fits]
            hi[idx[~fits]] = mid[~fits]
        return np.where(found, lo, 0.0), start


def reach(robot: RobotModel, tcp: np.ndarray) -> float:
    """Largest distance (mm) of the tool point from the base origin over random poses (a scale for the search)."""
    rng = np.random.default_rng(0)
    q = rng.uniform(*robot.joint_limits.T, size=(4000, robot.n_joints))
    return float(np.linalg.norm(nominal_tool_frames(robot, tcp, q)[:, :3, 3], axis=1).max())


def _search(finder: CubeFinder, robot: RobotModel, plane: str, floor: float, limit_share: float):
    """Centre (3,), the centre's joints (nj,) and the edge (mm) of the largest cube found."""
    tcp = finder.tcp
    scale = reach(robot, tcp)
    front = nominal_tool_frames(robot, tcp, np.zeros((1, robot.n_joints)))[0, :3, 3]
    azimuth = np.arctan2(front[1], front[0])
    direction = np.array([np.cos(azimuth), np.sin(azimuth), 0.0])

    def centres(r, z):
        rr, zz = np.meshgrid(r, z, indexing="ij")
        return rr.reshape(-1, 1) * direction + np.column_stack([0 * rr.ravel(), 0 * rr.ravel(), zz.ravel()])

    # the search checks a 3 x 3 x 3 grid per cube, the cube found the full grid
    r_grid = np.linspace(0.15, 0.85, 6) * scale
    z_grid = np.linspace(max(floor, -0.5 * scale), 0.9 * scale, 6)
    coarse = centres(r_grid, z_grid)
    edges, _ = finder.largest(coarse, plane, upper=scale, steps=7, grid=SEARCH_GRID)
    best = int(np.argmax(edges))
    if edges[best] <= 0:
        raise ValueError(f"no cube fits: no centre in front of {robot.key} is reachable with the held orientation "
                         f"inside {limit_share:g} of the joint ranges (check --orientation and --tcp)")
    dr, dz = r_grid[1] - r_grid[0], z_grid[1] - z_grid[0]
    centre, found = coarse[best], float(edges[best])
    for _ in range(2):          # finer grids around the best: +-1 step, then +-1/2 step
        fine = centres(centre @ direction + np.linspace(-dr, dr, 5), centre[2] + np.linspace(-dz, dz, 5))
        edges_f, starts_f = finder.largest(fine, plane, upper=min(scale, 1.3 * found + 1.0), steps=8,
                                           grid=SEARCH_GRID)
        best_f = int(np.argmax(edges_f))
        centre, start, found = fine[best_f], starts_f[best_f], float(edges_f[best_f])
        dr, dz = dr / 2, dz / 2
    edge, _ = finder.largest(centre[None], plane, upper=found, lower=0.6 * found, steps=6, start=start[None])
    if not finder.check(centre[None], edge, start[None], plane)[0].feasible:     # below 0.6 of the search's
        edge, _ = finder.largest(centre[None], plane, upper=0.6 * found, steps=8, start=start[None])
    return centre, start, float(edge[0])


@lru_cache(maxsize=32)
def _cached_search(robot_json: str, tcp: bytes, R: bytes, plane: str, limit_share: float, floor: float,
                   singular: float, grid: int):
    """:func:`_search` once per robot, tool, orientation and limits (a page asks for the plan, then
    for its program: the same cube)."""
    robot = parse_robot(json.loads(robot_json))
    finder = CubeFinder(robot, np.frombuffer(tcp).reshape(4, 4), np.frombuffer(R).reshape(3, 3),
                        limit_share=limit_share, floor=floor, singular=singular, grid=grid)
    return _search(finder, robot, plane, floor, limit_share)


def plan_iso(robot: RobotModel, *, tcp: np.ndarray | None = None, orientation: np.ndarray | None = None,
             size: float | None = None, plane: str = "C1-C2-C7-C8", cycles: int = 30, limit_share: float = 0.95,
             floor: float = 80.0, singular: float = 0.005, grid: int = 5) -> IsoPlan:
    """The ISO 9283 plan of ``robot`` (see the module docstring).

    Parameters
    ----------
    tcp : ndarray (4, 4), optional
        The test tool in the flange frame (default the robot file's tool point).
    orientation : ndarray (3, 3), optional
        The held tool orientation in the base frame (default: tool z pointing down, ``Ry(180 deg)``).
    size : float, optional
        The cube's edge (mm); default the largest that fits. A size that does not fit is an error
        that names the largest.
    """
    if plane not in PLANES:
        raise ValueError(f"plane: expected one of {', '.join(PLANES)}, got {plane!r}")
    if not (isinstance(cycles, int) and 2 <= cycles <= 1000):
        raise ValueError(f"cycles: expected 2 to 1000, got {cycles!r}")
    if size is not None and not (np.isfinite(size) and size > 0):
        raise ValueError(f"cube_size: expected a positive edge in mm, got {size!r}")
    tcp = make_frames(np.eye(3), robot.tool) if tcp is None else np.asarray(tcp, dtype=float)
    R = np.diag([-1.0, 1.0, -1.0]) if orientation is None else np.asarray(orientation, dtype=float)
    finder = CubeFinder(robot, tcp, R, limit_share=limit_share, floor=floor, singular=singular, grid=grid)
    centre, start, largest = _cached_search(json.dumps(robot.to_dict(), sort_keys=True), tcp.tobytes(), R.tobytes(),
                                            plane, float(limit_share), float(floor), float(singular), int(grid))
    size = largest if size is None else size
    check = finder.check(centre[None], np.array([size]), start[None], plane)[0]
    if not check.feasible:
        raise ValueError(f"cube_size: a cube of {size:g} mm does not fit ({check.reason}); the largest found is "
                         f"{largest:.1f} mm around {np.round(centre, 1).tolist()} mm")
    points = measuring_points(centre, size, plane)
    joints = check.joints[-5:]
    return IsoPlan(robot, tcp, centre.copy(), float(size), plane, points, R, joints, cycles, max(largest, float(size)),
                   check.points, check.joints)


__all__ = ["plan_iso", "IsoPlan", "measuring_points", "cube_grid", "CubeFinder", "PLANES", "CYCLE_ORDER", "CORNERS"]

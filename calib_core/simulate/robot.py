"""The truth of a simulated tracker session as a robot one can command (for checks on known truth).

:class:`SimulatedRobot` puts the simulation's true geometry at ``q + dq(q)`` for commanded joints
``q``: gravity compliance and gear harmonics with the session's phases, and the backlash of
joints 1-3 as taken up by an approach from one side (``approach = +1``: every joint arrives
moving in its positive direction, as a campaign with an approach move does), so the same
command always gives the same pose. Poses are in the tracker frame (mm), as the sensor sees
them; a calibrated model's ``base2tracker`` maps its base frame there.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from calib_core.models.frames import make_frames
from calib_core.models.kinematics import forward_frames
from calib_core.models.measurement import tracker_rotation
from calib_core.simulate.session import DEG, SimulationTruth, joint_errors


class SimulatedRobot:
    """Tool frames of the true robot of a position (tracker) simulation.

    Parameters
    ----------
    truth : SimulationTruth
        From :func:`calib_core.simulate.session.simulate` with a tracker preset (position or pose;
        the tool point is the first target's).
    approach : {+1, -1}
        Direction from which every joint arrives (takes up the backlash).
    """

    def __init__(self, truth: SimulationTruth, approach: int = 1):
        if truth.model.measurement == "cable":
            raise ValueError("SimulatedRobot: needs a tracker (position or pose) simulation")
        if approach not in (1, -1):
            raise ValueError(f"approach: expected +1 or -1, got {approach!r}")
        self.truth, self.approach = truth, approach
        m = truth.model.position_model()        # the first target's tool point and the tracker frame
        v = m.values
        self.kin, self.tool = v[:m.n_kin], v[m.n_kin:m.n_kin + 3]
        self.M = m.base2tracker @ tracker_rotation(v[m.n_kin + 3:m.n_kin + 6])
        self.t = v[m.n_kin + 6:m.n_kin + 9]

    def joint_deviation(self, joints: np.ndarray) -> np.ndarray:
        """``dq`` (N, nj) rad of commanded joints (N, nj) rad."""
        q = np.asarray(joints, dtype=float)
        sizes = self.truth.nongeometric
        if sizes is None:
            return np.zeros_like(q)
        harmonic_joints = self.truth.spec.harmonic_joints if self.truth.spec else 6
        dq = joint_errors(q, replace(sizes, backlash=0.0), np.random.default_rng(0), phases=self.truth.phases,
                          harmonic_joints=harmonic_joints)
        dq[:, :3] += 0.5 * sizes.backlash * DEG * self.approach
        return dq

    def tool_frames(self, joints: np.ndarray, tcp: np.ndarray | None = None) -> np.ndarray:
        """Tool frames (N, 4, 4) mm in the tracker frame; ``tcp`` (4, 4) in the flange frame,
        default the true tool point with the flange's orientation."""
        q = np.asarray(joints, dtype=float)
        F = forward_frames(self.truth.model.chain, self.kin, q + self.joint_deviation(q))
        tcp = make_frames(np.eye(3), self.tool) if tcp is None else tcp
        base2tracker = make_frames(self.M, self.t)
        return base2tracker @ F @ tcp

    def positions(self, joints: np.ndarray) -> np.ndarray:
        """True tool points (N, 3) mm in the tracker frame."""
        return self.tool_frames(joints)[:, :3, 3]


__all__ = ["SimulatedRobot"]

"""SGA (paper section III-H): GA geometric identification, then the "SVM" kernel network
compensates the non-geometric residual the GA model leaves.

The two stages are :class:`calib_core.algorithms.compensator.Compensated` with
``geometric='ga'`` and ``compensator='svm'``; ``result_.values/std`` are the GA's.
"""
from __future__ import annotations

from .compensator import Compensated


class SVMGA(Compensated):
    """GA geometric stage, then the kernel network (``svm``) on its residual.

    Parameters
    ----------
    geometric_options : dict or None
        Options of the ``ga`` stage (default: the GA's defaults).
    compensator_options : dict or None
        Options of the ``svm`` stage (default: the kernel network's defaults).
    random_state : int or Generator
        Seeds both stages (each gets its own integer seed drawn from it).
    """

    key = "sga"
    kind = "hybrid"
    stages = {"ga": "ga", "svm": "svm"}
    _parameter_constraints = {}

    @classmethod
    def _stage_route(cls, stage, option):
        return ("geometric_options" if stage == "ga" else "compensator_options", option)

    def __init__(self, geometric_options=None, compensator_options=None, random_state=0):
        self.geometric_options = geometric_options
        self.compensator_options = compensator_options
        self.random_state = random_state

    def _stages(self):
        return "ga", "svm"

    def predictor(self):
        """The fitted prediction: the compensator stage's (it holds the geometric stage's as its base)."""
        return self.compensator_.predictor()

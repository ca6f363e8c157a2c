"""SGA (paper section III-H): GA geometric identification, then the "SVM" kernel network
compensates the non-geometric residual the GA model leaves.

The two stages are :class:`calib_core.methods.compensator.Compensated`'s with a ``ga``
estimator as the geometric stage and an ``svm`` one as the residual stage; ``result_.values/std``
are the GA's.
"""
from __future__ import annotations

from calib_core.methods.compensator import Compensated


class SVMGA(Compensated):
    """GA geometric stage, then the kernel network (``svm``) on its residual.

    Parameters
    ----------
    ga : GeneticAlgorithm or None
        The ``ga`` stage (``ga__generations``, ...; default: the GA's defaults).
    svm : KernelNetwork or None
        The ``svm`` stage (``svm__n_networks``, ...; default: the kernel network's defaults).
    random_state : int or Generator
        Seeds both stages (each gets its own integer seed drawn from it).
    """

    key = "sga"
    kind = "hybrid"
    stages = {"ga": "ga", "svm": "svm"}
    # the dicts of stage options sga took before its stages were estimators
    legacy_names = {"geometric_options": "ga", "compensator_options": "svm"}
    _parameter_constraints = {}

    def __init__(self, ga=None, svm=None, random_state=0):
        self.ga = self.default_stage("ga") if ga is None else ga
        self.svm = self.default_stage("svm") if svm is None else svm
        self.random_state = random_state

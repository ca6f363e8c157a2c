"""LMGA (paper section III-G): a GA global search, then LM refinement of its best."""
from __future__ import annotations

from calib_core.methods.base import Calibrator, clone, share

GA_SHARE = 0.8  # share of the progress range given to the GA stage


class LMGA(Calibrator):
    """Genetic-algorithm search followed by Levenberg-Marquardt from the best individual.

    The GA (:class:`~calib_core.methods.ga.GeneticAlgorithm`) explores the box
    ``x0 +- ga__bound_scale * model.scale`` without derivatives; LM then converges
    from its best individual and gives the parameter standard deviations (its
    covariance ``s^2 (J^T J)^-1`` at the solution). Samples of zero weight are
    left out of both stages, so they change nothing.

    Parameters
    ----------
    ga : GeneticAlgorithm or None
        The GA stage (default: the GA's defaults with 150 generations, fewer than the plain
        GA's 550: LM does the fine work); public: ``ga__population_size``, ``ga__generations``,
        ``ga__bound_scale``, ``ga__eta_mutation``, ``ga__tournament_size``.
    lm : LevenbergMarquardt or None
        The LM stage (default: LM's defaults); public: ``lm__max_iter``, ``lm__damping``.
    random_state : int or Generator
        Seed of the GA (LM is deterministic); the stages' own ``random_state`` is not used.
    """

    key = "lmga"
    kind = "geometric"
    stages = {"ga": "ga", "lm": "lm"}
    stage_defaults = {"ga": {"generations": 150}}
    stage_options = {"ga": ("population_size", "generations", "bound_scale", "eta_mutation", "tournament_size"),
                     "lm": ("max_iter", "damping")}
    legacy_names = {   # the prefixed names lmga took before its stages were estimators
        "ga_population_size": "ga__population_size", "ga_generations": "ga__generations",
        "ga_bound_scale": "ga__bound_scale", "ga_eta_mutation": "ga__eta_mutation",
        "ga_tournament_size": "ga__tournament_size", "lm_max_iter": "lm__max_iter", "lm_damping": "lm__damping",
    }
    _parameter_constraints = {}

    def __init__(self, ga=None, lm=None, random_state=0):
        self.ga = self.default_stage("ga") if ga is None else ga
        self.lm = self.default_stage("lm") if lm is None else lm
        self.random_state = random_state

    def _fit(self, train, model, weight, rng, progress):
        x_ga, ga_info = self.ga.search(train, model, weight, rng, progress, span=(0.0, GA_SHARE))
        keep = weight > 0
        lm = clone(self.lm)
        lm.fit(train.subset(keep), model.with_x(x_ga), sample_weight=weight[keep],
               progress=share(progress, GA_SHARE, 1.0))
        res = lm.result_
        history = ([{"stage": "ga", **h} for h in ga_info["history"]]
                   + [{"stage": "lm", **h} for h in res.history])
        message = f"GA: {ga_info['message']}; LM: {res.message}"
        self._geometric_result(lm.model_, res.std[model.mask], n_iter=ga_info["n_iter"] + res.n_iter,
                               history=history, success=res.success, message=message,
                               nfev=ga_info["nfev"] + res.nfev, cost=res.cost,
                               optimality=res.optimality,
                               extra={"ga_rmse": ga_info["history"][-1]["rmse"],
                                      "ga_generations": ga_info["n_iter"], "lm_iterations": res.n_iter})

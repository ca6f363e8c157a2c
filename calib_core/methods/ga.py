"""Real-coded genetic algorithm over the identified parameters (paper section III-E).

The search runs in scaled coordinates ``z = (x - x0) / scale`` (``model.scale``
is the typical size of each parameter's error, mm or rad), inside the box
``|z| <= bound_scale``. One generation: tournament selection on the sorted
population, simulated binary crossover (SBX, Deb & Agrawal 1995), polynomial
mutation (Deb & Goyal 1996) whose span shrinks linearly to zero over the
generations, and elitism (the best individuals survive unchanged). When the
best fitness stalls, an elitist restart re-seeds the non-elite population
around the best individual. The fitness is the weighted training RMSE.

With ``surrogate=False`` each generation's offspring are evaluated in one
batched ``model.predict`` call and no derivatives are used (the paper's GA, many times
slower). By default
(``surrogate=True``) the fitness is evaluated on the first-order model of the
weighted residual ``r(z) ~ r_c + J_c (z - z_c)`` around the current best
individual ``z_c``, refreshed from the true model every ``refresh``
generations (and the population re-scored); at the end the elite is re-scored
on the true model and the best kept. Over the search box the residual is
nearly linear in the parameters (errors of mm and tenths of a degree), so the
surrogate ranks individuals as the true model does at a small part of the cost (the fit
times: ``benchmarks/bench_accuracy.py speed`` and the README; the accuracy:
tests/core/test_ga.py).
"""
from __future__ import annotations

import numpy as np

from calib_core.methods.constraints import Boolean, Interval
from calib_core.methods.base import Calibrator, notify


def _sbx(a: np.ndarray, b: np.ndarray, eta: float, rng: np.random.Generator):
    """SBX children of parent rows a, b (P, n) with distribution index eta."""
    u = rng.random(a.shape)
    beta = np.where(u <= 0.5, (2.0 * u) ** (1.0 / (eta + 1.0)),
                    (0.5 / (1.0 - u)) ** (1.0 / (eta + 1.0)))
    return 0.5 * ((1 + beta) * a + (1 - beta) * b), 0.5 * ((1 - beta) * a + (1 + beta) * b)


def _polynomial_step(shape, eta: float, rng: np.random.Generator) -> np.ndarray:
    """Polynomial-mutation perturbations in [-1, 1] with distribution index eta."""
    u = rng.random(shape)
    return np.where(u < 0.5, (2.0 * u) ** (1.0 / (eta + 1.0)) - 1.0,
                    1.0 - (2.0 * (1.0 - u)) ** (1.0 / (eta + 1.0)))


class GeneticAlgorithm(Calibrator):
    """Real-coded GA (tournament, SBX, polynomial mutation, elitism, restarts).

    Parameters
    ----------
    population_size : int or None
        Individuals per generation; None: ``3 * n`` (at least 30), n the number
        of identified parameters.
    generations : int
        Number of generations after the initial one (default 550; with ``surrogate=False``
        every generation is one batched call of the true model).
    initial_factor : int
        The initial population is ``initial_factor * population_size`` random
        individuals (one of them the start point) of which the best
        ``population_size`` are kept: a larger first generation.
    bound_scale : float
        Half-width of the search box in units of ``model.scale`` (1 mm for
        lengths, 0.25 deg for angles, 5-10 mm for the setup unknowns). The
        default 8 holds the true errors of the paper preset and its least-squares
        optimum, which also absorbs non-geometric errors.
    init_scale : float
        Standard deviation of the random initial individuals around the start
        point, in scale units (clipped to the box).
    tournament_size : int
        Individuals drawn per tournament; the fittest becomes a parent.
    crossover_rate : float
        Probability that a parent pair is recombined (else copied).
    eta_crossover : float
        SBX distribution index; larger keeps children closer to their parents.
    mutation_rate : float or None
        Probability per gene of a polynomial mutation; None: ``3 / n``.
    eta_mutation : float
        Polynomial-mutation distribution index. The step is a fraction of the box
        width ``2 * bound_scale`` that shrinks linearly to zero over the
        generations.
    elite : int
        Best individuals copied unchanged into the next generation.
    restart_patience : int
        Generations without a relative improvement of the best fitness above
        1e-6 after which the non-elite individuals are re-drawn around the best
        (standard deviation ``init_scale`` times the remaining fraction of the
        run); 0 disables restarts.
    surrogate : bool
        Evaluate the fitness on the first-order residual model around the best
        individual (default True), or on the true model every time (False).
    refresh : int
        Generations between refreshes of the surrogate at the best individual (default 25, >= 1).
    random_state : int or Generator
        Seed of all random draws; the draws do not depend on the sample weights.
    """

    key = "ga"
    kind = "geometric"
    _parameter_constraints = {
        "population_size": [None, Interval(int, 4, 5000)],
        "generations": [Interval(int, 1, 20000)],
        "initial_factor": [Interval(int, 1, 20)],
        "bound_scale": [Interval(float, 0, 1e3, closed="right")],
        "init_scale": [Interval(float, 0, 1e3, closed="right")],
        "tournament_size": [Interval(int, 1, 100)],
        "crossover_rate": [Interval(float, 0, 1)],
        "eta_crossover": [Interval(float, 0, 1e4)],
        "mutation_rate": [None, Interval(float, 0, 1)],
        "eta_mutation": [Interval(float, 0, 1e4)],
        "elite": [Interval(int, 0, 100)],
        "restart_patience": [Interval(int, 0, 100000)],
        "surrogate": [Boolean()],
        "refresh": [Interval(int, 1, 20000)],
    }

    def __init__(self, population_size: int | None = None, generations: int = 550,
                 initial_factor: int = 4, bound_scale: float = 8.0, init_scale: float = 1.0,
                 tournament_size: int = 3, crossover_rate: float = 0.9, eta_crossover: float = 15.0,
                 mutation_rate: float | None = None, eta_mutation: float = 100.0, elite: int = 2,
                 restart_patience: int = 60, surrogate: bool = True, refresh: int = 25, random_state=0):
        self.population_size = population_size
        self.generations = generations
        self.initial_factor = initial_factor
        self.bound_scale = bound_scale
        self.init_scale = init_scale
        self.tournament_size = tournament_size
        self.crossover_rate = crossover_rate
        self.eta_crossover = eta_crossover
        self.mutation_rate = mutation_rate
        self.eta_mutation = eta_mutation
        self.elite = elite
        self.restart_patience = restart_patience
        self.surrogate = surrogate
        self.refresh = refresh
        self.random_state = random_state

    def _fit(self, train, model, weight, rng, progress):
        x, info = self.search(train, model, weight, rng, progress)
        self._geometric_result(model.with_x(x), None, **info)

    def search(self, train, model, weight, rng, progress=None, span=(0.0, 1.0)):
        """Run the GA; returns the best identified vector x (n,) and result info.

        ``weight`` (N,) are normalised sample weights; samples of zero weight
        are left out of the fitness, so they change nothing. ``span`` maps
        the GA's progress fractions into a part of the caller's range.
        """
        keep = weight > 0
        joints, y, w = train.joints[keep], train.measurements[keep], weight[keep]
        n, dim = model.n, model.dim
        x0, scale, bound = model.x0, model.scale, float(self.bound_scale)
        size = self.population_size or max(30, 3 * n)
        elite = min(self.elite, size - 1)
        p_mut = 3.0 / max(n, 1) if self.mutation_rate is None else self.mutation_rate
        total_weight = w.sum() * dim

        def true_fitness(Z):  # weighted RMSE (P,) of scaled individuals Z (P, n); one batched call
            e2 = ((model.predict(x0 + Z * scale, joints) - y) ** 2).sum(axis=2)
            return np.sqrt(e2 @ w / total_weight)

        sw = np.sqrt(w)[:, None]
        lin = {}

        def linearize(z):   # r_c (m,) and J_c (m, n) of the weighted residual at scaled z
            pred, J = model.jacobian(x0 + z * scale, joints)
            lin.update(z=z.copy(), r=(sw * (pred - y)).ravel(),
                       J=(sw[:, :, None] * J * scale).reshape(-1, n))

        def surrogate_fitness(Z):
            r = lin["r"] + (Z - lin["z"]) @ lin["J"].T
            return np.sqrt((r ** 2).sum(axis=1) / total_weight)

        if self.surrogate:
            if int(self.refresh) < 1:
                raise ValueError(f"{self.key}: refresh must be >= 1, got {self.refresh!r}")
            linearize(np.zeros(n))
            fitness = surrogate_fitness
        else:
            fitness = true_fitness

        Z = np.clip(rng.normal(0.0, self.init_scale, (self.initial_factor * size, n)), -bound, bound)
        Z[0] = 0.0
        f = fitness(Z)
        nfev = len(Z)
        order = np.argsort(f, kind="stable")[:size]
        Z, f = Z[order], f[order]
        best, stall, restarts = f[0], 0, 0
        history = [{"generation": 0, "rmse": float(f[0]), "cost": 0.5 * f[0] ** 2 * total_weight}]
        n_child = size - elite
        n_pair = (n_child + 1) // 2
        n_lin = 1 if self.surrogate else 0
        for g in range(1, self.generations + 1):
            if self.surrogate and g % int(self.refresh) == 0:
                linearize(Z[0])
                f = fitness(Z)
                order = np.argsort(f, kind="stable")
                Z, f = Z[order], f[order]
                best, n_lin = f[0], n_lin + 1
            remaining = 1.0 - (g - 1) / self.generations
            if self.restart_patience and stall >= self.restart_patience:
                C = Z[0] + rng.normal(0.0, self.init_scale * remaining, (n_child, n))
                stall, restarts = 0, restarts + 1
            else:
                C = self._offspring(Z, n_pair, n_child, rng, bound * remaining, p_mut)
            C = np.clip(C, -bound, bound)
            Z = np.concatenate([Z[:elite], C])
            f = np.concatenate([f[:elite], fitness(C)])
            nfev += n_child
            order = np.argsort(f, kind="stable")
            Z, f = Z[order], f[order]
            stall = 0 if f[0] < best * (1.0 - 1e-6) else stall + 1
            best = min(best, f[0])
            history.append({"generation": g, "rmse": float(f[0]),
                            "cost": 0.5 * f[0] ** 2 * total_weight})
            if g % 10 == 0 or g == self.generations:
                lo, hi = span
                notify(progress, lo + (hi - lo) * g / self.generations,
                       f"{self.key}: generation {g}, weighted RMSE {f[0]:.4f} mm")
        if self.surrogate:   # the elite on the true model; the best of it is the answer
            top = Z[:max(elite, 1) + 3]
            f_true = true_fitness(top)
            Z = top[np.argsort(f_true, kind="stable")]
            f = np.sort(f_true)
            nfev += len(top) + n_lin
        message = (f"{self.generations} generations of {size} individuals, {restarts} restart(s)"
                   + (f", surrogate refreshed {n_lin} times" if self.surrogate else "")
                   + f"; best weighted RMSE {f[0]:.4f} mm")
        info = {"n_iter": self.generations, "history": history, "success": True, "message": message,
                "nfev": int(nfev), "cost": float(history[-1]["cost"])}
        return x0 + Z[0] * scale, info

    def _offspring(self, Z, n_pair, n_child, rng, half_span, p_mut):
        """Tournament selection, SBX and polynomial mutation -> children (n_child, n)."""
        size, n = Z.shape
        # Z is sorted by fitness, so the fittest of a tournament has the lowest index
        winners = rng.integers(0, size, (2 * n_pair, self.tournament_size)).min(axis=1)
        A, B = Z[winners[:n_pair]], Z[winners[n_pair:]]
        c1, c2 = _sbx(A, B, self.eta_crossover, rng)
        cross = (rng.random((n_pair, 1)) < self.crossover_rate) & (rng.random((n_pair, n)) < 0.5)
        C = np.concatenate([np.where(cross, c1, A), np.where(cross, c2, B)])[:n_child]
        mutate = rng.random(C.shape) < p_mut
        return C + mutate * _polynomial_step(C.shape, self.eta_mutation, rng) * 2.0 * half_span

"""Statistics for comparing calibrations: spreads, paired tests, bootstrap intervals.

* :func:`paired_difference` — method minus baseline over paired units (seeds, or
  folds of repeated cross-validation): mean, sd, a 95 % Student-t interval and
  a two-sided p value from the paired t test or the Wilcoxon signed-rank test.
  Random splits and cross-validation folds of one data set share training
  points, so the plain t test is too confident; ``test_train_ratio`` applies
  Nadeau and Bengio's (2003) corrected variance ``(1/n + n_test/n_train) s^2``
  (the rank test has no such correction and is refused with it).
* :func:`bootstrap_rmse` — percentile bootstrap interval of one RMSE over its
  test points.
* :func:`paired_bootstrap_rmse` — interval of ``RMSE_a - RMSE_b`` on the same
  test points (resampling points jointly), for runs on one split.
* :func:`rank_runs` — "best" only when the lowest RMSE beats the runner-up
  beyond the interval of their difference, otherwise "tied" (other minus
  leader: the interval must lie above zero).
"""
from __future__ import annotations

import numpy as np
from scipy import stats as sps

TESTS = ("t", "wilcoxon")


def spread(values) -> dict:
    """``{"mean", "sd", "n"}`` of a sample (sd with ddof=1; 0 for one value)."""
    a = np.asarray(values, dtype=float)
    return {"mean": float(a.mean()), "sd": float(a.std(ddof=1)) if a.size > 1 else 0.0, "n": int(a.size)}


def paired_difference(values, baseline, test: str = "t", level: float = 0.95,
                      test_train_ratio: float | None = None) -> dict:
    """Paired comparison of ``values - baseline`` (both (n,), same units in the same order).

    Parameters
    ----------
    test : {'t', 'wilcoxon'}
        p value from the paired t test, or from the Wilcoxon signed-rank test
        (exact for n <= 50 without ties; independent units only). The interval is always
        Student's t.
    test_train_ratio : float, optional
        n_test / n_train of units that share training points (random splits or folds of one
        data set): corrected variance (Nadeau-Bengio); refused with 'wilcoxon'.

    Returns
    -------
    dict
        ``{"mean", "sd", "n", "low", "high", "level", "p_value", "test", "wins",
        "losses"}``; wins count units where ``values < baseline``.
    """
    if test not in TESTS:
        raise ValueError(f"test: expected one of {TESTS}, got {test!r}")
    if test == "wilcoxon" and test_train_ratio:
        raise ValueError("test: the Wilcoxon signed-rank test has no resampling correction; with "
                         "test_train_ratio use the corrected t test ('t')")
    d = np.asarray(values, dtype=float) - np.asarray(baseline, dtype=float)
    n = d.size
    out = {**spread(d), "level": level, "test": test, "wins": int(np.sum(d < 0)), "losses": int(np.sum(d > 0))}
    if n < 2:
        return {**out, "low": None, "high": None, "p_value": None}
    factor = 1.0 / n + (test_train_ratio or 0.0)
    se = out["sd"] * np.sqrt(factor)
    half = float(sps.t.ppf(0.5 + level / 2, n - 1) * se)
    out["low"], out["high"] = out["mean"] - half, out["mean"] + half
    if test_train_ratio:
        out["test"] = "t (Nadeau-Bengio corrected)" if test == "t" else test
    if np.allclose(d, 0.0):
        p = 1.0
    elif test == "t":
        p = 2.0 * float(sps.t.sf(abs(out["mean"]) / se, n - 1)) if se > 0 else 0.0
    else:
        p = float(sps.wilcoxon(d).pvalue)
    out["p_value"] = p
    return out


def bootstrap_rmse(errors, n_boot: int = 2000, level: float = 0.95, seed: int = 0) -> dict:
    """RMSE of point errors (N,) mm with a percentile bootstrap interval over points."""
    e2 = np.asarray(errors, dtype=float) ** 2
    if e2.size == 0:
        return {"rmse": None, "low": None, "high": None, "level": level, "n_boot": n_boot}
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, e2.size, (n_boot, e2.size))
    boot = np.sqrt(e2[idx].mean(axis=1))
    lo, hi = np.quantile(boot, [0.5 - level / 2, 0.5 + level / 2])
    return {"rmse": float(np.sqrt(e2.mean())), "low": float(lo), "high": float(hi), "level": level,
            "n_boot": n_boot}


def paired_bootstrap_rmse(errors_a, errors_b, n_boot: int = 2000, level: float = 0.95,
                          seed: int = 0) -> dict:
    """``RMSE_a - RMSE_b`` on the same test points (N,), interval from resampling points jointly."""
    a2, b2 = np.asarray(errors_a, float) ** 2, np.asarray(errors_b, float) ** 2
    if a2.shape != b2.shape or a2.size == 0:
        raise ValueError("paired_bootstrap_rmse: expected error arrays of the same non-zero length")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, a2.size, (n_boot, a2.size))
    diff = np.sqrt(a2[idx].mean(axis=1)) - np.sqrt(b2[idx].mean(axis=1))
    lo, hi = np.quantile(diff, [0.5 - level / 2, 0.5 + level / 2])
    return {"diff": float(np.sqrt(a2.mean()) - np.sqrt(b2.mean())), "low": float(lo), "high": float(hi),
            "level": level, "n_boot": n_boot}


def rank_runs(test_errors: dict, paired: bool, n_boot: int = 2000, level: float = 0.95) -> dict:
    """Verdict over runs ``{id: test errors (N,)}``.

    ``paired``: the runs share their test points (same session and split, errors in
    the same order), so :func:`paired_bootstrap_rmse` applies; otherwise the
    difference of independent :func:`bootstrap_rmse` draws is used. The leader is
    the lowest RMSE; ``verdict`` is 'best' when the interval of leader minus
    runner-up lies below zero, else 'tied'.

    Returns
    -------
    dict
        ``{"leader", "runner_up", "verdict", "paired", "differences": {id: {"diff",
        "low", "high", "tied"}}}`` with each other run's difference to the leader (mm).
    """
    ids = [k for k, e in test_errors.items() if e is not None and len(e)]
    out = {"leader": None, "runner_up": None, "verdict": None, "paired": paired, "differences": {}}
    if not ids:
        return out
    rmse = {k: float(np.sqrt(np.mean(np.asarray(test_errors[k], float) ** 2))) for k in ids}
    order = sorted(ids, key=rmse.get)
    out["leader"] = order[0]
    if len(order) == 1:
        return {**out, "verdict": "best"}
    lead = np.asarray(test_errors[order[0]], float)
    for k in order[1:]:
        other = np.asarray(test_errors[k], float)
        if paired:
            d = paired_bootstrap_rmse(other, lead, n_boot, level)
        else:
            rng = np.random.default_rng(0)
            draw = lambda e: np.sqrt((e[rng.integers(0, e.size, (n_boot, e.size))] ** 2).mean(axis=1))
            lo, hi = np.quantile(draw(other) - draw(lead), [0.5 - level / 2, 0.5 + level / 2])
            d = {"diff": rmse[k] - rmse[order[0]], "low": float(lo), "high": float(hi), "level": level}
        out["differences"][k] = {**d, "tied": bool(d["low"] <= 0.0)}
    out["runner_up"] = order[1]
    out["verdict"] = "tied" if out["differences"][order[1]]["tied"] else "best"
    return out

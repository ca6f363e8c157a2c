"""Which rows of a data set train and which test."""

from __future__ import annotations

import numbers

import numpy as np

from calib_core.io.dataset import check_count, check_split


def split_indices(n, *, test_fraction=0.2, seed=0, split=None) -> tuple[np.ndarray, np.ndarray]:
    """Split row numbers ``0 .. n-1`` into training and test rows.

    Parameters
    ----------
    n : int
        Number of rows, >= 1.
    test_fraction : float
        Share of test rows, ``0 <= test_fraction < 1``; ``ceil(test_fraction * n)`` rows are
        drawn (982 rows at 0.2: 197 test). Ignored when ``split`` is given.
    seed : int or numpy.random.Generator
        Seed of ``numpy.random.default_rng``. Ignored when ``split`` is given.
    split : array-like of str, shape (n,), optional
        A fixed split (e.g. ``Dataset.split``), used as is.

    Returns
    -------
    train, test : ndarray of int
        Sorted, disjoint row numbers that together cover ``0 .. n-1``; ``train`` is not empty.

    Raises
    ------
    ValueError
        If ``test_fraction`` is out of range or leaves no training row, or ``split`` is invalid
        or has no 'train' entry.
    """
    n = check_count("n", n, 1)
    if split is not None:
        split = check_split(split, n)
        train, test = np.flatnonzero(split == "train"), np.flatnonzero(split == "test")
        if train.size == 0:
            raise ValueError("split has no 'train' entry; at least one training row is needed")
        return train, test
    is_real = isinstance(test_fraction, numbers.Real) and not isinstance(test_fraction, bool)
    if not is_real or not 0 <= test_fraction < 1:
        raise ValueError(f"test_fraction must be a number with 0 <= test_fraction < 1, got {test_fraction!r}")
    n_test = int(np.ceil(float(test_fraction) * n - 1e-9))  # 0.2 * 120 is 24, not 25
    if n_test >= n:
        raise ValueError(f"test_fraction={test_fraction!r} leaves no training row out of n={n}")
    permutation = np.random.default_rng(seed).permutation(n)
    return np.sort(permutation[n_test:]), np.sort(permutation[:n_test])


def training_rows(dataset, test_fraction: float = 0.2) -> int:
    """Rows a run trains on: the split column's 'train' rows, else ``n - ceil(test_fraction n)``."""
    if dataset.split is not None:
        return int(np.count_nonzero(dataset.split != "test"))
    return len(dataset) - int(np.ceil(test_fraction * len(dataset)))

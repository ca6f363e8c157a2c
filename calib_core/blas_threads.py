"""One BLAS thread while a fit runs.

ArmCal's linear algebra is on small matrices (hundreds of rows, tens of
columns, batched over poses in numpy), where OpenBLAS's worker threads cost
more than they give (the measured figures: README, "Accuracy", speed; the command is
``benchmarks/bench_accuracy.py speed``). The limit applies to the outermost fit only and is
lifted when it ends.
"""
from __future__ import annotations

import threading
from contextlib import contextmanager

from threadpoolctl import threadpool_limits

_state = threading.local()


@contextmanager
def single_blas_thread():
    """Limit BLAS to one thread in this block (nested blocks are free)."""
    if getattr(_state, "depth", 0):
        yield
        return
    _state.depth = 1
    try:
        with threadpool_limits(limits=1, user_api="blas"):
            yield
    finally:
        _state.depth = 0

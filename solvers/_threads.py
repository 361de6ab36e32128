"""Scoped single-threaded BLAS for the small dense linear algebra inside SciPy solvers.

SciPy's L-BFGS-B and SLSQP call BLAS/LAPACK on matrices of a few rows. With OpenBLAS's
default thread pool (one thread per core) every such call wakes the pool, which costs far
more than the arithmetic: on a 2-core machine an L-BFGS-B solve of a 3-variable avoidance
problem took 8.3 ms with the pool and 1.3 ms with one thread (``docs/optimisers.md``). The
limit is applied with ``threadpoolctl`` (an optional dependency) around the SciPy call only,
and restored afterwards; without ``threadpoolctl`` it is a no-op.
"""

from __future__ import annotations

import contextlib
from functools import cache
from typing import Any


@cache
def _controller() -> Any:
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # optional: without it BLAS keeps its own thread count
        return None
    return ThreadpoolController()


def blas_threads(n: int) -> contextlib.AbstractContextManager[Any]:
    """Context manager limiting BLAS to ``n`` threads (``n = 0``: leave BLAS alone)."""
    ctl = _controller() if n > 0 else None
    if ctl is None:
        return contextlib.nullcontext()
    limiter: contextlib.AbstractContextManager[Any] = ctl.limit(limits=n, user_api="blas")
    return limiter

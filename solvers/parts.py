"""Building blocks of the solvers, public for benchmarks and studies that time or reuse them.

* :func:`blas_threads`: BLAS limited to ``n`` threads around a block (``solvers._threads``).
* :func:`local_start`: the local solvers' start rule (the warm start or its Eq. (19) escape).
* :class:`FastFunction`: low-overhead, re-entrant numeric calls of a ``casadi.Function``.
"""

from __future__ import annotations

from ._casadi_cost import FastFunction
from ._start import LocalStart, local_start
from ._threads import blas_threads

__all__ = ["FastFunction", "LocalStart", "blas_threads", "local_start"]

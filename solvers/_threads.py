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
import threading
from functools import cache
from typing import Any, ClassVar


@cache
def _controller() -> Any:
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # optional: without it BLAS keeps its own thread count
        return None
    return ThreadpoolController()


class _Limit:
    """Set the BLAS libraries' thread counts to ``n`` on entry, restore them on exit.

    The libraries are threadpoolctl's controllers (found once); entry and exit are a few
    direct ``get/set_num_threads`` calls (~1 us) instead of ``ThreadpoolController.limit``
    (~20 us per entry and exit), which matters around a millisecond-scale solve.

    A BLAS thread count is process-wide, and solves may run in several threads at once: the
    first solve to enter sets the count, the last to leave restores the count it found (a
    count of solves inside, under a lock), so one thread's exit never lifts the limit under
    another's solve. Solves asking for different counts at the same time get the first one's.
    """

    _lock: ClassVar[threading.Lock] = threading.Lock()
    _inside: ClassVar[int] = 0
    _restore: ClassVar[list[tuple[Any, int]]] = []

    def __init__(self, libs: list[Any], n: int) -> None:
        self.libs = libs
        self.n = n

    def __enter__(self) -> None:
        cls = _Limit
        with cls._lock:
            if cls._inside == 0:
                restore = []
                for lc in self.libs:
                    old = lc.get_num_threads()
                    if old != self.n:
                        lc.set_num_threads(self.n)
                        restore.append((lc, old))
                cls._restore = restore
            cls._inside += 1

    def __exit__(self, *exc: object) -> None:
        cls = _Limit
        with cls._lock:
            cls._inside -= 1
            if cls._inside == 0:
                for lc, old in cls._restore:
                    lc.set_num_threads(old)
                cls._restore = []


@cache
def _blas_libs() -> list[Any]:
    ctl = _controller()
    if ctl is None:
        return []
    return [lc for lc in ctl.lib_controllers if lc.user_api == "blas"]


def blas_threads(n: int) -> contextlib.AbstractContextManager[Any]:
    """Context manager limiting BLAS to ``n`` threads (``n = 0``: leave BLAS alone)."""
    libs = _blas_libs() if n > 0 else []
    if not libs:
        return contextlib.nullcontext()
    return _Limit(libs, n)

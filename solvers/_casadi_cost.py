"""Numeric calls of the compiled cost's CasADi functions, for the solvers.

The cost owns its compiled form: :meth:`toolkit.cost.AvoidanceProblem.compile` returns one
:class:`toolkit.cost.CompiledCost` ``J(x, p)`` per structure (weights and every per-step number
in ``p = problem.parameters()``), with the risk margins and the terms' convex pieces derived
from the same definition. The solvers here (``gradient``, ``mpc``, ``qp``, the C kernel) build
their functions from it and keep them in :meth:`toolkit.cost.CompiledCost.function`; this
module only adds :class:`FastFunction`, the low-overhead way to call them, and
:func:`compiled_of`, the capability check they share.
"""

from __future__ import annotations

import threading
from typing import Any, cast

import numpy as np

from toolkit.optim import CompiledForm, FloatArray, Problem, StructuredProblem, capabilities_of

__all__ = ["FastFunction", "NotCompiled", "compiled_of"]


class NotCompiled(ValueError):
    """The problem does not advertise the ``"compiled"`` capability."""


def compiled_of(problem: Problem) -> tuple[CompiledForm, FloatArray]:
    """``(problem.compile(), problem.parameters())``.

    Raises
    ------
    NotCompiled
        If the problem does not advertise ``"compiled"`` (:data:`toolkit.optim.CAPABILITIES`).
    """
    if "compiled" not in capabilities_of(problem):
        raise NotCompiled(
            f"problem: {type(problem).__name__} does not advertise the 'compiled' capability "
            "(structure_key, compile(), parameters(); e.g. a toolkit.cost.AvoidanceProblem)"
        )
    sp = cast(StructuredProblem, problem)  # the capability says so
    return sp.compile(), sp.parameters()


class FastFunction:
    """Low-overhead numeric calls of a ``casadi.Function`` through its buffer interface.

    ``f(a0, a1, ...)`` copies each argument into a preallocated input buffer, evaluates, and
    returns copies of the outputs' nonzeros as flat arrays (a sparse output gives its
    nonzeros in CasADi's column-major order). About 10x less overhead than ``Function.__call__``
    (a few microseconds instead of tens), which matters at ~100 calls per planner step.

    Re-entrant: every thread gets its own buffers (a ``casadi.FunctionBuffer``, which checks
    out its own work memory of the function, and its own argument and result arrays), made on
    the thread's first call. One instance is cached per structure
    (:meth:`toolkit.cost.CompiledCost.function`) and shared by every solve of the process, so
    solves in several threads never write into each other's arguments or read each other's
    results (``tests/solvers/test_reentrant.py``).
    """

    def __init__(self, fn: Any) -> None:
        self.function = fn
        self._local = threading.local()

    def _buffers(self) -> tuple[list[FloatArray], Any, list[FloatArray]]:
        """This thread's ``(argument arrays, evaluate, result arrays)``, made once."""
        fn = self.function
        buf, ev = fn.buffer()
        args = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        res = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i, a in enumerate(args):
            buf.set_arg(i, memoryview(a))  # type: ignore[arg-type]
        for i, r in enumerate(res):
            buf.set_res(i, memoryview(r))  # type: ignore[arg-type]
        # The buffer object must outlive its evaluate callable: kept with it.
        state = (args, ev, res, buf)
        self._local.state = state
        return args, ev, res

    def __call__(self, *args: Any) -> list[FloatArray]:
        return [r.copy() for r in self.views(*args)]

    def views(self, *args: Any) -> list[FloatArray]:
        """Like calling, but the outputs are this thread's own buffers (no copies): valid
        only until this thread's next call, for callers that consume them at once."""
        try:
            bufs, ev, res, _ = self._local.state
        except AttributeError:
            bufs, ev, res = self._buffers()
        for buf, a in zip(bufs, args, strict=True):
            buf[:] = a.reshape(-1) if isinstance(a, np.ndarray) else np.ravel(a)
        ev()
        return res

"""Guarded objective evaluation shared by the solvers.

The contract (``toolkit.optim.Problem``): a non-finite value marks an infeasible or failed
point and counts as ``+inf``; an exception inside ``Problem.evaluate`` must never reach the
caller of :func:`solvers.minimize`. Solvers call :func:`evaluate_rows` and catch
:class:`ObjectiveError` to return a ``STATUS_FAILED`` result with their best point so far.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from toolkit.optim import STATUS_FAILED, FloatArray, OptimizeResult


class ObjectiveError(Exception):
    """``Problem.evaluate`` raised, or returned something that is not a ``(B,)`` float array."""


def evaluate_rows(
    evaluate: Callable[[FloatArray], FloatArray], X: FloatArray, n: int
) -> FloatArray:
    """Evaluate ``n`` rows and check the shape of the answer.

    Parameters
    ----------
    evaluate : callable
        ``Problem.evaluate``.
    X : ndarray, shape (n, d)
        Points to evaluate (any memory layout; the SA passes a transposed view).
    n : int
        Number of rows of ``X``.

    Returns
    -------
    ndarray, shape (n,)
        Objective values as float64; may contain non-finite values (the caller maps them to
        ``+inf`` where it needs to).

    Raises
    ------
    ObjectiveError
        When ``evaluate`` raises or returns a wrong shape or a non-numeric array.
    """
    try:
        f = np.asarray(evaluate(X), dtype=np.float64)
    except Exception as exc:  # the objective's failure becomes a result, never an exception
        raise ObjectiveError(f"problem.evaluate raised {type(exc).__name__}: {exc}") from exc
    if f.shape != (n,):
        raise ObjectiveError(
            f"problem.evaluate returned an array of shape {f.shape} for {n} rows; expected ({n},)"
        )
    return f


def as_plus_inf(f: FloatArray) -> FloatArray:
    """Map every non-finite value (NaN, +inf, -inf) to ``+inf``; shape preserved."""
    return np.where(np.isfinite(f), f, np.inf)


def failed_result(
    x: FloatArray, fun: float, message: str, *, nit: int, nfev: int, extra: dict | None = None
) -> OptimizeResult:
    """A ``STATUS_FAILED`` result; ``x`` is the fallback point (best so far or clipped ``x0``)."""
    return OptimizeResult(
        x=np.array(x, dtype=np.float64),
        fun=float(fun),
        success=False,
        status=STATUS_FAILED,
        message=message,
        nit=int(nit),
        nfev=int(nfev),
        extra={} if extra is None else extra,
    )

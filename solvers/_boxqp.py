"""Small dense solvers for box-constrained convex QPs (the SQP subproblem of ``mpc``).

Solves ``min_d g.d + 0.5 d.B.d`` subject to ``l <= d <= u`` with ``B`` symmetric positive
definite and ``l <= 0 <= u`` (so ``d = 0`` is feasible). Two methods, tried in this order by
:func:`solve_box_qp`:

1. **Primal-dual active set** (:func:`solve_box_qp_pdas`; Hintermueller, Ito & Kunisch,
   SIAM J. Optim. 13 (2003), a semismooth Newton method on the KKT system): each iteration
   guesses the whole active set at once from ``d - c * lambda`` (``lambda = g + B d``, ``c =
   1 / diag(B)``), solves the free block by one Cholesky solve, and stops when the guess
   repeats, which is then an exact KKT point. Typically 2-5 iterations, however many bounds
   change, but it can cycle on general (non-M-matrix) ``B``.
2. **Primal active set** (:func:`solve_box_qp_primal`; Nocedal & Wright, Algorithm 16.3):
   the working set changes one variable per iteration (fix the first blocking variable, or
   release the one with the most negative multiplier), the objective decreases strictly
   between working sets, so it terminates finitely: the fallback when 1. does not converge.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import lapack

from toolkit.ops import all_true
from toolkit.optim import FloatArray

__all__ = ["solve_box_qp", "solve_box_qp_pdas", "solve_box_qp_primal"]

#: Iterations of the primal-dual active-set method before the primal fallback.
PDAS_MAX_ITER = 30


def solve_box_qp(
    g: FloatArray,
    B: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    *,
    start: FloatArray | None = None,
    fixed_lower: np.ndarray | None = None,
    fixed_upper: np.ndarray | None = None,
) -> tuple[FloatArray, bool, int]:
    """Minimise ``g.d + d.B.d / 2`` over ``[lower, upper]``: primal-dual, else primal active set.

    Parameters
    ----------
    g : ndarray, shape (n,)
        Linear term.
    B : ndarray, shape (n, n)
        Symmetric positive definite Hessian.
    lower, upper : ndarray, shape (n,)
        Bounds of ``d`` with ``lower <= 0 <= upper``.
    start : ndarray, shape (n,), optional
        Initial point of the primal-dual method (clipped into the box; default 0), e.g. the
        previous step of an SQP.
    fixed_lower, fixed_upper : ndarray of bool, shape (n,), optional
        Initial working set of the primal fallback (see :func:`solve_box_qp_primal`);
        default: where ``g > 0`` resp. ``g < 0`` (the gradient pushes the variable against a
        zero-width side).

    Returns
    -------
    d : ndarray, shape (n,)
        Minimiser (feasible even when neither method certifies it).
    optimal : bool
        True when a KKT point was certified.
    iters : int
        Iterations of both methods together.
    """
    d, ok, it = solve_box_qp_pdas(g, B, lower, upper, start=start)
    if ok:
        return d, True, it
    if fixed_lower is None and fixed_upper is None:
        # Variables pushed against a zero-width side by the gradient start fixed there.
        fixed_lower, fixed_upper = g > 0.0, g < 0.0
    d, ok, it2 = solve_box_qp_primal(
        g, B, lower, upper, fixed_lower=fixed_lower, fixed_upper=fixed_upper
    )
    return d, ok, it + it2


def solve_box_qp_pdas(
    g: FloatArray,
    B: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    *,
    start: FloatArray | None = None,
    max_iter: int = PDAS_MAX_ITER,
) -> tuple[FloatArray, bool, int]:
    """Primal-dual active-set method for the box QP (module docstring, method 1).

    ``B`` may be indefinite: a non-positive diagonal entry or a free block whose Cholesky
    factorisation fails ends the method with ``optimal`` False. Iteration: ``t = d - lambda /
    diag(B)``; variables with ``t <= lower`` are fixed at
    ``lower``, with ``t >= upper`` at ``upper``, the rest are free and solve ``B_FF d_F =
    -(g_F + B_FA d_A)`` (LAPACK ``dposv``); ``lambda = g + B d``, zero on the free set. When
    an active set repeats, its point satisfies the KKT conditions exactly: free ``d`` lies
    strictly inside its bounds and the multipliers of fixed variables have the right sign.

    Parameters
    ----------
    g, B, lower, upper
        As in :func:`solve_box_qp`.
    start : ndarray, shape (n,), optional
        Initial point (clipped into the box); default 0.
    max_iter : int
        Iterations before giving up (``optimal`` False).

    Returns
    -------
    d, optimal, iters
        As in :func:`solve_box_qp`; ``d`` is feasible in every case.
    """
    diag = B.diagonal()
    if not all_true(diag > 0.0):  # not positive definite: let the caller convexify
        return np.zeros_like(g) if start is None else np.minimum(
            np.maximum(start, lower), upper
        ), False, 0  # fmt: skip
    c = 1.0 / diag
    if start is None:
        d = np.zeros_like(g)
        t = -c * g  # d - c * lambda with lambda = g + B d = g
    else:
        d = np.minimum(np.maximum(start, lower), upper)
        t = d - c * (g + B @ d)
    prev = b""
    for it in range(1, max_iter + 1):
        at_lo = t <= lower
        at_hi = t >= upper
        key = at_lo.tobytes() + at_hi.tobytes()
        if key == prev:
            return d, True, it - 1
        prev = key
        # Fixed variables at their bound; the free ones are zeroed, then solved for.
        d = np.where(at_lo, lower, upper)
        free = (~(at_lo | at_hi)).nonzero()[0]
        if free.size:
            d[free] = 0.0
            b_f = B.take(free, 0)
            _, x, info = lapack.dposv(b_f.take(free, 1), -(g.take(free) + b_f @ d))
            # Finite x <=> finite x.x, unless x.x overflows: then the exact check decides.
            if info != 0 or not (math.isfinite(float(x @ x)) or all_true(np.isfinite(x))):
                return d, False, it
            d[free] = x
        lam = g + B @ d
        lam[free] = 0.0
        t = d - c * lam
    return np.minimum(np.maximum(d, lower), upper), False, max_iter


def solve_box_qp_primal(
    g: FloatArray,
    B: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    *,
    fixed_lower: np.ndarray | None = None,
    fixed_upper: np.ndarray | None = None,
    max_iter: int | None = None,
    tol: float = 1e-12,
) -> tuple[FloatArray, bool, int]:
    """Primal active-set method for the box QP (module docstring, method 2).

    Parameters
    ----------
    g, B, lower, upper
        As in :func:`solve_box_qp`.
    fixed_lower, fixed_upper : ndarray of bool, shape (n,), optional
        Initial working set (variables with a zero-width side: ``lower == 0`` resp.
        ``upper == 0``). Ignored where the bound is not zero.
    max_iter : int, optional
        Working-set changes allowed (default ``4 n + 10``).
    tol : float
        Multiplier tolerance, in units of ``g``.

    Returns
    -------
    d, optimal, iters
        As in :func:`solve_box_qp`; ``optimal`` is False if ``max_iter`` was reached.
    """

    n = g.shape[0]
    d = np.zeros(n)
    at_lo = np.zeros(n, bool) if fixed_lower is None else fixed_lower & (lower == 0.0)
    at_hi = np.zeros(n, bool) if fixed_upper is None else fixed_upper & (upper == 0.0) & ~at_lo
    # A variable with lower == upper (== 0) can never move: keep it fixed throughout.
    pinned = lower == upper
    at_lo |= pinned
    at_hi &= ~pinned
    cap = 4 * n + 10 if max_iter is None else max_iter
    for it in range(1, cap + 1):
        free = ~(at_lo | at_hi)
        target = d.copy()
        if free.any():
            Bf = B[np.ix_(free, free)]
            rhs = -g[free]
            if (~free).any():
                rhs -= B[np.ix_(free, ~free)] @ d[~free]
            target[free] = np.linalg.solve(Bf, rhs)
        step = target - d
        alpha = 1.0
        block = -1
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(
                step < 0.0, (lower - d) / step, np.where(step > 0.0, (upper - d) / step, np.inf)
            )
        ratio = np.where(free, ratio, np.inf)
        k = int(np.argmin(ratio))
        if ratio[k] < 1.0:
            alpha = max(float(ratio[k]), 0.0)
            block = k
        d = d + alpha * step
        if block >= 0:
            if step[block] < 0.0:
                d[block] = lower[block]
                at_lo[block] = True
            else:
                d[block] = upper[block]
                at_hi[block] = True
            continue
        q = g + B @ d  # gradient of the model; multipliers of the fixed variables
        mult = np.where(at_lo & ~pinned, q, np.where(at_hi, -q, np.inf))
        j = int(np.argmin(mult))
        if mult[j] >= -tol:
            return np.minimum(np.maximum(d, lower), upper), True, it
        at_lo[j] = False
        at_hi[j] = False
    return np.minimum(np.maximum(d, lower), upper), False, cap

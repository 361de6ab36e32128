"""A small dense primal active-set solver for box-constrained convex QPs (the SQP subproblem).

Solves ``min_d g.d + 0.5 d.B.d`` subject to ``l <= d <= u`` with ``B`` symmetric positive
definite and ``l <= 0 <= u`` (so ``d = 0`` is feasible). The classic primal active-set
method (Nocedal & Wright, Algorithm 16.3) specialised to bounds: the working set is a set of
variables fixed at one of their bounds; each iteration solves the equality-constrained
problem on the free variables (one Cholesky solve), takes the longest feasible step toward
it, fixes the first blocking variable, or, at the working-set optimum, releases the fixed
variable with the most negative multiplier. Finite termination (the objective decreases
strictly between working sets); an iteration cap guards against cycling on degenerate data.
"""

from __future__ import annotations

import numpy as np

from toolkit.optim import FloatArray


def solve_box_qp(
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
    """Minimise ``g.d + d.B.d / 2`` over the box ``[lower, upper]`` (containing 0).

    Parameters
    ----------
    g : ndarray, shape (n,)
        Linear term.
    B : ndarray, shape (n, n)
        Symmetric positive definite Hessian.
    lower, upper : ndarray, shape (n,)
        Bounds of ``d`` with ``lower <= 0 <= upper``.
    fixed_lower, fixed_upper : ndarray of bool, shape (n,), optional
        Initial working set (variables with a zero-width side: ``lower == 0`` resp.
        ``upper == 0``). Ignored where the bound is not zero.
    max_iter : int, optional
        Working-set changes allowed (default ``4 n + 10``).
    tol : float
        Multiplier tolerance, in units of ``g``.

    Returns
    -------
    d : ndarray, shape (n,)
        Minimiser (feasible even when the cap is hit).
    optimal : bool
        False if ``max_iter`` was reached.
    iters : int
        Iterations performed.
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

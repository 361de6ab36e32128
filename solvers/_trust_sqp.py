"""A box-constrained trust-region SQP over exact derivatives (the ``mpc`` solver's own method).

Generic over the problem: ``fns`` gives ``fns.fg(x, p) -> [J, grad]``, ``fns.f(x, p) -> [J]``
and ``fns.hess(x, p) -> (J, grad, H)`` (CasADi calls, :class:`solvers.mpc._SqpFunctions`);
each QP is a box QP solved by :mod:`solvers._boxqp`, beside which this module sits. :func:`_sqp`
is the trust-region SQP (Nocedal & Wright, Algorithm 4.1 with the infinity norm, plus
backtracking on rejected steps), :func:`_rti` one real-time iteration, :func:`_convexify` the
positive definite model Hessian of an exact one.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from scipy.linalg import lapack

from toolkit.ops import all_true
from toolkit.optim import STATUS_BUDGET, STATUS_FAILED, STATUS_OK, FloatArray

from ._boxqp import solve_box_qp, solve_box_qp_pdas

#: Trust region of the own SQP: acceptance ratio, initial / largest / smallest radius (as a
#: fraction of each bound's width).
_ETA = 1e-4
_TR_INIT = 0.1
_TR_MAX = 1.0
_TR_MIN = 1e-9
#: Growth of the radius after a boundary step whose decrease the model predicted to within
#: 10 % (2x for agreement between 75 and 90 %).
_TR_GROW_GOOD = 4.0
#: Step halvings tried by one real-time iteration.
_RTI_BACKTRACKS = 20
#: Step halvings (values only) tried after a rejected SQP step, before a new QP.
_SQP_BACKTRACKS = 3
#: ``ndarray.max`` likewise.
_max = np.maximum.reduce
#: Eigenvalue floor of the convexified Hessian, relative to its largest |eigenvalue|.
_EIG_FLOOR = 1e-8


def _convexify(H: FloatArray) -> FloatArray:
    """A positive definite model Hessian from the exact one (symmetric ``(d, d)``).

    ``V max(|Lambda|, floor) V^T``: negative eigenvalues reflected, tiny ones raised to
    ``_EIG_FLOOR`` of the largest magnitude (a Newton step that still descends along negative
    curvature). Done cheaply: ``H`` itself when its Cholesky factorisation succeeds with every
    pivot above the floor (then no eigenvalue needs changing); otherwise only the eigenpairs
    below the floor are computed (LAPACK ``dsyevr`` over a value range, ~3x faster than a full
    eigendecomposition here) and ``H + sum_i (max(|l_i|, floor) - l_i) v_i v_i^T`` is formed.
    """
    scale = max(1.0, float(np.abs(H).max(initial=0.0)))
    floor = _EIG_FLOOR * scale
    c, info = lapack.dpotrf(H, lower=0, clean=0)
    if info == 0 and float(np.min(np.diag(c))) ** 2 > floor:
        return H
    w, V, m, _, info = lapack.dsyevr(H, compute_v=1, range="V", vl=-np.inf, vu=floor)
    if info != 0:  # LAPACK did not converge: the full decomposition
        w_all, V_all = np.linalg.eigh(H)
        w_all = np.maximum(np.abs(w_all), _EIG_FLOOR * max(1.0, float(np.abs(w_all).max())))
        return (V_all * w_all) @ V_all.T
    w, V = w[:m], V[:, :m]
    lift = np.maximum(np.abs(w), floor) - w
    return H + (V * lift) @ V.T if m else H


def _bfgs_update(B: FloatArray, s: FloatArray, y: FloatArray) -> FloatArray:
    """Damped BFGS update of ``B`` (Powell; Nocedal & Wright, Procedure 18.2): stays PD."""
    bs = B @ s
    sbs = float(s @ bs)
    if not sbs > 0.0:
        return B
    sy = float(s @ y)
    if sy < 0.2 * sbs:
        theta = 0.8 * sbs / (sbs - sy)
        y = theta * y + (1.0 - theta) * bs
        sy = float(s @ y)
    if not sy > 0.0:
        return B
    return B - np.outer(bs, bs) / sbs + np.outer(y, y) / sy


def _predicted(g: FloatArray, B: FloatArray, step: FloatArray) -> float:
    """The QP model's decrease ``-(g.step + step.B.step / 2)`` (Python floats: no numpy
    scalar arithmetic; the same IEEE operations in the same order)."""
    return -(float(g @ step) + 0.5 * float(step @ (B @ step)))


def _sqp(
    fns: Any,
    p: FloatArray,
    x0: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    max_iter: int,
    tol: float,
    t_end: float | None,
    hessian: str = "exact",
    ftol: float = 0.0,
) -> tuple[FloatArray | None, float, int, int, str, int]:
    """Box-constrained trust-region SQP; returns ``(x, f, nit, status, message, evals)``.

    Values and gradients come from one CasADi call (``fg``) at every trial point. The model
    Hessian at the warm start is the exact Hessian, convexified (:func:`_convexify`); after an
    accepted step it is the exact Hessian at the new point (``hessian="exact"``, evaluated
    only once the point is known not to be converged) or the damped BFGS update of the
    current model (``"bfgs"``). Each iteration solves the QP over the bounds intersected with
    a scaled trust-region box ``|d_i| <= delta * width_i`` (:func:`solvers._boxqp.solve_box_qp`,
    warm-started from the last rejected step). A step is accepted when the actual decrease is
    at least ``_ETA`` of the predicted one; a rejected step is first halved up to
    ``_SQP_BACKTRACKS`` times along its direction (values only, each against the model's
    decrease at that length), the first acceptable fraction taken and the radius set to its
    length (as after a line search: Nocedal & Yuan's combination of the two). Otherwise the
    radius shrinks on poor agreement and grows at the boundary on good agreement, 2x, or
    ``_TR_GROW_GOOD`` when the model predicted the decrease to within 10 % (Nocedal & Wright,
    Algorithm 4.1, with the infinity norm so that the subproblem stays a box QP). Converged
    when the projected gradient's infinity norm is at most ``tol``, or when a full (not
    trust-region-cut) QP step decreased the cost by at most ``ftol * max(|f_k|, |f_k+1|, 1)``
    (SciPy's ``ftol`` test; with the exact Hessian's fast local convergence the remaining gap
    is then far below ``ftol``).
    ``evals`` counts CasADi evaluations (``fg`` and Hessian calls).
    """
    width = np.where(hi > lo, hi - lo, 1.0)
    neg_width = -width  # (-w) * delta == -(delta * w) exactly: the box's lower side
    delta = _TR_INIT
    x = x0.copy()
    lo_x, hi_x = lo - x, hi - x  # the bounds of a step from x (x changes only on acceptance)
    fv, g = fns.fg(x, p)
    f = float(fv[0])
    n_evals = 1
    it = 0
    B: FloatArray | None = None
    convex = True  # B known positive definite
    fresh = True  # f, g belong to x and are not yet checked
    step: FloatArray | None = None
    while True:
        if fresh:
            if not (math.isfinite(f) and all_true(np.isfinite(g))):
                return (None, f, it, STATUS_FAILED,
                        f"non-finite cost or derivative at iteration {it}", n_evals)  # fmt: skip
            pg = np.minimum(np.maximum(x - g, lo), hi) - x
            if float(_max(np.abs(pg), initial=0.0)) <= tol:
                return x, f, it, STATUS_OK, f"converged in {it} iterations", n_evals
            if B is None:
                B = fns.hess(x, p)[2]
                n_evals += 1
                if not all_true(np.isfinite(B).ravel()):
                    return (None, f, it, STATUS_FAILED,
                            f"non-finite Hessian at iteration {it}", n_evals)  # fmt: skip
                convex = False  # convexified on demand (below); BFGS starts from it
                if hessian == "bfgs":
                    B, convex = _convexify(B), True
            fresh = False
        if it >= max_iter:
            break
        assert B is not None  # set on the first pass, and after every reset
        dl = np.maximum(lo_x, neg_width * delta)
        du = np.minimum(hi_x, width * delta)
        if not convex:
            # The exact Hessian as it is, if the QP's free block is positive definite at the
            # active set the primal-dual method settles on (then the step is a local QP
            # minimiser that descends): negative curvature among the variables held at their
            # bounds needs no convexification. Otherwise convexify (_convexify) and re-solve.
            trial, ok, _ = solve_box_qp_pdas(g, B, dl, du, start=step)
            pred = _predicted(g, B, trial) if ok else 0.0
            if pred > 0.0:
                step = trial
            else:
                B, convex = _convexify(B), True
                step, _, _ = solve_box_qp(g, B, dl, du, start=step)
                pred = _predicted(g, B, step)
        else:
            step, _, _ = solve_box_qp(g, B, dl, du, start=step)
            pred = _predicted(g, B, step)
        if not pred > 0.0:
            return x, f, it, STATUS_OK, f"no predicted decrease at iteration {it}", n_evals
        xn = np.minimum(np.maximum(x + step, lo), hi)
        it += 1
        # The value first (a value-only call is ~50x cheaper than value and gradient at
        # N = 20); the gradient only at an accepted point.
        fn = float(fns.f(xn, p)[0][0])
        n_evals += 1
        rho = (f - fn) / pred if math.isfinite(fn) else -math.inf
        backtracked = False
        s_norm = float(_max(np.abs(step) / width))
        inside = s_norm < 0.99 * delta  # the QP step was not cut by the trust region
        if not rho > _ETA:
            # Rejected: halve the step along the same QP direction, on values only, before
            # paying for another Hessian and QP (cold starts: 37 -> 21 iterations).
            gs, sbs = float(g @ step), float(step @ (B @ step))
            a = 1.0
            for _ in range(_SQP_BACKTRACKS):
                a *= 0.5
                xa = np.minimum(np.maximum(x + a * step, lo), hi)
                fa = float(fns.f(xa, p)[0][0])
                n_evals += 1
                pa = -(a * gs + 0.5 * a * a * sbs)
                if pa > 0.0 and math.isfinite(fa) and (f - fa) / pa > _ETA:
                    xn, fn, step = xa, fa, a * step
                    rho, s_norm, inside = (f - fa) / pa, a * s_norm, False
                    backtracked = True
                    break
        if rho > _ETA:
            gn = fns.fg(xn, p)[1]
            n_evals += 1
        if backtracked:
            # The radius is the accepted step's length, as after a line search (Nocedal &
            # Yuan 1998): the model held that far. A quarter of it (the rule for a poor
            # full step) shrank the radius 8-16x per backtrack, and regrowing it at 2x per
            # iteration was most of a cold solve. With the 4x growth: the benchmark's cold
            # step 36 -> 20 iterations, 105 sequence problems 1070 -> 960, no cost higher.
            delta = s_norm
        elif rho < 0.25:
            delta = 0.25 * s_norm
        elif rho > 0.75 and not inside:
            delta = min((_TR_GROW_GOOD if rho > 0.9 else 2.0) * delta, _TR_MAX)
        if rho > _ETA:
            small = inside and f - fn <= ftol * max(abs(f), abs(fn), 1.0)
            if hessian == "exact":
                B = None
            elif all_true(np.isfinite(gn)):
                B = _bfgs_update(B, xn - x, gn - g)
            x, f, g = xn, fn, gn
            lo_x, hi_x = lo - x, hi - x
            fresh = True
            step = None
            if small and all_true(np.isfinite(g)):
                return x, f, it, STATUS_OK, (
                    f"converged in {it} iterations (full step decreased the cost by <= ftol)"
                ), n_evals  # fmt: skip
        elif delta < _TR_MIN:
            return x, f, it, STATUS_OK, (
                f"trust region collapsed at iteration {it} (kink or tolerance too tight)"
            ), n_evals  # fmt: skip
        if t_end is not None and time.perf_counter() > t_end:
            return x, f, it, STATUS_BUDGET, f"max_time_s reached after {it} iterations", n_evals
    return x, f, it, STATUS_BUDGET, f"iteration limit ({max_iter}) reached", n_evals


def _rti(
    fns: Any, p: FloatArray, x0: FloatArray, lo: FloatArray, hi: FloatArray
) -> tuple[FloatArray | None, float, int, int, str, int]:
    """One real-time iteration: one Hessian, one QP over the bounds, Armijo backtracking."""
    fv, g = fns.fg(x0, p)
    f = float(fv[0])
    if not (math.isfinite(f) and np.isfinite(g).all()):
        return None, f, 1, STATUS_FAILED, "non-finite cost or derivative at the warm start", 1
    H = fns.hess(x0, p)[2]
    if not np.isfinite(H).all():
        return None, f, 1, STATUS_FAILED, "non-finite Hessian at the warm start", 2
    B = _convexify(H)
    step, _, _ = solve_box_qp(g, B, lo - x0, hi - x0)
    slope = float(g @ step)
    n_evals = 2
    a = 1.0
    for _ in range(_RTI_BACKTRACKS):
        if not slope < 0.0:
            break
        xn = np.minimum(np.maximum(x0 + a * step, lo), hi)
        fn = float(fns.f(xn, p)[0][0])
        n_evals += 1
        if fn <= f + 1e-4 * a * slope:
            return xn, fn, 1, STATUS_OK, f"real-time iteration: one SQP step (a={a:g})", n_evals
        a *= 0.5
    return x0.copy(), f, 1, STATUS_OK, "real-time iteration: no decrease along the step", n_evals

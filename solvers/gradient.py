"""Local gradient descent with exact derivatives, registered as ``"gradient"``.

``scipy.optimize.minimize`` with L-BFGS-B (default) or SLSQP on the bounded problem, fed the
*exact* gradient of the cost (CasADi automatic differentiation of the same term code as
``Problem.evaluate``), optionally from several starts.

* **Derivatives.** The solver requires the ``"gradient"`` capability.
  ``derivatives="parametric"`` uses the problem's compiled cost (capability ``"compiled"``:
  :meth:`toolkit.cost.AvoidanceProblem.compile`, built once per structure with every per-step
  number and weight as a parameter), so a planner step costs no graph construction;
  ``"problem"`` calls the problem's own ``value_and_grad(x)`` or its ``evaluate`` and the batch
  ``gradient(X)``; ``"auto"`` (default) picks ``"parametric"`` for a compiled problem and
  ``"problem"`` otherwise. They are the same derivative (tested).
* **Non-smooth terms.** Eq. (20) is built of ``|.|`` and hinges. With ``smooth=True``
  (default) the solver descends the cost's *smooth variant* (``CostConfig.smooth``: smooth
  abs, softplus hinge) and then evaluates the **true** cost at ``x0`` and at every local
  solution in one ``evaluate`` call; the best true value is returned in ``fun`` (so the result
  is never worse than the warm start). ``extra["fun_smooth"]`` has the smooth value.
* **Multi-start.** ``n_starts`` extra starts are drawn uniformly in the bounds with the given
  ``rng``; ``x0`` is always the first start. With ``n_starts = 0`` (default) the result does
  not depend on ``rng``.
* **Non-finite values.** A non-finite value or gradient is shown to SciPy as the finite
  penalty :data:`NONFINITE_PENALTY` with a zero gradient, so its line search backs off; only
  points with a finite value are ever returned.

Budget semantics: ``max_evals`` counts objective evaluations, i.e. ``value_and_grad`` calls
plus the rows of the final true-cost ``evaluate`` call, and is honoured exactly (the wrapped
objective stops SciPy once the cap is reached; the rows of the final call are reserved up front).
It is split evenly over the starts that fit. ``max_iters`` caps the total number of SciPy
iterations over all starts (``nit``). ``max_time_s`` is checked after every objective call;
once it has passed, the run stops (``STATUS_BUDGET``, best point kept), even if SciPy would
have declared convergence at that call.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal, cast

import numpy as np

from toolkit.optim import (
    STATUS_BUDGET,
    STATUS_OK,
    Budget,
    FloatArray,
    OptimizeResult,
    Problem,
    SmoothProblem,
    capabilities_of,
)

from ._interior import interior_bounds
from ._objective import ObjectiveError, as_plus_inf, evaluate_rows, failed_result
from ._options import MAX_ITERATIONS, MAX_THREADS, check_bool, check_choice, check_int, check_real
from ._start import local_start
from ._threads import blas_threads
from .registry import register

#: Finite stand-in for a non-finite objective value, as seen by SciPy only.
NONFINITE_PENALTY = 1e30

ValueGrad = Callable[[FloatArray], tuple[float, FloatArray]]


@dataclass(frozen=True, kw_only=True)
class GradientOptions:
    """Options of the ``"gradient"`` solver.

    Attributes
    ----------
    method : {"L-BFGS-B", "SLSQP"}
        SciPy method. Default ``"L-BFGS-B"``.
    n_starts : int
        Random starts in addition to ``x0`` (>= 0). Default 0.
    smooth : bool
        Descend the cost's smooth variant (``CostConfig.smooth``) and report the true cost.
        Default True.
    derivatives : {"auto", "parametric", "problem"}
        Where the exact gradient comes from (module docstring). Default ``"auto"``.
    maxiter : int
        SciPy iterations per start when the budget sets no ``max_iters`` (>= 1). Default 100.
    gtol : float
        Projected-gradient tolerance (L-BFGS-B ``pgtol``), > 0. Default 1e-6.
    ftol : float
        Relative reduction tolerance (L-BFGS-B ``ftol``, SLSQP ``ftol``), > 0. Default 1e-9.
    blas_threads : int
        BLAS threads during the SciPy call (``solvers._threads``; 0 leaves BLAS alone).
        Default 1: SciPy's small dense algebra is several times slower with a thread pool.
    """

    method: Literal["L-BFGS-B", "SLSQP"] = "L-BFGS-B"
    n_starts: int = 0
    smooth: bool = True
    derivatives: Literal["auto", "parametric", "problem"] = "auto"
    maxiter: int = 100
    gtol: float = 1e-6
    ftol: float = 1e-9
    blas_threads: int = 1

    def __post_init__(self) -> None:
        check_choice(self, "method", ("L-BFGS-B", "SLSQP"))
        check_int(self, "n_starts", low=0, high=10_000)
        check_bool(self, "smooth")
        check_choice(self, "derivatives", ("auto", "parametric", "problem"))
        check_int(self, "maxiter", low=1, high=MAX_ITERATIONS)
        check_real(self, "gtol", low=0.0, low_open=True)
        check_real(self, "ftol", low=0.0, low_open=True)
        check_int(self, "blas_threads", low=0, high=MAX_THREADS)


class _Stop(Exception):
    """Internal: the evaluation cap or the wall-time limit was reached inside SciPy."""


class _Counted:
    """``x -> (f, g)`` for SciPy: counts, caps, guards non-finite values, keeps the best."""

    def __init__(self, vg: ValueGrad, lo: FloatArray, hi: FloatArray, t_end: float | None):
        self.vg = vg
        self.lo = lo
        self.hi = hi
        self.t_end = t_end
        self.nfev = 0
        self.cap: int | None = None
        self.n_nonfinite = 0
        self.timed_out = False
        self.capped = False
        self.reset()

    def reset(self) -> None:
        self.best_f = math.inf
        self.best_x: FloatArray | None = None

    def __call__(self, z: FloatArray) -> tuple[float, FloatArray]:
        if self.cap is not None and self.nfev >= self.cap:
            self.capped = True
            raise _Stop("max_evals")
        if self.timed_out:
            raise _Stop("max_time_s")
        x = np.minimum(np.maximum(np.asarray(z, dtype=float), self.lo), self.hi)
        self.nfev += 1
        try:
            f, g = self.vg(x)
        except ObjectiveError:
            raise
        except Exception as exc:  # the objective's failure becomes a result, never an exception
            raise ObjectiveError(
                f"the objective or its gradient raised {type(exc).__name__}: {exc}"
            ) from exc
        f = float(f)
        g = np.asarray(g, dtype=float).reshape(-1)
        # The wall-time limit is checked after every evaluation (the point is kept): a run
        # that has used up its time stops at its next call, converged or not.
        if self.t_end is not None and time.perf_counter() > self.t_end:
            self.timed_out = True
        if not (math.isfinite(f) and g.shape == x.shape and np.isfinite(g).all()):
            self.n_nonfinite += 1
            return NONFINITE_PENALTY, np.zeros_like(x)
        if f < self.best_f:
            self.best_f = f
            self.best_x = x
        return f, g


def _derivatives(problem: Problem, o: GradientOptions) -> tuple[ValueGrad, bool, str] | str:
    """``(value_and_grad, value_differs_from_evaluate, source)`` or an error message.

    Sources, in the order ``"auto"`` tries them: the parametric graph of an avoidance problem;
    the problem's ``value_and_grad(x)``; its ``evaluate`` with a batch ``gradient(X)`` (the
    ``"gradient"`` capability of ``toolkit.optim`` problems). When the value does not come
    from ``problem.evaluate`` itself, the final points are re-evaluated with it, so that
    ``fun == problem.evaluate(x)`` exactly.
    """
    from . import _casadi_cost as cc

    compiled = "compiled" in capabilities_of(problem)
    want = o.derivatives
    if want == "auto":
        want = "parametric" if compiled else "problem"
    if want == "parametric":
        if not compiled:
            return (
                "derivatives='parametric' needs a problem with the 'compiled' capability "
                "(an avoidance problem)"
            )
        cost, p = cc.compiled_of(problem)
        smooth = o.smooth and not cost.smooth
        fn = cost.function(
            ("gradient-vg", smooth), lambda: cc.FastFunction(cost.value_grad_function(smooth))
        )

        def vg(x: FloatArray) -> tuple[float, FloatArray]:
            J, g = fn(x, p)
            return float(J[0]), g

        return vg, True, "parametric"
    target: Any = problem
    if o.smooth and "smooth" in capabilities_of(problem):
        target = cast(SmoothProblem, problem).smooth_variant(True)
    if hasattr(target, "value_and_grad"):
        return target.value_and_grad, True, "value_and_grad"
    if hasattr(target, "gradient"):
        evaluate, gradient = target.evaluate, target.gradient

        def vg_batch(x: FloatArray) -> tuple[float, FloatArray]:
            X = x[None, :]
            return float(evaluate_rows(evaluate, X, 1)[0]), np.asarray(gradient(X))[0]

        return vg_batch, target is not problem, "gradient"
    return "problem has neither value_and_grad(x) nor gradient(X) (exact derivatives needed)"


#: ``auvoa tune``'s space for the gradient solver: multi-start count and iteration cap.
SEARCH_SPACE: tuple[dict[str, Any], ...] = (
    {"name": "solver.n_starts", "type": "int", "low": 0, "high": 8},
    {"name": "solver.maxiter", "type": "int", "low": 20, "high": 300, "log": True},
)
#: How pages and figures show the solver.
DISPLAY: dict[str, str] = {"label": "gradient", "color": "C2"}


@register(
    "gradient",
    options=GradientOptions,
    stochastic=False,
    requires=("gradient",),
    summary="scipy L-BFGS-B / SLSQP with exact (CasADi) derivatives, optional multi-start",
)
def solve_gradient(
    problem: Problem,
    x0: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    budget: Budget,
    rng: np.random.Generator,
    options: GradientOptions,
) -> OptimizeResult:
    """Minimise ``problem`` by bounded quasi-Newton descent with exact gradients.

    Parameters
    ----------
    problem : Problem
        Bounded problem with ``value_and_grad(x) -> (float, (d,))`` (or an avoidance problem).
    x0 : ndarray, shape (d,)
        First start, clipped into the bounds.
    lower, upper : ndarray, shape (d,)
        Validated bounds.
    budget : Budget
        ``max_evals`` (objective evaluations), ``max_iters`` (SciPy iterations, all starts),
        ``max_time_s``.
    rng : numpy.random.Generator
        Draws the extra starts (unused when ``n_starts = 0``).
    options : GradientOptions

    Returns
    -------
    OptimizeResult
        ``nit`` = SciPy iterations summed over starts. ``extra``: ``derivatives``,
        ``starts_run``, ``fun_smooth``, ``local_messages``, ``n_nonfinite``, ``best_start``.
    """
    from scipy.optimize import Bounds, minimize

    got = _derivatives(problem, options)
    if isinstance(got, str):
        return failed_result(x0, math.inf, f"gradient: {got}", nit=0, nfev=0)
    vg, differs, source = got
    # Iterates stay a hair inside the bounds (solvers._interior: the speed clip's kink).
    lower, upper = interior_bounds(lower, upper)
    cap = budget.max_evals
    # The first start: x0 or its Eq. (19) escape (solvers._start), if one gradient evaluation
    # and the two rows of the final true-cost call still fit.
    begin = local_start(problem, x0, max_rows=None if cap is None else cap - 3)
    x0 = begin.x
    d = x0.shape[0]
    starts = [np.minimum(np.maximum(x0, lower), upper)]
    if options.n_starts:
        starts += list(lower + rng.random((options.n_starts, d)) * (upper - lower))

    # Reserve the rows of the final true-cost call (x0 and one per start), drop starts that
    # do not fit the evaluation budget.
    n_run = len(starts)
    if cap is not None:
        cap -= begin.rows
        while n_run > 0 and cap - ((n_run + 1) if differs else 0) < n_run:
            n_run -= 1
    t_end = None if budget.max_time_s is None else time.perf_counter() + budget.max_time_s
    obj = _Counted(vg, lower, upper, t_end)
    obj.nfev = begin.rows  # every count below includes the rows that chose the start
    extra: dict[str, Any] = {
        "derivatives": source, "starts_run": n_run, "n_nonfinite": 0, "start": begin.name,
    }  # fmt: skip
    if n_run == 0:  # not even one gradient evaluation fits: report x0 (one row if allowed)
        return _only_x0(problem, x0, cap, extra)

    reserve = (n_run + 1) if differs else 0
    it_left = budget.max_iters
    ev_left = None if cap is None else cap - reserve
    runs: list[_Run] = []
    nit = 0
    stopped: str | None = None
    bounds = Bounds(lower, upper)
    for i in range(n_run):
        left = n_run - i
        iters = options.maxiter if it_left is None else it_left // left
        if iters == 0:
            break
        share = None if ev_left is None else ev_left // left
        obj.cap = None if share is None else obj.nfev + share
        n_before = obj.nfev
        obj.reset()
        run_nit, converged = iters, False
        try:
            with (
                warnings.catch_warnings(),
                np.errstate(all="ignore"),
                blas_threads(options.blas_threads),
            ):
                warnings.simplefilter("ignore")
                res = minimize(
                    obj, starts[i], jac=True, method=options.method, bounds=bounds,
                    options=_scipy_options(options, iters),
                )  # fmt: skip
            run_nit, converged, message = int(res.nit), bool(res.success), str(res.message)
            if run_nit >= iters and not converged:
                stopped = stopped or "max_iters"
        except _Stop as stop:
            message = f"stopped by the budget ({stop})"
            stopped = stopped or str(stop)
        except ObjectiveError as exc:
            x_fb, f_fb = _best(runs, obj, x0)
            extra["n_nonfinite"] = obj.n_nonfinite
            return failed_result(x_fb, f_fb, str(exc), nit=nit, nfev=obj.nfev, extra=extra)
        nit += run_nit
        if it_left is not None:
            it_left -= min(run_nit, it_left)
        if ev_left is not None:  # evaluations a start did not use go to the next ones
            ev_left -= obj.nfev - n_before
        runs.append(_Run(obj.best_x, obj.best_f, converged, message))
        if obj.timed_out:
            break

    extra.update(
        n_nonfinite=obj.n_nonfinite,
        local_messages=[r.message for r in runs],
        starts_run=len(runs),
    )
    found = [r for r in runs if r.x is not None]
    xs = [r.x for r in found if r.x is not None]
    if not found:
        return failed_result(
            x0, math.inf, f"gradient: no finite objective value in {obj.nfev} evaluations",
            nit=nit, nfev=obj.nfev, extra=extra,
        )  # fmt: skip
    nfev = obj.nfev
    if differs:
        # One call: the true (non-smooth) cost at x0 and at every local solution.
        cand = np.vstack([x0, *xs])
        try:
            ftrue = as_plus_inf(evaluate_rows(problem.evaluate, cand, cand.shape[0]))
        except ObjectiveError as exc:
            return failed_result(x0, math.inf, str(exc), nit=nit, nfev=nfev, extra=extra)
        nfev += cand.shape[0]
        k = int(np.argmin(ftrue))
        x_best, f_best = cand[k], float(ftrue[k])
        chosen = found[k - 1] if k > 0 else None
    else:
        chosen = min(found, key=lambda r: r.f)
        x_best, f_best = chosen.x, chosen.f
    extra["fun_smooth"] = None if chosen is None else chosen.f
    extra["best_start"] = (
        -1 if chosen is None else next(i for i, r in enumerate(runs) if r is chosen)
    )
    if not math.isfinite(f_best):
        return failed_result(
            x0, math.inf, "gradient: no finite value of the true cost at the local solutions",
            nit=nit, nfev=nfev, extra=extra,
        )  # fmt: skip
    if chosen is None:  # x0 beat every smooth local solution on the true cost
        conv = all(r.converged for r in found)
        why = "x0 is better on the true cost than every local solution of the smooth variant"
    else:
        conv, why = chosen.converged, chosen.message
    if obj.timed_out:
        stopped, conv = "max_time_s", False
    if stopped is not None and not conv:
        status, message = STATUS_BUDGET, f"budget ({stopped}) reached; {why}"
    else:
        status, message = STATUS_OK, f"{options.method}: {why}"
    assert x_best is not None
    return OptimizeResult(
        x=np.array(x_best, dtype=np.float64),
        fun=f_best,
        success=True,
        status=status,
        message=message,
        nit=nit,
        nfev=nfev,
        extra=extra,
    )


@dataclass
class _Run:
    """One local run: best point (None if nothing finite), its value, SciPy's verdict."""

    x: FloatArray | None
    f: float
    converged: bool
    message: str


def _scipy_options(o: GradientOptions, iters: int) -> dict[str, Any]:
    if o.method == "L-BFGS-B":
        return {"maxiter": iters, "gtol": o.gtol, "ftol": o.ftol, "maxfun": 1_000_000}
    return {"maxiter": iters, "ftol": o.ftol}


def _best(runs: list[_Run], obj: _Counted, x0: FloatArray) -> tuple[FloatArray, float]:
    """Best finite point seen so far (previous runs and the current one), else ``x0``."""
    cands = [(r.x, r.f) for r in runs if r.x is not None]
    if obj.best_x is not None:
        cands.append((obj.best_x, obj.best_f))
    if not cands:
        return x0, math.inf
    return min(cands, key=lambda c: c[1])


def _only_x0(
    problem: Problem, x0: FloatArray, cap: int | None, extra: dict[str, Any]
) -> OptimizeResult:
    """The budget does not fit one gradient step: evaluate ``x0`` if one row is allowed."""
    if cap is None or cap < 1:
        return OptimizeResult(
            x=x0.copy(), fun=math.inf, success=False, status=STATUS_BUDGET,
            message="max_evals too small to evaluate anything", nit=0, nfev=0, extra=extra,
        )  # fmt: skip
    try:
        f = float(as_plus_inf(evaluate_rows(problem.evaluate, x0[None, :], 1))[0])
    except ObjectiveError as exc:
        return failed_result(x0, math.inf, str(exc), nit=0, nfev=1, extra=extra)
    return OptimizeResult(
        x=x0.copy(), fun=f, success=math.isfinite(f), status=STATUS_BUDGET,
        message=f"max_evals={cap} leaves no evaluation for a gradient step; x0 evaluated",
        nit=0, nfev=1, extra=extra,
    )  # fmt: skip

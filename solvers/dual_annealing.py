"""``scipy.optimize.dual_annealing`` behind the common interface, registered as ``"dual-annealing"``.

This is the peer baseline for the paper's SA: generalised simulated annealing (Tsallis visiting
distribution) with an L-BFGS-B local search, as implemented by SciPy. It evaluates one point per
call, so it cannot use the batch evaluation the cost offers; that is the point of comparison.

How the common contract is kept on top of SciPy:

* **Budget exactly honoured.** ``maxfun = budget.max_evals`` is passed to SciPy, which checks
  it only between steps and overshoots inside a local search. The wrapped objective therefore
  counts the rows it really evaluates and, once the cap is reached, stops evaluating: it returns
  the best value found so far (a flat plateau, which ends the running L-BFGS-B search at once)
  until SciPy notices ``maxfun`` itself. So ``nfev <= max_evals`` exactly and ``nit`` is still
  SciPy's own count. ``extra["scipy_nfev"]`` reports SciPy's count, including plateau calls.
* **Wall time.** ``max_time_s`` is checked at every objective call; when exceeded, the run is
  interrupted and the best point so far returned (``nit`` is then unknown and reported as 0,
  with ``extra["nit_known"] = False``).
* **Non-finite values.** SciPy restarts from random points when the initial value is not
  finite and L-BFGS-B's finite differences cannot use ``inf``, so a non-finite objective value
  is passed to SciPy as the finite penalty :data:`NONFINITE_PENALTY`. The result only ever
  reports points whose true value was finite.
* **Seeding.** An integer seed is drawn from ``rng`` and handed to SciPy as a fresh
  ``numpy.random.Generator``, so the same ``rng`` state gives the same run.
* **Fixed coordinates.** SciPy requires ``lower < upper``; coordinates with
  ``lower == upper`` are held at that value and SciPy searches the others.
* ``budget.max_iters`` maps to SciPy's ``maxiter`` (global annealing iterations, default
  1000); SciPy's own ``maxfun`` default (1e7) applies when ``max_evals`` is ``None``.
"""

from __future__ import annotations

import inspect
import math
import time
import warnings
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np

from toolkit.optim import (
    STATUS_BUDGET,
    STATUS_OK,
    Budget,
    FloatArray,
    OptimizeResult,
    Problem,
)

from ._objective import ObjectiveError, evaluate_rows, failed_result
from ._options import check_bool, check_real
from .registry import register

#: Finite stand-in for a non-finite objective value, as seen by SciPy only.
NONFINITE_PENALTY = 1e30
#: Plateau calls tolerated after the evaluation cap before the run is interrupted.
_PLATEAU_CALL_LIMIT = 10_000
_DEFAULT_MAXITER = 1000


@dataclass(frozen=True, kw_only=True)
class DualAnnealingOptions:
    """Options passed to ``scipy.optimize.dual_annealing`` (SciPy's defaults and ranges).

    Attributes
    ----------
    initial_temp : float
        Initial temperature, in (0.01, 5e4]. Default 5230.
    restart_temp_ratio : float
        Re-annealing starts when the temperature falls to ``initial_temp *
        restart_temp_ratio``; in (0, 1). Default 2e-5.
    visit : float
        Visiting-distribution parameter q_v, in (1, 3]. Default 2.62.
    accept : float
        Acceptance-distribution parameter q_a, in [-1e4, -5]. Default -5.
    no_local_search : bool
        True gives classical generalised simulated annealing without L-BFGS-B. Default False.
    """

    initial_temp: float = 5230.0
    restart_temp_ratio: float = 2e-5
    visit: float = 2.62
    accept: float = -5.0
    no_local_search: bool = False

    def __post_init__(self) -> None:
        check_real(self, "initial_temp", low=0.01, high=5e4, low_open=True)
        check_real(self, "restart_temp_ratio", low=0.0, high=1.0, low_open=True, high_open=True)
        check_real(self, "visit", low=1.0, high=3.0, low_open=True)
        check_real(self, "accept", low=-1e4, high=-5.0)
        check_bool(self, "no_local_search")


class _Stop(Exception):
    """Internal: interrupts SciPy (time limit, runaway plateau calls)."""


class _CountedObjective:
    """Scalar objective for SciPy over the free coordinates; counts, caps and keeps the best."""

    def __init__(
        self,
        problem: Problem,
        x0: FloatArray,
        lower: FloatArray,
        upper: FloatArray,
        free: np.ndarray,
        cap: int | None,
        t_end: float | None,
    ) -> None:
        self.evaluate = problem.evaluate
        self.base = x0.copy()
        self.lo = lower[free]
        self.hi = upper[free]
        self.free = free
        self.cap = cap
        self.t_end = t_end
        self.nfev = 0
        self.plateau_calls = 0
        self.timed_out = False
        self.best_f = math.inf
        self.best_x = x0.copy()

    def __call__(self, z: FloatArray) -> float:
        if self.cap is not None and self.nfev >= self.cap:
            self.plateau_calls += 1
            if self.plateau_calls > _PLATEAU_CALL_LIMIT:
                raise _Stop("SciPy kept calling after the evaluation cap")
            return self.best_f if math.isfinite(self.best_f) else NONFINITE_PENALTY
        if self.t_end is not None and time.perf_counter() > self.t_end:
            self.timed_out = True
            raise _Stop("max_time_s reached")
        x = self.base.copy()
        x[self.free] = np.minimum(np.maximum(z, self.lo), self.hi)
        self.nfev += 1
        f = float(evaluate_rows(self.evaluate, x[None, :], 1)[0])
        if not math.isfinite(f):
            return NONFINITE_PENALTY
        if f < self.best_f:
            self.best_f = f
            self.best_x = x
        return f


@cache
def _rng_keyword() -> str:
    from scipy.optimize import dual_annealing

    return "rng" if "rng" in inspect.signature(dual_annealing).parameters else "seed"


#: ``auvoa tune``'s space for dual annealing: scipy's temperature schedule and its visiting
#: and acceptance distributions (scipy's bounds: visit in (1, 3], accept in (-1e4, -5]).
SEARCH_SPACE: tuple[dict[str, Any], ...] = (
    {"name": "solver.initial_temp", "low": 100.0, "high": 5e4, "log": True},
    {"name": "solver.restart_temp_ratio", "low": 1e-6, "high": 1e-3, "log": True},
    {"name": "solver.visit", "low": 1.5, "high": 2.9},
    {"name": "solver.accept", "low": -1000.0, "high": -5.0},
)
#: How pages and figures show the solver.
DISPLAY: dict[str, str] = {"label": "dual annealing", "color": "C1"}


@register(
    "dual-annealing",
    options=DualAnnealingOptions,
    stochastic=True,
    summary="scipy.optimize.dual_annealing (generalised SA + L-BFGS-B), the peer baseline",
)
def solve_dual_annealing(
    problem: Problem,
    x0: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    budget: Budget,
    rng: np.random.Generator,
    options: DualAnnealingOptions,
) -> OptimizeResult:
    """Minimise ``problem`` with ``scipy.optimize.dual_annealing`` under the common contract.

    Parameters
    ----------
    problem : Problem
        Bounded problem; evaluated one row per call.
    x0 : ndarray, shape (d,)
        Start point (clipped into the bounds), passed to SciPy as ``x0``.
    lower, upper : ndarray, shape (d,)
        Validated bounds.
    budget : Budget
        ``max_evals`` -> ``maxfun`` (hard cap), ``max_iters`` -> ``maxiter``, ``max_time_s``.
    rng : numpy.random.Generator
        Source of SciPy's seed.
    options : DualAnnealingOptions
        SciPy options.

    Returns
    -------
    OptimizeResult
        ``nit`` = SciPy's global iterations; ``extra`` has ``scipy_message``, ``scipy_nfev``,
        ``scipy_nit``, ``nit_known``.
    """
    from scipy.optimize import dual_annealing

    seed = int(rng.integers(0, 2**32))
    free = upper > lower
    cap = budget.max_evals
    t_end = None if budget.max_time_s is None else time.perf_counter() + budget.max_time_s
    obj = _CountedObjective(problem, x0, lower, upper, free, cap, t_end)
    extra: dict[str, Any] = {
        "scipy_message": "",
        "scipy_nfev": 0,
        "scipy_nit": 0,
        "nit_known": True,
    }

    if not free.any():  # nothing to search: the only feasible point is x0
        try:
            obj(x0[free])
        except ObjectiveError as exc:
            return failed_result(x0, math.inf, str(exc), nit=0, nfev=obj.nfev, extra=extra)
        return _finish(obj, x0, 0, STATUS_OK, "all coordinates fixed by the bounds", extra)

    maxiter = _DEFAULT_MAXITER if budget.max_iters is None else budget.max_iters
    kwargs: dict[str, Any] = {
        "maxiter": maxiter,
        "maxfun": 1e7 if cap is None else cap,
        "initial_temp": options.initial_temp,
        "restart_temp_ratio": options.restart_temp_ratio,
        "visit": options.visit,
        "accept": options.accept,
        "no_local_search": options.no_local_search,
        "x0": x0[free],
        _rng_keyword(): np.random.default_rng(seed),
    }
    bounds = list(zip(lower[free].tolist(), upper[free].tolist()))
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            # The penalty plateau and L-BFGS-B's finite differences on it warn; they are expected.
            warnings.simplefilter("ignore")
            res = dual_annealing(obj, bounds, **kwargs)
    except ObjectiveError as exc:
        x_fb = obj.best_x if math.isfinite(obj.best_f) else x0
        return failed_result(x_fb, obj.best_f, str(exc), nit=0, nfev=obj.nfev, extra=extra)
    except _Stop as stop:
        extra["nit_known"] = False
        extra["scipy_message"] = str(stop)
        return _finish(obj, x0, 0, STATUS_BUDGET, f"interrupted: {stop}", extra)
    except Exception as exc:  # SciPy's own failure must not reach the planner either
        x_fb = obj.best_x if math.isfinite(obj.best_f) else x0
        msg = f"scipy dual_annealing raised {type(exc).__name__}: {exc}"
        return failed_result(x_fb, obj.best_f, msg, nit=0, nfev=obj.nfev, extra=extra)

    message = "; ".join(res.message) if isinstance(res.message, list) else str(res.message)
    extra.update(scipy_message=message, scipy_nfev=int(res.nfev), scipy_nit=int(res.nit))
    hit_cap = cap is not None and obj.nfev >= cap
    hit_iters = budget.max_iters is not None and "iteration" in message.lower()
    status = STATUS_BUDGET if hit_cap or hit_iters or "function call" in message else STATUS_OK
    return _finish(obj, x0, int(res.nit), status, message, extra)


def _finish(
    obj: _CountedObjective,
    x0: FloatArray,
    nit: int,
    status: int,
    message: str,
    extra: dict[str, Any],
) -> OptimizeResult:
    if not math.isfinite(obj.best_f):
        return failed_result(
            x0,
            math.inf,
            f"no finite objective value in {obj.nfev} evaluations ({message})",
            nit=nit,
            nfev=obj.nfev,
            extra=extra,
        )
    return OptimizeResult(
        x=obj.best_x.copy(),
        fun=obj.best_f,
        success=True,
        status=status,
        message=message,
        nit=nit,
        nfev=obj.nfev,
        extra=extra,
    )

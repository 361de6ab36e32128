"""Simulated annealing, the paper's Algorithm 2 (Section 3.3), registered as ``"sa"``.

Algorithm 2 of the paper, step by step, and how it is implemented here:

1. Set ``T0``, ``Tf``, ``T = T0``; take an initial solution ``X0`` and compute ``J(X0)``.
   The paper draws ``X0`` at random; here the default is the caller's ``x0`` (``start="x0"``),
   because the planner warm-starts from the previous step's solution. ``start="random"``
   gives the paper's choice. ``J(X0)`` is the first row of the first evaluation batch.
2. Cool: ``T <- lambda * T`` (``cooling = lambda`` in (0, 1)). Level ``k = 1..K`` runs at
   ``T_k = T0 * lambda**k``; ``K`` is the first ``k`` with ``T_k <= Tf`` (step 6).
3. Perturb the current solution within a neighbourhood: proposals are
   ``X + delta``, ``delta`` uniform (default) or Gaussian with standard deviation
   ``scale * (upper - lower) * (T_k / T0) ** scale_decay`` per coordinate, then **clipped** into
   the bounds (clipping, not reflection, so that optima on a bound — a zero repulsion gain, the
   top speed — are reached exactly).
4. Metropolis: accept if ``dJ < 0``, else with probability ``exp(-dJ / T)``. Implemented as
   ``J_new <= J_cur - T * log(1 - u)``, ``u ~ U[0, 1)``, which is the same rule, needs no
   ``exp`` overflow guard and treats ``J = +inf`` without NaNs.
5. Repeat steps 3-4 ``L`` times per level.
6. Stop when ``T <= Tf``. The best point ever evaluated is returned.

Two readings of the inner loop are offered (``variant``):

``"batch"`` (default)
    The paper's own description of its inner loop: "At each temperature of cooling, random
    disturbance produces several new solutions, calculates the corresponding objective function
    value of each new solution, and finds the optimal solution at this temperature." Each level
    draws ``L`` proposals around the current point of every chain, evaluates all
    ``n_chains * L`` of them in **one** ``problem.evaluate`` call, and applies the Metropolis
    rule to the best proposal of the level. One call per level keeps the planner's real-time
    loop cheap (13 calls for the default schedule).
``"sequential"``
    The classic reading: ``L`` proposals per level, each drawn around the current point and
    accepted or rejected before the next one (one evaluate call per proposal, vectorised
    across chains).

Random numbers for a solve are drawn up front in one call per block of levels (one block for
the default schedule), so the per-level Python work is a handful of numpy operations.

Budget semantics: ``max_evals`` counts rows passed to ``problem.evaluate``; the schedule is
truncated so that ``nfev <= max_evals`` exactly (a last level may have fewer than ``L``
proposals per chain). ``max_iters`` caps the number of temperature levels; ``nit`` is the
number of levels run. ``max_time_s`` is checked after every level.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Literal

import numpy as np

from toolkit.optim import (
    STATUS_BUDGET,
    STATUS_FAILED,
    STATUS_OK,
    Budget,
    FloatArray,
    OptimizeResult,
    Problem,
)

from ._objective import ObjectiveError, as_plus_inf, evaluate_rows
from ._options import check_bool, check_choice, check_int, check_real
from .registry import register

#: Bounds of the options that size the SA's arrays (a level holds ``n_chains x L`` rows, the
#: schedule ``n_levels`` temperatures): far above any useful setting, below an allocation that
#: fails. The paper's schedule is 13 levels of 135 rows, one chain.
MAX_L = 1_000_000
MAX_CHAINS = 10_000
MAX_LEVEL_ROWS = 10_000_000
MAX_LEVELS = 100_000

#: Random numbers drawn per block of levels, at most (bounds the memory of long schedules).
_BLOCK_NUMBERS = 1 << 18
_SQRT3 = math.sqrt(3.0)


@dataclass(frozen=True, kw_only=True)
class SAOptions:
    """Options of the simulated annealing (Algorithm 2). The paper gives no values.

    The defaults give ``K = 13`` temperature levels (``0.58**13 <= 1e-3 < 0.58**12``) of
    ``L = 135`` proposals: 1,755 evaluations in 13 batch calls. Why this schedule:

    * time: the planner calls the SA every step with a ~1 ms budget. A batch call of the cost
      takes ~50-100 us and the SA's own work is ~0.1 ms per solve, so only ~13-14 calls fit
      (13 x 60 us + 0.1 ms = 0.9 ms); fewer, larger levels keep the evaluations at ~1,760.
      (That was the numpy cost; the compiled evaluator takes ~13 us a call, so the schedule
      is no longer what bounds the step: see ``evaluator``.)
    * quality: on the test problems (2-D Rastrigin and Himmelblau, 4-D sphere and Rosenbrock,
      the 4-D Eq. 20-shaped benchmark cost; 80 seeds each) 13, 14 and 16 levels of the same
      1,760 evaluations are indistinguishable, while 8-11 levels are clearly worse.
    * ``scale = 0.5`` with ``scale_decay = 0.85``: the first levels sample the whole box
      (robust to a poor warm start), the last level searches ``0.5 * (0.58**13)**0.85``, about
      0.1 % of each bound's width, which refines the answer. These were the best of a grid
      ``scale`` in {0.05 ... 0.5} x ``scale_decay`` in {0.5 ... 1}.

    ``T0``/``Tf`` are in units of the objective; with best-of-level acceptance they matter
    mainly near the optimum. All values are meant to be tuned (Optuna) on the real cost.

    Attributes
    ----------
    T0 : float
        Initial temperature, in units of the objective (> 0). Default 1.0.
    Tf : float
        End temperature, ``0 < Tf <= T0``. Default 1e-3.
    cooling : float
        The paper's lambda, ``T <- cooling * T`` per level, in (0, 1). Default 0.58.
    L : int
        Proposals per chain and temperature level (the paper's inner iterations). Default 135.
    scale : float
        Neighbourhood size at ``T0``: standard deviation of a proposal step as a fraction of
        each bound's width (> 0). Default 0.5.
    scale_decay : float
        The neighbourhood shrinks with temperature as ``(T / T0) ** scale_decay`` (>= 0;
        0 keeps it fixed). Default 0.85.
    variant : {"batch", "sequential"}
        Inner-loop reading (module docstring). Default ``"batch"``.
    n_chains : int
        Independent chains, annealed in parallel in the same evaluate calls (>= 1). Default 1.
        Each chain costs ``L`` evaluations per level.
    start : {"x0", "random"}
        Initial solution: the caller's ``x0`` (default; the planner warm-starts) or a uniform
        random point per chain (the paper's Step 1).
    proposal : {"uniform", "normal"}
        Distribution of a proposal step, both with standard deviation
        ``scale * width * (T/T0)**scale_decay``. Default ``"uniform"`` (a box of half-width
        ``sqrt(3)`` std): drawing uniforms is about 4x cheaper than normals, which matters at
        ~1 ms per solve; the two reach the same optima on the test problems.
    evaluator : {"compiled", "numpy"}
        How the proposals are evaluated. ``"compiled"`` (default): for a
        :class:`toolkit.cost.AvoidanceProblem`, the same cost compiled to a SIMD C kernel once
        per problem structure and machine (:mod:`solvers._compiled`; ~5x faster than numpy
        for one ``(135, 4)`` level); the reported ``fun`` is the kernel's (see ``confirm``).
        Any other problem, or no working C compiler, falls back to ``problem.evaluate`` and
        records why in ``extra["evaluator_fallback"]``. ``"numpy"``:
        always ``problem.evaluate``. The two evaluate the same cost up to rounding (~1e-15
        relative), so a seed gives the same search unless a comparison falls within it.
    confirm : bool
        With the compiled evaluator, evaluate the best point once more with
        ``problem.evaluate`` and report that as ``fun``, so that
        ``fun == problem.evaluate(x[None])[0]`` bit for bit. Default ``False``: ``fun`` is the
        kernel's value of the same cost at ``x`` (``extra["fun_compiled"]`` either way), equal
        to ``problem.evaluate`` to rounding (~1e-15 relative; tested to 1e-9 at every paper
        scenario): the solver contract's tolerance, which the other solvers need too (they
        report values of batch rows, and numpy's value of a row in a batch and alone can
        differ in the last bit). The numpy row costs ~0.1-0.18 ms of a ~1 ms planner step for a
        check that the tests already make. No effect with the numpy evaluator.
    """

    T0: float = 1.0
    Tf: float = 1e-3
    cooling: float = 0.58
    L: int = 135
    scale: float = 0.5
    scale_decay: float = 0.85
    variant: Literal["batch", "sequential"] = "batch"
    n_chains: int = 1
    start: Literal["x0", "random"] = "x0"
    proposal: Literal["uniform", "normal"] = "uniform"
    evaluator: Literal["compiled", "numpy"] = "compiled"
    confirm: bool = False

    def __post_init__(self) -> None:
        check_real(self, "T0", low=0.0, low_open=True)
        check_real(self, "Tf", low=0.0, low_open=True)
        if self.Tf > self.T0:
            raise ValueError(f"SAOptions.Tf: must be <= T0={self.T0!r}, got {self.Tf!r}")
        check_real(self, "cooling", low=0.0, high=1.0, low_open=True, high_open=True)
        check_int(self, "L", low=1, high=MAX_L)
        check_real(self, "scale", low=0.0, low_open=True)
        check_real(self, "scale_decay", low=0.0)
        check_choice(self, "variant", ("batch", "sequential"))
        check_int(self, "n_chains", low=1, high=MAX_CHAINS)
        if self.L * self.n_chains > MAX_LEVEL_ROWS:
            raise ValueError(
                f"SAOptions.L: L x n_chains must be <= {MAX_LEVEL_ROWS:,} rows per level, got "
                f"{self.L} x {self.n_chains}"
            )
        check_choice(self, "start", ("x0", "random"))
        check_choice(self, "proposal", ("uniform", "normal"))
        check_choice(self, "evaluator", ("compiled", "numpy"))
        check_bool(self, "confirm")
        if self.n_levels > MAX_LEVELS:
            raise ValueError(
                f"SAOptions.cooling: the schedule from T0={self.T0!r} to Tf={self.Tf!r} at "
                f"cooling={self.cooling!r} has {self.n_levels:,} levels, more than {MAX_LEVELS:,}"
            )

    @cached_property
    def n_levels(self) -> int:
        """Number of temperature levels ``K``: the first ``k >= 1`` with ``T0 lambda^k <= Tf``."""
        k = math.log(self.Tf / self.T0) / math.log(self.cooling)
        # The tolerance keeps an exact power (Tf = T0 * lambda**k) from rounding up to k + 1.
        return max(1, math.ceil(k - 1e-9))

    def temperatures(self) -> FloatArray:
        """Temperatures of the levels, ``T0 * cooling**k`` for ``k = 1..K``; shape ``(K,)``."""
        return self._schedule[0].copy()

    @property
    def schedule_evals(self) -> int:
        """Evaluations of the full schedule, ``K * L * n_chains``."""
        return self.n_levels * self.L * self.n_chains

    @cached_property
    def _schedule(self) -> tuple[FloatArray, FloatArray]:
        # (temperatures, neighbourhood factor (T/T0)**scale_decay), computed once per options
        # object: the planner binds one SAOptions and solves with it every step.
        temps = self.T0 * self.cooling ** np.arange(1, self.n_levels + 1, dtype=np.float64)
        rel = (temps / self.T0) ** self.scale_decay
        temps.flags.writeable = False
        rel.flags.writeable = False
        return temps, rel

    @cached_property
    def _completed_message(self) -> str:
        # Formatted once per options object (the planner solves with one every step).
        temps = self._schedule[0]
        return f"annealing schedule completed: {temps.shape[0]} levels down to T={temps[-1]:.3g}"


#: ``auvoa tune``'s space for SA: the paper's Algorithm 2 schedule (initial and final
#: temperature, cooling factor, evaluations per level).
SEARCH_SPACE: tuple[dict[str, Any], ...] = (
    {"name": "solver.T0", "low": 0.1, "high": 10.0, "log": True},
    {"name": "solver.Tf", "low": 1e-4, "high": 1e-2, "log": True},
    {"name": "solver.cooling", "low": 0.5, "high": 0.95},
    {"name": "solver.L", "type": "int", "low": 20, "high": 200, "log": True},
)
#: How pages and figures show the solver.
DISPLAY: dict[str, str] = {"label": "SA", "color": "C0"}


@register(
    "sa",
    options=SAOptions,
    stochastic=True,
    summary="simulated annealing, the paper's Algorithm 2 (batch or sequential inner loop)",
)
def solve_sa(
    problem: Problem,
    x0: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    budget: Budget,
    rng: np.random.Generator,
    options: SAOptions,
) -> OptimizeResult:
    """Minimise ``problem`` by simulated annealing (Algorithm 2); see the module docstring.

    Parameters
    ----------
    problem : Problem
        Bounded problem with batch ``evaluate``: ``(B, d) -> (B,)``.
    x0 : ndarray, shape (d,)
        Start point, already clipped into the bounds by :func:`solvers.minimize`.
    lower, upper : ndarray, shape (d,)
        Validated bounds.
    budget : Budget
        ``max_evals`` (rows), ``max_iters`` (temperature levels), ``max_time_s``.
    rng : numpy.random.Generator
        The only source of randomness.
    options : SAOptions
        Schedule and variant.

    Returns
    -------
    OptimizeResult
        ``nit`` = temperature levels run; ``extra`` holds ``variant``, ``n_chains``,
        ``levels_planned``, ``T_final``, ``acceptance_rate`` (fraction of Metropolis tests that
        moved the chain), ``uphill_acceptance_rate`` (fraction that moved it to a worse point),
        ``n_calls`` (evaluate calls) and ``evaluator`` (``"compiled"`` or ``"numpy"``: what
        evaluated the proposals), with ``evaluator_fallback`` (why not compiled) or
        ``simd_width`` and, on the solve that built the kernel, ``compile_s``/``build_s``.
    """
    return _anneal(problem, x0, lower, upper, budget, rng, options, vector_chains=False)


class _Run:
    """Per-solve bookkeeping shared by the loop variants; points are stored coordinates-first."""

    __slots__ = (
        "fbest",
        "n_acc",
        "n_calls",
        "n_tests",
        "n_up",
        "nfev",
        "nit",
        "timed_out",
        "xbest",
    )

    def __init__(self, starts: FloatArray) -> None:
        self.xbest: FloatArray = starts.T.copy()  # (d, C)
        self.fbest: FloatArray = np.full(starts.shape[0], np.inf)  # (C,)
        self.nit = 0
        self.nfev = 0
        self.n_calls = 0
        self.n_acc = 0
        self.n_up = 0
        self.n_tests = 0
        self.timed_out = False

    def best(self) -> tuple[FloatArray, float]:
        c = 0 if self.fbest.shape[0] == 1 else int(np.argmin(self.fbest))
        return self.xbest[:, c], float(self.fbest[c])


def _anneal(
    problem: Problem,
    x0: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    budget: Budget,
    rng: np.random.Generator,
    o: SAOptions,
    *,
    vector_chains: bool,
    direct_kernel: bool = True,
) -> OptimizeResult:
    """Plan the levels the budget allows, run the chosen loop, and build the result.

    ``vector_chains=True`` forces the vectorised-chains batch loop even for one chain, and
    ``direct_kernel=False`` makes the one-chain loop call the compiled evaluator's ``evaluate``
    instead of its bound kernel (the test suite checks that both are bitwise identical to the
    scalar hot path).
    """
    d = x0.shape[0]
    C, L = o.n_chains, o.L
    temps, rel = o._schedule
    K = temps.shape[0]

    # Per-chain proposals the budget allows, and the levels they span.
    k_cap = K if budget.max_iters is None else min(K, budget.max_iters)
    props = k_cap * L if budget.max_evals is None else min(k_cap * L, budget.max_evals // C)
    k_run = -(-props // L)
    info: dict[str, Any] = {"variant": o.variant, "n_chains": C, "levels_planned": K}
    evaluate: Callable[[FloatArray], FloatArray] = problem.evaluate
    compiled = None
    kernel = anneal = None
    if o.evaluator == "compiled" and k_run > 0:
        from ._compiled import CompiledProblem, compiled_evaluator

        compiled, ev_info = compiled_evaluator(problem)
        info.update(ev_info)
        if compiled is not None:
            evaluate = compiled
            owner = getattr(compiled, "__self__", None)
            if isinstance(owner, CompiledProblem):
                kernel = owner.bound_kernel()
                anneal = owner.bound_anneal()
    else:
        info["evaluator"] = "numpy"
    if k_run == 0:
        return OptimizeResult(
            x=x0.copy(),
            fun=math.inf,
            success=False,
            status=STATUS_BUDGET,
            message=f"max_evals={budget.max_evals} is smaller than n_chains={C}: nothing evaluated",
            nit=0,
            nfev=0,
            extra={
                **info,
                "T_final": float(temps[0]),
                "acceptance_rate": 0.0,
                "uphill_acceptance_rate": 0.0,
                "n_calls": 0,
            },
        )

    width = upper - lower
    if o.start == "random":
        starts = lower + rng.random((C, d)) * width  # (C, d)
    else:
        starts = x0[None, :] if C == 1 else np.repeat(x0[None, :], C, axis=0)
    std = (o.scale * width) * rel[:k_run, None]  # (k_run, d), units of x
    t_end = None if budget.max_time_s is None else time.perf_counter() + budget.max_time_s

    state = _Run(starts)
    try:
        if o.variant == "sequential":
            _loop_sequential(evaluate, state, lower, upper, rng, o, temps, std, k_run, props, t_end)
        elif C == 1 and not vector_chains:
            _loop_batch_single(
                evaluate, state, lower, upper, rng, o, temps, std, k_run, props, t_end,
                kernel=kernel if direct_kernel else None,
                anneal=anneal if direct_kernel else None,
            )  # fmt: skip
        else:
            _loop_batch(evaluate, state, lower, upper, rng, o, temps, std, k_run, props, t_end)
    except ObjectiveError as exc:
        x_fb, f_fb = state.best()
        if compiled is not None and math.isfinite(f_fb):
            info["fun_compiled"] = f_fb
            if o.confirm:
                f_fb, _ = _problem_value(problem, x_fb, f_fb)
        if not math.isfinite(f_fb):
            x_fb = x0
        return OptimizeResult(
            x=np.array(x_fb, dtype=np.float64),
            fun=f_fb,
            success=False,
            status=STATUS_FAILED,
            message=f"{exc} (at temperature level {state.nit})",
            nit=state.nit,
            nfev=state.nfev,
            extra=_extra(info, state, temps),
        )

    x_best, f_best = state.best()
    why_not = None
    if compiled is not None and math.isfinite(f_best):
        info["fun_compiled"] = f_best
        if o.confirm:  # bitwise problem.evaluate(x[None])[0], on request
            f_best, why_not = _problem_value(problem, x_best, f_best)
    if why_not is not None:
        status, success, message = STATUS_FAILED, False, why_not
    elif not math.isfinite(f_best):
        status, success = STATUS_FAILED, False
        message = f"no finite objective value in {state.nfev} evaluations"
        x_best = x0
    elif state.nit == K and state.nfev == o.schedule_evals:
        status, success = STATUS_OK, True
        message = o._completed_message
    else:
        status, success = STATUS_BUDGET, True
        evals_bind = budget.max_evals is not None and budget.max_evals // C < k_cap * L
        why = "max_time_s" if state.timed_out else ("max_evals" if evals_bind else "max_iters")
        message = (
            f"budget ({why}) reached after {state.nit} of {K} levels, {state.nfev} evaluations"
        )
    return OptimizeResult(
        x=np.array(x_best, dtype=np.float64),
        fun=f_best,
        success=success,
        status=status,
        message=message,
        nit=state.nit,
        nfev=state.nfev,
        extra=_extra(info, state, temps),
    )


def _problem_value(problem: Problem, x: FloatArray, f_search: float) -> tuple[float, str | None]:
    """``problem.evaluate`` at the best point found by the compiled evaluator.

    Returns the value and ``None``, or the compiled value and why it cannot be confirmed (the
    solve then fails: the two evaluators disagree on finiteness, or ``evaluate`` raised).
    """
    try:
        f = float(np.asarray(problem.evaluate(x[None, :]), dtype=np.float64).reshape(-1)[0])
    except Exception as exc:  # the objective's failure becomes a result, never an exception
        return f_search, f"problem.evaluate raised {type(exc).__name__}: {exc} (at the best point)"
    if not math.isfinite(f):
        return f_search, (
            f"problem.evaluate gives {f} at the best point, where the compiled cost gave "
            f"{f_search!r}"
        )
    return f, None


def _extra(info: dict[str, Any], s: _Run, temps: FloatArray) -> dict[str, Any]:
    tests = max(s.n_tests, 1)
    return {
        **info,
        "T_final": float(temps[max(s.nit, 1) - 1]),
        "acceptance_rate": s.n_acc / tests,
        "uphill_acceptance_rate": s.n_up / tests,
        "n_calls": s.n_calls,
    }


def metropolis_threshold(T: FloatArray | float, u: FloatArray | float) -> FloatArray:
    """Acceptance threshold of the Metropolis rule (Algorithm 2, Step 4).

    A move from ``J_cur`` to ``J_new`` is accepted iff ``J_new <= J_cur + threshold``, with

    .. math:: \\text{threshold} = -T \\log(1 - u), \\quad u \\sim U[0, 1),

    which happens with probability ``min(1, exp(-(J_new - J_cur) / T))``: the threshold is
    exponentially distributed with mean ``T``. Improvements (``dJ <= 0``) are always accepted;
    no ``exp`` can overflow; ``J_cur = +inf`` accepts any finite ``J_new`` without NaNs.

    Parameters
    ----------
    T : float or ndarray
        Temperature(s), units of the objective, > 0.
    u : float or ndarray
        Uniform draws in [0, 1), broadcastable with ``T``.

    Returns
    -------
    ndarray
        Thresholds >= 0, units of the objective.
    """
    return -np.asarray(T, dtype=np.float64) * np.log1p(-np.asarray(u, dtype=np.float64))


def _draw_block(
    rng: np.random.Generator,
    o: SAOptions,
    temps: FloatArray,
    std: FloatArray,
    k0: int,
    k1: int,
    tests_per_level: int,
) -> tuple[FloatArray, FloatArray]:
    """Proposal steps and Metropolis thresholds for levels ``k0..k1-1``, in one or two rng calls.

    Returns
    -------
    delta : ndarray, shape (k1 - k0, d, C, L)
        Proposal steps (units of x). Level 0's first proposal of every chain is zero, so the
        first evaluated row is the start point itself (Algorithm 2, Step 1: ``J(X0)``).
    thresh : ndarray, shape (k1 - k0, tests_per_level, C)
        ``-T_k * log(1 - u)``, ``u ~ U[0, 1)``: a move to ``J_new`` is accepted iff
        ``J_new <= J_cur + thresh``, i.e. with probability ``min(1, exp(-(J_new - J_cur)/T_k))``.
    """
    nk = k1 - k0
    d = std.shape[1]
    C, L = o.n_chains, o.L
    n_delta = nk * d * C * L
    n_u = nk * tests_per_level * C
    if o.proposal == "uniform":
        r = rng.random(n_delta + n_u)
        u = r[n_delta:]
        # U[-sqrt(3), sqrt(3)) has unit variance; in place to spare two temporaries.
        delta = np.subtract(r[:n_delta], 0.5, out=r[:n_delta])
        # A 2-D broadcast (levels x coordinates, chains x proposals) is ~2x faster than 4-D.
        scale2 = ((2.0 * _SQRT3) * std[k0:k1]).reshape(nk * d, 1)
        np.multiply(delta.reshape(nk * d, C * L), scale2, out=delta.reshape(nk * d, C * L))
        delta = delta.reshape(nk, d, C, L)
    else:
        delta = rng.standard_normal((nk, d, C, L))
        scale2 = std[k0:k1].reshape(nk * d, 1)
        np.multiply(delta.reshape(nk * d, C * L), scale2, out=delta.reshape(nk * d, C * L))
        u = rng.random(n_u)
    if k0 == 0:
        delta[0, :, :, 0] = 0.0
    thresh = metropolis_threshold(temps[k0:k1, None, None], u.reshape(nk, tests_per_level, C))
    return delta, thresh


def _block_levels(o: SAOptions, d: int) -> int:
    return max(1, _BLOCK_NUMBERS // (d * o.n_chains * o.L))


def _objective_raised(exc: Exception) -> ObjectiveError:
    return ObjectiveError(f"problem.evaluate raised {type(exc).__name__}: {exc}")


def _objective_bad_shape(f: FloatArray, n: int) -> ObjectiveError:
    return ObjectiveError(
        f"problem.evaluate returned an array of shape {f.shape} for {n} rows; expected ({n},)"
    )


def _loop_batch_single(
    evaluate: Callable[[FloatArray], FloatArray],
    s: _Run,
    lower: FloatArray,
    upper: FloatArray,
    rng: np.random.Generator,
    o: SAOptions,
    temps: FloatArray,
    std: FloatArray,
    k_run: int,
    props: int,
    t_end: float | None,
    *,
    kernel: Callable[[int, int, int, int, int], int] | None = None,
    anneal: Callable[..., int] | None = None,
) -> None:
    """Batch variant for one chain with scalar bookkeeping: the planner's hot path.

    Points are laid out coordinates-first, ``(d, L)``, so broadcasts run along the long axis;
    the bounds are pre-tiled to that shape so the clipping is a same-shape operation. The
    current point is the column ``(d, 1)`` of the last accepted batch (no copy). Counters are
    locals, thresholds Python floats and the guarded evaluation is inlined: at ~13 levels per
    solve, every microsecond per level is ~2 % of the planner's per-step budget.

    With ``kernel`` (a compiled cost's :meth:`~solvers._compiled.CompiledProblem.bound_kernel`)
    every level is written into one proposal buffer and one value buffer allocated per solve,
    and the kernel is called on their addresses (no checks, allocations or copies per level;
    an accepted column is copied out, since the buffer is overwritten). The same proposals,
    values and decisions as through ``evaluate``. Bitwise identical to :func:`_loop_batch`
    with one chain, with or without ``kernel`` (tested).

    With ``anneal`` as well (the kernel's level loop in C,
    :meth:`~solvers._compiled.CompiledProblem.bound_anneal`) and no time budget, the levels of
    each block of random numbers run in one C call: the same operations as this loop, without
    its ~7 us of Python per level; bitwise the same again (tested).
    """
    if anneal is not None and t_end is None:
        _levels_in_c(anneal, s, lower, upper, rng, o, temps, std, k_run, props)
        return
    d = lower.shape[0]
    L = o.L
    lo = np.repeat(lower, L).reshape(d, L)
    hi = np.repeat(upper, L).reshape(d, L)
    cur = s.xbest[:, 0:1]  # (d, 1)
    n_full = props // L  # levels with L proposals; a last one may have props % L
    blk = _block_levels(o, d)
    fcur = fbest = math.inf
    xbest = cur
    nit = n_acc = n_up = 0
    shape = (L,)
    if kernel is not None:
        buf = np.empty((d, L))  # rows of the kernel's X are its columns: strides (1, L)
        vals = np.empty(L)
        buf_address, vals_address = buf.ctypes.data, vals.ctypes.data
    try:
        for k0 in range(0, k_run, blk):
            k1 = min(k0 + blk, k_run)
            delta, thresh = _draw_block(rng, o, temps, std, k0, k1, 1)
            delta = delta.reshape(-1, d, L)
            thr = thresh.ravel().tolist()
            for i in range(k1 - k0):
                nit += 1
                n = L if nit <= n_full else props - n_full * L
                if n == L:
                    d_i, lo_i, hi_i = delta[i], lo, hi
                else:  # a last level truncated by max_evals
                    d_i, lo_i, hi_i = delta[i][:, :n], lo[:, :n], hi[:, :n]
                    shape = (n,)
                if kernel is not None:  # into the solve's own buffer
                    P = buf if n == L else buf[:, :n]
                    np.add(d_i, cur, out=P)
                else:
                    P = d_i + cur
                np.maximum(P, lo_i, out=P)
                np.minimum(P, hi_i, out=P)
                if kernel is not None:
                    f = vals if n == L else vals[:n]
                    kernel(buf_address, 1, L, n, vals_address)
                else:
                    try:
                        f = np.asarray(evaluate(P.T), dtype=np.float64)
                    except Exception as exc:  # a STATUS_FAILED result, never an exception
                        raise _objective_raised(exc) from exc
                    if f.shape != shape:
                        raise _objective_bad_shape(f, shape[0])
                j = int(f.argmin())
                fb = float(f[j])
                if not math.isfinite(fb):  # NaN or -inf won argmin: map non-finite to +inf
                    f = as_plus_inf(f)
                    j = int(f.argmin())
                    fb = float(f[j])
                if fb <= fcur + thr[i]:
                    n_acc += 1
                    if fb > fcur:
                        n_up += 1
                    cur = P[:, j : j + 1] if kernel is None else P[:, j : j + 1].copy()
                    fcur = fb
                    if fb < fbest:
                        fbest = fb
                        xbest = cur
                if t_end is not None and time.perf_counter() > t_end:
                    s.timed_out = True
                    return
    finally:
        s.xbest = np.array(xbest, dtype=np.float64)
        s.fbest = np.array([fbest])
        s.nit = s.n_calls = nit
        s.nfev = min(nit * L, props)
        s.n_acc, s.n_up = n_acc, n_up
        # A level whose evaluation raised made no Metropolis test.
        s.n_tests = nit if s.timed_out or s.nfev == props or nit == 0 else nit - 1


def _levels_in_c(
    anneal: Callable[..., int],
    s: _Run,
    lower: FloatArray,
    upper: FloatArray,
    rng: np.random.Generator,
    o: SAOptions,
    temps: FloatArray,
    std: FloatArray,
    k_run: int,
    props: int,
) -> None:
    """:func:`_loop_batch_single`'s levels by the kernel's C loop, one call per block.

    Everything the loop reads and writes lives in one float64 workspace (one address to take):
    the state ``(f_cur, f_best, levels, accepted, uphill)``, the current and best points, the
    bounds, the value and proposal buffers, and per block the step scales, the Metropolis
    thresholds and the raw draws. Those are :func:`_draw_block`'s draws from ``rng`` in its
    order, and its operations: a step is ``(raw - offset) * scale`` (``offset`` 0.5 for uniform
    proposals, 0 for normal ones; formed in C), a threshold ``-T log1p(-u)``.
    """
    d = lower.shape[0]
    L = o.L
    nb = min(_block_levels(o, d), k_run)  # levels per block
    i_cur, i_best, i_lo, i_hi = 5, 5 + d, 5 + 2 * d, 5 + 3 * d
    i_vals = 5 + 4 * d
    i_buf = i_vals + L
    i_scale = i_buf + d * L
    i_thr = i_scale + nb * d
    i_raw = i_thr + nb
    ws = np.empty(i_raw + nb * (d * L + 1))
    ws[:5] = (math.inf, math.inf, 0.0, 0.0, 0.0)
    ws[i_cur:i_best] = s.xbest[:, 0]
    ws[i_best:i_lo] = s.xbest[:, 0]
    ws[i_lo:i_hi] = lower
    ws[i_hi:i_vals] = upper
    a = ws.ctypes.data
    uniform = o.proposal == "uniform"
    offset = 0.5 if uniform else 0.0
    for k0 in range(0, k_run, nb):
        k1 = min(k0 + nb, k_run)
        nk = k1 - k0
        n_delta = nk * d * L
        raw = ws[i_raw : i_raw + n_delta + nk]
        scale = ws[i_scale : i_scale + nk * d].reshape(nk, d)
        if uniform:  # one call: the steps' draws, then the thresholds'
            rng.random(out=raw)
            np.multiply(std[k0:k1], 2.0 * _SQRT3, out=scale)
        else:
            rng.standard_normal(out=raw[:n_delta])
            rng.random(out=raw[n_delta:])
            scale[...] = std[k0:k1]
        thr = ws[i_thr : i_thr + nk]
        np.negative(raw[n_delta:], out=thr)  # -T log1p(-u), as metropolis_threshold
        np.log1p(thr, out=thr)
        np.multiply(thr, temps[k0:k1], out=thr)
        np.negative(thr, out=thr)
        anneal(
            a + 8 * i_raw, a + 8 * i_scale, offset, int(k0 == 0), a + 8 * i_thr,
            a + 8 * i_lo, a + 8 * i_hi, d, L, nk, props, a + 8 * i_buf, a + 8 * i_vals,
            a + 8 * i_cur, a + 8 * i_best, a,
        )  # fmt: skip
    nit = int(ws[2])
    s.xbest = ws[i_best:i_lo].reshape(d, 1).copy()
    s.fbest = ws[1:2].copy()
    s.nit = s.n_calls = nit
    s.nfev = min(nit * L, props)
    s.n_acc, s.n_up = int(ws[3]), int(ws[4])
    s.n_tests = nit


def _loop_batch(
    evaluate: Callable[[FloatArray], FloatArray],
    s: _Run,
    lower: FloatArray,
    upper: FloatArray,
    rng: np.random.Generator,
    o: SAOptions,
    temps: FloatArray,
    std: FloatArray,
    k_run: int,
    props: int,
    t_end: float | None,
) -> None:
    """Batch variant, chains vectorised: one evaluate call of ``n_chains * n`` rows per level."""
    d = lower.shape[0]
    C, L = o.n_chains, o.L
    lo = lower[:, None, None]
    hi = upper[:, None, None]
    chains = np.arange(C)
    cur = s.xbest.copy()  # (d, C)
    fcur = np.full(C, np.inf)
    blk = _block_levels(o, d)
    delta: FloatArray = np.empty(0)
    thresh: FloatArray = np.empty(0)
    k0 = 0
    for k in range(k_run):
        if k % blk == 0:
            k0 = k
            delta, thresh = _draw_block(rng, o, temps, std, k, min(k + blk, k_run), 1)
        n = min(L, props)
        props -= n
        P = delta[k - k0, :, :, :n] + cur[:, :, None]  # (d, C, n)
        np.maximum(P, lo, out=P)
        np.minimum(P, hi, out=P)
        s.nit = k + 1
        s.nfev += C * n
        s.n_calls += 1
        f = evaluate_rows(evaluate, P.reshape(d, C * n).T, C * n).reshape(C, n)
        j = f.argmin(axis=1)
        fb = f[chains, j]
        if not np.isfinite(fb).all():
            f = as_plus_inf(f)
            j = f.argmin(axis=1)
            fb = f[chains, j]
        xb = P[:, chains, j]  # (d, C)
        acc = fb <= fcur + thresh[k - k0, 0]
        s.n_acc += int(acc.sum())
        s.n_up += int((acc & (fb > fcur)).sum())
        s.n_tests += C
        cur = np.where(acc, xb, cur)
        fcur = np.where(acc, fb, fcur)
        better = fb < s.fbest
        s.fbest = np.where(better, fb, s.fbest)
        s.xbest = np.where(better, xb, s.xbest)
        if t_end is not None and time.perf_counter() > t_end:
            s.timed_out = True
            break


def _loop_sequential(
    evaluate: Callable[[FloatArray], FloatArray],
    s: _Run,
    lower: FloatArray,
    upper: FloatArray,
    rng: np.random.Generator,
    o: SAOptions,
    temps: FloatArray,
    std: FloatArray,
    k_run: int,
    props: int,
    t_end: float | None,
) -> None:
    """Sequential variant: each proposal is drawn around the current point, chains vectorised."""
    d = lower.shape[0]
    C, L = o.n_chains, o.L
    lo = lower[:, None]
    hi = upper[:, None]
    cur = s.xbest.copy()  # (d, C)
    fcur = np.full(C, np.inf)
    blk = _block_levels(o, d)
    delta: FloatArray = np.empty(0)
    thresh: FloatArray = np.empty(0)
    k0 = 0
    for k in range(k_run):
        if k % blk == 0:
            k0 = k
            delta, thresh = _draw_block(rng, o, temps, std, k, min(k + blk, k_run), L)
        n = min(L, props)
        props -= n
        s.nit = k + 1
        for i in range(n):
            P = delta[k - k0, :, :, i] + cur  # (d, C)
            np.maximum(P, lo, out=P)
            np.minimum(P, hi, out=P)
            s.nfev += C
            s.n_calls += 1
            f = as_plus_inf(evaluate_rows(evaluate, P.T, C))
            acc = f <= fcur + thresh[k - k0, i]
            s.n_acc += int(acc.sum())
            s.n_up += int((acc & (f > fcur)).sum())
            s.n_tests += C
            cur = np.where(acc, P, cur)
            fcur = np.where(acc, f, fcur)
            better = f < s.fbest
            s.fbest = np.where(better, f, s.fbest)
            s.xbest = np.where(better, P, s.xbest)
        if t_end is not None and time.perf_counter() > t_end:
            s.timed_out = True
            break

"""Solver registry and the single entry point :func:`minimize` (cf. ``scipy.optimize.minimize``).

A solver is a function ``solve(problem, x0, lower, upper, budget, rng, options)`` registered
under a name with :func:`register`, together with its frozen, keyword-only options dataclass and
the problem capabilities it needs. :func:`minimize` does everything that is the same for every
method, so that each solver only implements its algorithm:

* validates the method name, the options (unknown option or bad value -> ``ValueError`` naming
  it), the budget, the seed, the bounds and ``x0``;
* clips ``x0`` into the bounds (a warm start from the previous planning step may lie just
  outside this step's bounds; a non-finite ``x0`` or a wrong shape is a ``ValueError``);
* turns ``rng=None`` into ``numpy.random.default_rng(0)`` and an ``int`` into
  ``numpy.random.default_rng(int)``, so every call is reproducible unless the caller passes a
  live ``Generator``;
* times the solve and fills ``OptimizeResult.wall_time_s`` and ``OptimizeResult.method``;
* as a last line of defence, turns an :class:`~solvers._objective.ObjectiveError` that escaped a
  solver, or a returned ``x`` that is not finite and inside the bounds, into a
  ``STATUS_FAILED`` result at the clipped ``x0``.

Solvers are registered when their module is imported; ``solvers/__init__.py`` imports every
solver module, so ``solvers.available()`` lists them all.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from toolkit.optim import CAPABILITIES, Budget, FloatArray, OptimizeResult, Problem, capabilities_of

from ._objective import ObjectiveError, failed_result
from ._options import parse_options

#: Signature of a registered solve function. ``x0`` is already clipped into ``[lower, upper]``;
#: ``lower``/``upper`` are validated float64 arrays of shape ``(d,)``; ``options`` is an instance
#: of the solver's options dataclass.
SolveFn = Callable[
    [Problem, FloatArray, FloatArray, FloatArray, Budget, np.random.Generator, Any],
    OptimizeResult,
]

_DEFAULT_BUDGET = Budget()


@dataclass(frozen=True, kw_only=True)
class SolverSpec:
    """What the registry knows about one solver.

    Attributes
    ----------
    name : str
        Registered name (``method=`` in :func:`minimize`).
    solve : callable
        The solve function (see :data:`SolveFn`).
    options_type : type
        Frozen, keyword-only options dataclass; ``options_type()`` gives the defaults.
    stochastic : bool
        True when the result depends on the random generator (the contract suite then checks
        that different seeds give different results).
    requires : frozenset of str
        Problem capabilities the solver needs beyond ``bounds``/``evaluate``, names from
        :data:`toolkit.optim.CAPABILITIES` (``"gradient"``, ``"compiled"``, ``"composite"``).
        Problems advertise theirs in ``capabilities``; :func:`minimize` answers a problem that
        lacks one with a ``STATUS_FAILED`` result naming it, before the solver runs.
    summary : str
        One line for listings.
    """

    name: str
    solve: SolveFn
    options_type: type
    stochastic: bool
    requires: frozenset[str]
    summary: str


_REGISTRY: dict[str, SolverSpec] = {}


def register(
    name: str,
    *,
    options: type,
    stochastic: bool = True,
    requires: Iterable[str] = (),
    summary: str = "",
) -> Callable[[SolveFn], SolveFn]:
    """Decorator that registers a solve function under ``name``.

    Parameters
    ----------
    name : str
        Method name; must be new.
    options : type
        The solver's frozen, keyword-only options dataclass (all fields with defaults).
    stochastic : bool
        Whether the result depends on ``rng``.
    requires : iterable of str
        Problem capabilities the solver needs (see :class:`SolverSpec`).
    summary : str
        One-line description.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"register: name must be a non-empty string, got {name!r}")
    if not dataclasses.is_dataclass(options):
        raise ValueError(f"register: options for {name!r} must be a dataclass, got {options!r}")

    unknown = sorted(set(requires) - set(CAPABILITIES))
    if unknown:
        raise ValueError(
            f"register: requires of {name!r} must be names from toolkit.optim.CAPABILITIES "
            f"({', '.join(sorted(CAPABILITIES))}), got {unknown}"
        )

    def deco(fn: SolveFn) -> SolveFn:
        if name in _REGISTRY:
            raise ValueError(f"register: a solver named {name!r} is already registered")
        _REGISTRY[name] = SolverSpec(
            name=name,
            solve=fn,
            options_type=options,
            stochastic=stochastic,
            requires=frozenset(requires),
            summary=summary,
        )
        return fn

    return deco


def available() -> list[str]:
    """Names of all registered solvers, sorted."""
    return sorted(_REGISTRY)


def search_space(method: str) -> tuple[dict[str, Any], ...]:
    """The tunable space a solver declares: its module's ``SEARCH_SPACE``, a tuple of plain
    dicts (``{"name": "solver.T0", "low": 0.1, "high": 10.0, "log": True}``, optional
    ``type`` "float"/"int"); empty if the module declares none. ``auvoa tune`` validates it."""
    import sys

    spec = get_spec(method)
    space = getattr(sys.modules[spec.solve.__module__], "SEARCH_SPACE", ())
    return tuple(dict(p) for p in space)


def display(method: str) -> dict[str, str]:
    """How pages and figures show a solver: its module's ``DISPLAY`` (``label``, ``color``),
    else its name and a grey."""
    import sys

    spec = get_spec(method)
    shown = getattr(sys.modules[spec.solve.__module__], "DISPLAY", {})
    return {"label": method, "color": "C7", **dict(shown)}


def get_spec(method: str) -> SolverSpec:
    """The :class:`SolverSpec` of ``method``; ``ValueError`` naming it if unknown."""
    try:
        return _REGISTRY[method]
    except (KeyError, TypeError):
        raise ValueError(
            f"method: unknown solver {method!r}; available: {', '.join(available())}"
        ) from None


def make_options(method: str, options: Mapping[str, Any] | Any | None = None) -> Any:
    """Validated options instance for ``method`` from a dict, an instance, or ``None``."""
    spec = get_spec(method)
    return parse_options(spec.options_type, options, method=method)


def as_generator(rng: np.random.Generator | int | None) -> np.random.Generator:
    """``None`` -> ``default_rng(0)`` (fixed, so results are deterministic); ``int`` -> seed."""
    if rng is None:
        return np.random.default_rng(0)
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, int | np.integer) and not isinstance(rng, bool) and rng >= 0:
        return np.random.default_rng(int(rng))
    raise ValueError(
        f"rng: expected a numpy.random.Generator, a non-negative int or None, got {rng!r}"
    )


def validate_problem(problem: Problem, x0: Any) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Check the bounds and ``x0``; return ``(lower, upper, x0 clipped into the bounds)``.

    Raises
    ------
    ValueError
        If ``problem`` has no valid bounds (shape ``(d,)`` each, finite, ``lower <= upper``) or
        ``x0`` is not a finite vector of shape ``(d,)``.
    """
    try:
        lo_raw, hi_raw = problem.bounds
    except (AttributeError, TypeError, ValueError) as exc:
        raise ValueError(
            f"problem: bounds must be a pair (lower, upper), got error {exc}"
        ) from None
    lo = np.asarray(lo_raw, dtype=np.float64)
    hi = np.asarray(hi_raw, dtype=np.float64)
    try:
        x = np.asarray(x0, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"x0: must be a real vector, got {x0!r}") from None
    if lo.ndim == 1 and lo.shape == hi.shape == x.shape and lo.size:
        # Fast path (called every planning step): one pass decides that all is well; any
        # doubt (NaN, inf, overflow, lower > upper) goes to the exact checks below.
        # Python floats: for a handful of coordinates, numpy's reductions cost more than this.
        # A finite total implies every term finite; anything else takes the exact checks.
        wl = (hi - lo).tolist()
        if min(wl) >= 0.0 and math.isfinite(sum(wl) + sum(lo.tolist()) + sum(x.tolist())):
            return lo, hi, np.minimum(np.maximum(x, lo), hi)
    if lo.ndim != 1 or lo.shape != hi.shape or lo.size == 0:
        raise ValueError(
            f"problem.bounds: lower and upper must have the same shape (d,), d >= 1; "
            f"got {lo.shape} and {hi.shape}"
        )
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
        raise ValueError(f"problem.bounds: must be finite, got lower={lo!r}, upper={hi!r}")
    if (lo > hi).any():
        i = int(np.argmax(lo > hi))
        raise ValueError(
            f"problem.bounds: lower must be <= upper; index {i}: lower={lo[i]!r} > upper={hi[i]!r}"
        )
    if x.shape != lo.shape:
        raise ValueError(f"x0: must have shape {lo.shape}, got shape {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError(f"x0: must be finite, got {x!r}")
    if not np.isfinite(hi - lo).all():
        raise ValueError(f"problem.bounds: upper - lower overflows, got lower={lo!r}, upper={hi!r}")
    return lo, hi, np.minimum(np.maximum(x, lo), hi)


def minimize(
    problem: Problem,
    x0: Any,
    *,
    method: str = "sa",
    budget: Budget | None = None,
    rng: np.random.Generator | int | None = None,
    options: Mapping[str, Any] | Any | None = None,
) -> OptimizeResult:
    """Minimise a bounded :class:`~toolkit.optim.Problem` with the registered ``method``.

    Parameters
    ----------
    problem : Problem
        ``bounds`` (pair of ``(d,)`` arrays) and batch ``evaluate`` of shape ``(B, d) -> (B,)``.
    x0 : array_like, shape (d,)
        Starting point (warm start), in the problem's units. Clipped into the bounds.
    method : str
        A name from :func:`available`; default ``"sa"`` (the paper's Algorithm 2).
    budget : Budget or None
        Evaluation / iteration / wall-time caps; ``None`` means the method's own schedule.
    rng : numpy.random.Generator, int or None
        Randomness. ``None`` uses the fixed seed 0, an ``int`` is a seed; so the same call
        always gives the bitwise-same result unless a live ``Generator`` is shared.
    options : dict, options dataclass or None
        Method options, validated against the method's options dataclass.

    Returns
    -------
    OptimizeResult
        Never raises because of the objective: non-finite values count as ``+inf`` and an
        exception inside ``problem.evaluate`` gives ``status == STATUS_FAILED`` with the
        message. ``x`` is always inside the bounds.

    Raises
    ------
    ValueError
        Unknown method or option, bad option value, bad budget/rng/bounds/x0.
    """
    spec = get_spec(method)
    opts = parse_options(spec.options_type, options, method=method)
    return _run(spec, opts, problem, x0, budget, rng)


def _run(
    spec: SolverSpec,
    opts: Any,
    problem: Problem,
    x0: Any,
    budget: Budget | None,
    rng: np.random.Generator | int | None,
) -> OptimizeResult:
    if budget is None:
        budget = _DEFAULT_BUDGET
    elif not isinstance(budget, Budget):
        raise ValueError(f"budget: expected toolkit.optim.Budget or None, got {budget!r}")
    gen = as_generator(rng)
    lo, hi, x0c = validate_problem(problem, x0)
    t0 = time.perf_counter()
    missing = spec.requires - capabilities_of(problem)
    if missing:
        have = ", ".join(sorted(capabilities_of(problem))) or "none"
        need = "; ".join(f"{c!r}: {CAPABILITIES[c]}" for c in sorted(missing))
        res = failed_result(
            x0c, np.inf, f"{spec.name}: the problem lacks {need} (it advertises {have})",
            nit=0, nfev=0,
        )  # fmt: skip
        return dataclasses.replace(res, wall_time_s=time.perf_counter() - t0, method=spec.name)
    try:
        res = spec.solve(problem, x0c, lo, hi, budget, gen, opts)
    except ObjectiveError as exc:
        res = failed_result(x0c, np.inf, str(exc), nit=0, nfev=0)
    x = res.x
    if not (
        isinstance(x, np.ndarray)
        and x.shape == lo.shape
        and np.count_nonzero((x >= lo) & (x <= hi)) == lo.size
    ):
        res = failed_result(
            x0c,
            np.inf,
            f"solver {spec.name!r} returned an x that is not finite and inside the bounds "
            f"({x!r}); falling back to the clipped x0",
            nit=res.nit,
            nfev=res.nfev,
        )
    return dataclasses.replace(res, wall_time_s=time.perf_counter() - t0, method=spec.name)


@dataclass(frozen=True)
class BoundMinimizer:
    """A solver with its options bound: ``m(problem, x0, *, budget=None, rng=None)``.

    Satisfies :class:`toolkit.optim.Minimizer`, which is what a planner takes. Build it with
    :func:`get_minimizer`; the options are validated once, at construction.
    """

    method: str
    options: Any

    def __call__(
        self,
        problem: Problem,
        x0: Any,
        *,
        budget: Budget | None = None,
        rng: np.random.Generator | int | None = None,
    ) -> OptimizeResult:
        return _run(get_spec(self.method), self.options, problem, x0, budget, rng)


def get_minimizer(
    method: str = "sa", options: Mapping[str, Any] | Any | None = None
) -> BoundMinimizer:
    """Bind ``method`` and its (validated) ``options`` into a :class:`BoundMinimizer`."""
    return BoundMinimizer(method=method, options=make_options(method, options))


def build_counts() -> dict[str, int]:
    """What this process has built so far (monotone counters; a tuning trial that only changes
    numbers, weights included, must leave them unchanged after its first step).

    Returns
    -------
    dict
        ``cost_graphs``: compiled costs built (:func:`toolkit.cost.build_count`);
        ``kernels_compiled``: C kernels run through the compiler; ``kernels_loaded``: C kernels
        loaded (compiled or from the disk cache).
    """
    from toolkit.cost import build_count

    from ._compiled import kernel_counts

    return {"cost_graphs": build_count(), **kernel_counts()}

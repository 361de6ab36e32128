"""The optimisation contract shared by the cost (``toolkit.cost``) and every solver (``solvers``).

``toolkit`` defines *what* is minimised and what a result looks like; ``solvers`` defines *how*.
The planner in ``toolkit.planners`` only sees a :class:`Minimizer` callable, so it never imports
``solvers`` (imports flow ``toolkit`` <- ``solvers`` <- ``studies``).

The shape follows ``scipy.optimize``: one result type for every method, with the fields
``x, fun, success, status, message, nit, nfev`` plus the wall time of the solve.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: ``OptimizeResult.status`` codes, shared by every solver.
STATUS_OK = 0  #: the method finished its own schedule / converged
STATUS_BUDGET = 1  #: stopped because the budget ran out (the best point so far is returned)
STATUS_FAILED = 2  #: numerical failure, infeasibility or a solver error; ``x`` is a fallback


@runtime_checkable
class Problem(Protocol):
    """A bounded minimisation problem over a real vector of dimension ``d``.

    The contract every solver relies on:

    * ``bounds`` is a pair ``(lower, upper)`` of arrays of shape ``(d,)`` with
      ``lower <= upper``, all finite.
    * ``evaluate(X)`` takes ``X`` of shape ``(B, d)`` and returns the objective of each row,
      shape ``(B,)``. It must be deterministic. A non-finite value marks an infeasible or
      failed point; solvers treat it as ``+inf`` and never raise because of it.

    Richer problems advertise what else they offer in a ``capabilities`` frozenset (names and
    promises in :data:`CAPABILITIES`; :class:`StructuredProblem` for a compiled cost); a solver
    declares the capabilities it needs and :func:`solvers.minimize` reports a missing one as a
    failure naming it.
    """

    @property
    def bounds(self) -> tuple[FloatArray, FloatArray]: ...

    def evaluate(self, X: FloatArray) -> FloatArray: ...


#: Capabilities a problem can advertise in ``capabilities`` (beyond ``bounds``/``evaluate``) and a
#: solver can require (``solvers.register(..., requires=...)``), with what each one promises.
CAPABILITIES: dict[str, str] = {
    "gradient": "exact derivatives: value_and_grad(x) -> (float, (d,)) or a batch gradient(X)",
    "compiled": (
        "structure_key, compile() -> a compiled cost f(x, p) (CasADi) and parameters() -> p: "
        "every number of the step (weights included) is in p, the structure only in the key"
    ),
    "composite": (
        "compile().pieces(): every term of the compiled cost as a convex outer function of a "
        "smooth inner map (the data of a prox-linear / convex-QP model)"
    ),
    "starts": (
        "start() -> the no-avoidance point; escape(x) -> x turned to the Eq. 19 side of the "
        "flagged obstacles; brake(x) -> x at its lowest speeds; decision_kind -> "
        "'potential-field', 'direct' or 'sequence' (pairs (psi_j, V_j)): the local solvers' "
        "start rule (solvers._start)"
    ),
    "smooth": "smooth_variant(smooth) -> the same problem with smoothed outer functions",
}


def capabilities_of(problem: object) -> frozenset[str]:
    """The capabilities ``problem`` advertises (empty when it declares none)."""
    caps: Any = getattr(problem, "capabilities", frozenset())
    return frozenset(caps)


@runtime_checkable
class CompiledForm(Protocol):
    """What the solvers use of a problem's compiled cost (:class:`toolkit.cost.CompiledCost`).

    * ``key``, ``kind``, ``dim``, ``smooth``: the structure key, the decision's
      parameterisation, its dimension ``d`` and whether the configuration is the smooth
      variant.
    * ``x`` (d, 1), ``p`` (n_p, 1): the CasADi decision and parameter symbols; ``ctx``, ``bk``,
      ``traj``: the context over ``p``, the CasADi backend and the trajectory of ``x``.
    * ``expr()``, ``margin()``, ``pieces()``: ``J(x, p)`` (Eq. 20), the risk margins and the
      terms' convex pieces, as expressions; ``function(name, build)``: an object the solvers
      build once per structure and keep here; ``value_function()`` and
      ``value_grad_function()``: ``J`` and ``(J, dJ/dx)`` as CasADi functions of ``(x, p)``.
    """

    key: Any
    kind: str
    dim: int
    smooth: bool
    x: Any
    p: Any
    ctx: Any
    bk: Any
    traj: Any

    def expr(
        self, *, smooth: bool = False, drop: tuple[str, ...] = (), traj: Any = None
    ) -> Any: ...

    def margin(self, *, smooth: bool = False) -> Any: ...

    def pieces(self) -> list[Any]: ...

    def function(self, name: Hashable, build: Callable[[], Any]) -> Any: ...

    def value_function(self, smooth: bool = False) -> Any: ...

    def value_grad_function(self, smooth: bool = False) -> Any: ...


@runtime_checkable
class StructuredProblem(Problem, Protocol):
    """A problem with a compiled cost (capabilities ``"compiled"``, usually ``"gradient"`` too).

    * ``capabilities``: the names from :data:`CAPABILITIES` it supports.
    * ``structure_key``: hashable; two problems with equal keys share one compiled cost
      (shapes and term choices only, never data or weights).
    * ``compile()``: the compiled cost of the structure (built once per key, then cached);
      a :class:`CompiledForm` (:class:`toolkit.cost.CompiledCost`).
    * ``parameters()``: this problem's parameter vector ``p`` for that compiled cost, shape
      ``(n_p,)``, so that ``compile().value(x, p)`` equals ``evaluate(x[None])[0]``.
    """

    @property
    def capabilities(self) -> frozenset[str]: ...

    @property
    def structure_key(self) -> Any: ...

    def compile(self) -> CompiledForm: ...

    def parameters(self) -> FloatArray: ...


@runtime_checkable
class StartsProblem(Problem, Protocol):
    """A problem with the start points of the local solvers (capability ``"starts"``).

    * ``start()``: the no-avoidance point (zero gains / current heading and speed), ``(d,)``.
    * ``escape(x)``: ``x`` with its heading turned to clear the flagged detection zones on
      their Eq. (19) side (the symmetry break of the collinear case), clipped into the bounds.
    * ``brake(x)``: ``x`` with every commanded speed at its lower bound.
    * ``decision_kind``: what ``x`` is; ``"sequence"`` means pairs ``(psi_j, V_j)``.
    """

    def start(self) -> FloatArray: ...

    def escape(self, x: FloatArray) -> FloatArray: ...

    def brake(self, x: FloatArray) -> FloatArray: ...

    @property
    def decision_kind(self) -> str: ...


@runtime_checkable
class SmoothProblem(Problem, Protocol):
    """A problem with a smoothed variant (capability ``"smooth"``), for gradient solvers."""

    def smooth_variant(self, smooth: bool = True) -> Problem: ...


@dataclass(frozen=True, kw_only=True)
class Budget:
    """Compute budget for one solve. ``None`` means "no limit of this kind".

    Parameters
    ----------
    max_evals : int or None
        Maximum number of objective evaluations (rows passed to ``Problem.evaluate``).
    max_iters : int or None
        Maximum number of iterations, in the solver's own sense (documented per solver).
    max_time_s : float or None
        Wall-clock limit in seconds. Checked between iterations, so it can be overshot by
        one iteration; it breaks bit-reproducibility and is off by default.
    """

    max_evals: int | None = None
    max_iters: int | None = None
    max_time_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("max_evals", "max_iters"):
            v = getattr(self, name)
            if v is not None and (not isinstance(v, int) or isinstance(v, bool) or v < 1):
                raise ValueError(f"Budget.{name}: must be a positive integer or None, got {v!r}")
        t = self.max_time_s
        if t is not None and not (isinstance(t, int | float) and math.isfinite(t) and t > 0):
            raise ValueError(f"Budget.max_time_s: must be a positive finite number, got {t!r}")


@dataclass(frozen=True, kw_only=True)
class OptimizeResult:
    """Result of one solve; the same type for every method (cf. ``scipy.optimize``).

    Attributes
    ----------
    x : ndarray, shape (d,)
        Best point found (inside the bounds). On failure, the fallback point.
    fun : float
        Objective at ``x`` (``inf`` if nothing finite was found).
    success : bool
        True when ``x`` is a usable, finite solution.
    status : int
        ``STATUS_OK``, ``STATUS_BUDGET`` or ``STATUS_FAILED``.
    message : str
        Human-readable reason for stopping.
    nit : int
        Iterations performed (solver-specific meaning, documented per solver).
    nfev : int
        Objective evaluations performed.
    wall_time_s : float
        Wall time of the solve, seconds (excluded from any determinism check).
    method : str
        Registered name of the solver that produced this result.
    extra : dict
        Solver-specific statistics (e.g. acceptance rate, IPOPT return status).
    """

    x: FloatArray
    fun: float
    success: bool
    status: int
    message: str
    nit: int
    nfev: int
    wall_time_s: float = 0.0
    method: str = ""
    extra: dict[str, Any] = field(default_factory=dict)


class Minimizer(Protocol):
    """What a planner needs from a solver: ``minimize(problem, x0, budget=..., rng=...)``."""

    def __call__(
        self,
        problem: Problem,
        x0: FloatArray,
        *,
        budget: Budget | None = None,
        rng: np.random.Generator | None = None,
    ) -> OptimizeResult: ...

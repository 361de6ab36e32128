"""Parametric CasADi graphs of the SAPF cost (Eq. 20-22), built once per problem *structure*.

The planner builds a new :class:`toolkit.cost.AvoidanceProblem` at every step, and that
problem's own :meth:`~toolkit.cost.AvoidanceProblem.symbolic` graph is rebuilt with the step's
numbers baked in (tens of milliseconds for an ``N = 20`` horizon). The solvers in this package
that work on CasADi graphs (``gradient``, ``mpc``, ``qp``) instead build the graph **once per
structure** with every per-step number as a CasADi *parameter*, and only pass new parameter
values at each step.

How, using only the cost's public API (``toolkit.cost``):

* The problem exposes ``context`` (:class:`toolkit.cost.CostContext`), ``cost``
  (:class:`~toolkit.cost.CostConfig`) and ``decision`` (:class:`~toolkit.cost.DecisionConfig`).
* :func:`structure_of` splits the context's fields into *structural* ones (``m``, ``n``,
  ``dt``, ``params``, ``substeps``, which fix the graph, plus the shape and ``None``-ness of
  every array) and *data* (every other number: AUV state, zone centres, radii, masks,
  target, field-of-view window, potential-field vectors). The split is generic over the
  fields of ``CostContext``, so a field added to the context later is parameterised too.
* :class:`ParametricGraph` builds a ``CostContext`` whose data fields are CasADi symbols and
  runs the cost's own parameterisation (``toolkit.cost.PARAMETERISATIONS``) and terms
  (``toolkit.cost.total_cost``) on it: the graph is the *same* term code as ``evaluate`` and
  ``symbolic``; ``tests/cost/test_same_cost.py`` proves it at random points and with data from
  one problem evaluated on the graph built from another.

The risk zones' margin ``R_ij - l_ij`` (the MPC's constraints, the QP's half-planes) is the
cost's own ``toolkit.cost.risk_margin``. One piece is re-stated here because the cost does not
expose it: :func:`composite_pieces`, each term as a convex outer function of a smooth inner map
(the data the QP linearises). It is checked against the cost's terms in the tests and, at run
time, by the QP at every warm start; the cost could expose it directly
(``docs/optimisers.md``).
"""

from __future__ import annotations

import dataclasses
from collections import OrderedDict
from collections.abc import Hashable
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np

from toolkit.optim import FloatArray, Problem

#: Context fields that fix the graph's structure (everything else is data).
STRUCTURAL_FIELDS = ("m", "n", "dt", "params", "substeps")
#: Graphs kept per process (least recently used evicted).
_CACHE_SIZE = 16

_GRAPHS: OrderedDict[Hashable, ParametricGraph] = OrderedDict()


class NotParametric(ValueError):
    """The problem does not expose ``context``/``cost``/``decision`` (not an AvoidanceProblem)."""


@dataclass(frozen=True)
class DataField:
    """One data field of the context: name, numpy shape, slice into the parameter vector."""

    name: str
    shape: tuple[int, ...]
    start: int
    size: int
    scalar: bool


@dataclass(frozen=True)
class Structure:
    """What fixes a parametric graph; hashable, used as the cache key.

    Attributes
    ----------
    key : tuple
        Kind, structural context fields, layout of the data fields, cost and decision
        configurations (frozen pydantic models: hashed and compared by value).
    fields : tuple of DataField
        Data layout of the parameter vector.
    n_p : int
        Length of the parameter vector.
    """

    key: tuple[Any, ...]
    fields: tuple[DataField, ...]
    n_p: int

    def __hash__(self) -> int:
        return hash(self.key)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Structure) and self.key == other.key


def is_parametric(problem: Problem) -> bool:
    """True when ``problem`` exposes ``context``, ``cost`` and ``decision`` (AvoidanceProblem)."""
    return all(hasattr(problem, a) for a in ("context", "cost", "decision"))


def structure_of(problem: Problem) -> Structure:
    """The :class:`Structure` of an avoidance problem.

    Raises
    ------
    NotParametric
        If the problem does not expose ``context``, ``cost`` and ``decision``.
    """
    if not is_parametric(problem):
        raise NotParametric(
            f"problem: {type(problem).__name__} does not expose context/cost/decision "
            "(a toolkit.cost.AvoidanceProblem is needed)"
        )
    ctx = problem.context  # type: ignore[attr-defined]
    cost = problem.cost  # type: ignore[attr-defined]
    decision = problem.decision  # type: ignore[attr-defined]
    # The data fields' names and shapes, read without converting arrays (np.shape of a float
    # is (), of a list its array shape).
    ctx_type: Any = type(ctx)
    names = _data_field_names(ctx_type)
    sig = tuple(
        None if (v := getattr(ctx, name)) is None
        else v.shape if isinstance(v, np.ndarray) else np.shape(v)
        for name in names
    )  # fmt: skip
    layout_key = (type(ctx), sig)
    cached = _LAYOUTS.get(layout_key)
    if cached is None:
        fields: list[DataField] = []
        none_fields: list[str] = []
        start = 0
        for name, shape in zip(names, sig, strict=True):
            if shape is None:
                none_fields.append(name)
                continue
            size = int(np.prod(shape, dtype=int))
            fields.append(DataField(name, tuple(shape), start, size, len(shape) == 0))
            start += size
        cached = (tuple(fields), tuple(none_fields), start,
                  tuple((d.name, d.shape) for d in fields))  # fmt: skip
        _LAYOUTS[layout_key] = cached
    layout, none_fields_t, n_p, shapes = cached
    struct = tuple(getattr(ctx, n) for n in STRUCTURAL_FIELDS)
    key = (type(ctx).__qualname__, decision.kind, struct, shapes, none_fields_t, cost, decision)
    return Structure(key=key, fields=layout, n_p=n_p)


#: Data layouts by (context type, field shapes): structure_of runs once per planner step.
_LAYOUTS: dict[Any, tuple[Any, ...]] = {}


@cache
def _data_field_names(ctx_type: Any) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(ctx_type) if f.name not in STRUCTURAL_FIELDS)


def pack_parameters(problem: Problem, structure: Structure) -> FloatArray:
    """The parameter vector of ``problem`` in the layout of ``structure``, shape ``(n_p,)``.

    Arrays are stored column-major (CasADi's order), so that ``reshape`` of the symbol slice
    recovers the numpy array.
    """
    ctx = problem.context  # type: ignore[attr-defined]
    p = np.empty(structure.n_p)
    for f in structure.fields:
        v = getattr(ctx, f.name)
        if f.scalar:  # stored as a float, as np.asarray(v, dtype=float) would (no array made)
            p[f.start] = v
        else:
            p[f.start : f.start + f.size] = np.asarray(v, dtype=float).ravel(order="F")
    return p


def _parametric_backend() -> Any:
    """The cost's CasADi backend, with a ``matmul`` that accepts a symbolic right operand."""
    import casadi as ca

    from toolkit.cost import CasadiSingle

    class ParametricCasadi(CasadiSingle):
        name = "casadi-parametric"

        @staticmethod
        def matmul(a: Any, b: Any) -> Any:
            if isinstance(b, ca.SX | ca.MX | ca.DM):
                return ca.mtimes(a, b)
            return ca.mtimes(a, ca.DM(np.asarray(b, dtype=float)))

    return ParametricCasadi()


class ParametricGraph:
    """The cost of one structure as CasADi SX expressions of ``(x, p)``.

    Attributes
    ----------
    structure : Structure
    x : casadi.SX, shape (d, 1)
        Decision symbol.
    p : casadi.SX, shape (n_p, 1)
        Per-step data symbol (:func:`pack_parameters`).
    ctx : CostContext
        A context whose data fields are slices of ``p``.
    traj : Trajectory
        The parameterisation's trajectory of ``x`` (CasADi layout).
    """

    def __init__(self, problem: Problem, structure: Structure) -> None:
        import casadi as ca

        from toolkit.cost import PARAMETERISATIONS

        self.structure = structure
        ctx0 = problem.context  # type: ignore[attr-defined]
        self.cost_config = problem.cost  # type: ignore[attr-defined]
        self.decision = problem.decision  # type: ignore[attr-defined]
        self.bk = _parametric_backend()
        d = int(np.asarray(problem.bounds[0]).shape[0])
        self.dim = d
        self.x = ca.SX.sym("x", d)
        self.p = ca.SX.sym("p", structure.n_p)
        values: dict[str, Any] = {n: getattr(ctx0, n) for n in STRUCTURAL_FIELDS}
        for fld in dataclasses.fields(ctx0):
            if fld.name not in values:
                values[fld.name] = None
        for df in structure.fields:
            sl = self.p[df.start : df.start + df.size]
            if df.scalar or len(df.shape) == 1:
                values[df.name] = sl
            else:
                values[df.name] = ca.reshape(sl, df.shape[0], df.shape[1])
        self.ctx = type(ctx0)(**values)
        self.param = PARAMETERISATIONS[self.decision.kind]
        self.traj = self.param.predict(self.bk, self.x.T, self.ctx)
        self._fns: dict[Hashable, Any] = {}

    # -- expressions ---------------------------------------------------------------------------
    def cost_expr(self, cost: Any | None = None, *, drop: tuple[str, ...] = ()) -> Any:
        """``J(x, p)`` for ``cost`` (default: the problem's), without the terms in ``drop``."""
        import casadi as ca

        from toolkit.cost import resolve_terms, total_cost

        cfg = self.cost_config if cost is None else cost
        terms = [t for t in resolve_terms(cfg, self.ctx) if t[0] not in drop]
        J = total_cost(self.bk, self.traj, self.ctx, cfg, terms)
        return ca.SX(J) if not isinstance(J, ca.SX) else J

    def margin_expr(self, cost: Any | None = None) -> Any:
        """``R_ij - l_ij`` of the risk term, SX ``(M, N)`` (``toolkit.cost.risk_margin``)."""
        from toolkit.cost import risk_margin

        cfg = self.cost_config if cost is None else cost
        return risk_margin(self.bk, self.traj, self.ctx, cfg)

    # -- compiled functions --------------------------------------------------------------------
    def function(self, name: Hashable, build: Any) -> Any:
        """A cached CasADi object built by ``build()`` under ``name``."""
        fn = self._fns.get(name)
        if fn is None:
            fn = build()
            self._fns[name] = fn
        return fn

    def value_grad(self, smooth: bool) -> FastFunction:
        """``(x, p) -> [J (1,), dJ/dx (d,)]`` of the cost, or of its smooth variant."""
        import casadi as ca

        def build() -> Any:
            cfg = self.cost_config.smoothed(smooth) if smooth else self.cost_config
            J = self.cost_expr(cfg)
            grad = ca.densify(ca.gradient(J, self.x))
            return FastFunction(ca.Function("J_grad", [self.x, self.p], [J, grad]))

        return self.function(("value_grad", smooth), build)

    def value(self, smooth: bool = False) -> FastFunction:
        """``(x, p) -> [J (1,)]``."""
        import casadi as ca

        def build() -> Any:
            cfg = self.cost_config.smoothed(smooth) if smooth else self.cost_config
            return FastFunction(ca.Function("J", [self.x, self.p], [self.cost_expr(cfg)]))

        return self.function(("value", smooth), build)


def graph_for(problem: Problem) -> tuple[ParametricGraph, FloatArray]:
    """The cached :class:`ParametricGraph` of ``problem``'s structure and its parameter vector.

    Raises
    ------
    NotParametric
        If ``problem`` is not an avoidance problem.
    """
    s = structure_of(problem)
    g = _GRAPHS.get(s.key)
    if g is None:
        g = ParametricGraph(problem, s)
        _GRAPHS[s.key] = g
        while len(_GRAPHS) > _CACHE_SIZE:
            _GRAPHS.popitem(last=False)
    else:
        _GRAPHS.move_to_end(s.key)
    return g, pack_parameters(problem, s)


class FastFunction:
    """Low-overhead numeric calls of a ``casadi.Function`` through its buffer interface.

    ``f(a0, a1, ...)`` copies each argument into a preallocated input buffer, evaluates, and
    returns copies of the outputs' nonzeros as flat arrays (a sparse output gives its
    nonzeros in CasADi's column-major order). About 10x less overhead than ``Function.__call__``
    (a few microseconds instead of tens), which matters at ~100 calls per planner step.
    Not re-entrant: one call at a time per instance.
    """

    def __init__(self, fn: Any) -> None:
        self.function = fn
        self._buf, self._eval = fn.buffer()
        self._args = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self._res = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i, a in enumerate(self._args):
            self._buf.set_arg(i, memoryview(a))  # type: ignore[arg-type]
        for i, r in enumerate(self._res):
            self._buf.set_res(i, memoryview(r))  # type: ignore[arg-type]

    def __call__(self, *args: Any) -> list[FloatArray]:
        return [r.copy() for r in self.views(*args)]

    def views(self, *args: Any) -> list[FloatArray]:
        """Like calling, but the outputs are the instance's own buffers (no copies): valid
        only until the next call, for callers that consume them at once."""
        for buf, a in zip(self._args, args, strict=True):
            buf[:] = a.reshape(-1) if isinstance(a, np.ndarray) else np.ravel(a)
        self._eval()
        return self._res


def clear_cache() -> None:
    """Forget every cached graph (tests use it to measure build costs)."""
    _GRAPHS.clear()


# --- the QP's view of the cost (checked against toolkit.cost.terms in the tests) -----------------


#: Convex outer function of each term's inner map, by the term's penalty kind.
_BASE = {"abs": "abs", "smooth-abs": "abs", "hinge": "hinge", "smooth-hinge": "hinge"}
#: Terms :func:`composite_pieces` knows how to split.
COMPOSITE_TERMS = frozenset({"risk", "heading", "speed", "goal", "fov"})


@dataclass(frozen=True)
class Piece:
    """One term as ``weight * outer(inner - offset)`` summed over its entries.

    Attributes
    ----------
    name : str
        Term name.
    inner : casadi.SX, shape (k, 1)
        Smooth (almost everywhere) inner map of ``(x, p)``.
    outer : {"abs", "hinge", "linear", "hinge-abs"}
        ``|z|``, ``max(z, 0)``, ``z``, or ``max(|z| - offset, 0)``.
    weight : casadi.SX, shape (k, 1)
        Weight per entry (term weight times the mask).
    offset : casadi.SX, shape (k, 1)
        Offset of ``"hinge-abs"`` (zero otherwise).
    """

    name: str
    inner: Any
    outer: str
    weight: Any
    offset: Any


def composite_pieces(graph: ParametricGraph) -> list[Piece]:
    """The problem's cost as a sum of convex outer functions of smooth inner maps.

    With the non-smooth penalties (``abs``, ``hinge``) this is exactly the cost (the
    recomposition is tested); a ``smooth`` configuration is modelled by its non-smooth base
    (``smooth-abs`` -> ``abs``, ``smooth-hinge`` -> ``hinge``). The goal distance is smooth away
    from zero and enters linearly.

    Raises
    ------
    ValueError
        If the cost has an active term without a convex model here.
    """
    import casadi as ca

    from toolkit.cost import resolve_terms
    from toolkit.ops import wrap_angle

    cfg = graph.cost_config
    ctx = graph.ctx
    traj = graph.traj
    xp = graph.bk.xp
    pieces: list[Piece] = []
    for name, w, _ in resolve_terms(cfg, ctx):
        if name not in COMPOSITE_TERMS:
            raise ValueError(f"composite_pieces: no convex model for cost term {name!r}")
        if name == "risk":
            inner = ca.vec(graph.margin_expr())
            k = inner.shape[0]
            weight = w * (ca.vec(ctx.mask) if ctx.mask is not None else ca.SX.ones(k))
            pieces.append(Piece(name, inner, _BASE[cfg.effective_phi], weight, ca.SX.zeros(k)))
        elif name in ("heading", "speed"):
            cmds = traj.psi_c if name == "heading" else traj.v_c
            prev: Any = ctx.psi0 if name == "heading" else ctx.v0
            parts = []
            for c in cmds:
                parts.append(wrap_angle(xp, c - prev) if name == "heading" else c - prev)
                prev = c
            inner = ca.vertcat(*parts)
            k = inner.shape[0]
            outer = _BASE[cfg.effective_change]
            pieces.append(Piece(name, inner, outer, w * ca.SX.ones(k), ca.SX.zeros(k)))
        elif name == "goal":
            dx = graph.bk.last(traj.px) - ctx.target_xn
            dy = graph.bk.last(traj.py) - ctx.target_yn
            eps2 = cfg.smooth_eps**2 if cfg.smooth else 0.0
            inner = ca.vertcat(xp.sqrt(dx * dx + dy * dy + eps2))
            pieces.append(Piece(name, inner, "linear", w * ca.SX.ones(1), ca.SX.zeros(1)))
        else:  # fov: the first command only (the window is the next step's)
            inner = ca.vertcat(wrap_angle(xp, traj.psi_c[0] - ctx.fov_centre))
            off = ctx.fov_half * ca.SX.ones(1)
            pieces.append(Piece(name, inner, "hinge-abs", w * ca.SX.ones(1), off))
    return pieces


def recompose(outer: str, z: FloatArray, weight: FloatArray, offset: FloatArray) -> float:
    """``sum weight * outer(z)`` for one piece evaluated numerically (for tests and the QP)."""
    if outer == "abs":
        v = np.abs(z)
    elif outer == "hinge":
        v = np.maximum(z, 0.0)
    elif outer == "linear":
        v = z
    elif outer == "hinge-abs":
        v = np.maximum(np.abs(z) - offset, 0.0)
    else:
        raise ValueError(f"recompose: unknown outer function {outer!r}")
    return float(np.dot(weight, v))

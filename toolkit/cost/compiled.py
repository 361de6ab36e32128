"""The cost's compiled form: one CasADi function ``J(x, p)`` per problem *structure*.

:meth:`toolkit.cost.AvoidanceProblem.compile` returns a :class:`CompiledCost`: the cost's own
parameterisation (:mod:`toolkit.cost.parameterisation`) and terms (:mod:`toolkit.cost.terms`)
run on a :class:`~toolkit.cost.context.CostContext` whose data fields are slices of a CasADi
parameter ``p``. Everything that is a number of the step or of the configuration is in ``p``:

* the context's data fields (every field not marked :data:`~toolkit.cost.context.STRUCTURE`:
  AUV state, zone centres and radii, the ``d1`` of Eq. 21, the mask, target, field-of-view
  window, potential-field vectors), arrays raveled in C order, then the scalars;
* the vehicle's ``cruise_speed``, ``max_speed`` (the rollout's speed clip) and ``fov``
  (:data:`VEHICLE_DATA`);
* the weights of the active terms, then ``smooth_eps`` and ``softplus_beta``.

The **structure key** (:attr:`toolkit.cost.AvoidanceProblem.structure_key`) holds only what
changes the graph: the parameterisation, the sizes and prediction model of the context (its
``STRUCTURE`` fields; of the vehicle parameters only the lags ``tau_v``, ``tau_psi`` and the
yaw-rate limit, :data:`VEHICLE_STRUCTURE`), the term choices (penalties, clearance, smooth) and
which terms are active. A tuning trial that changes weights (or anything outside the cost), and
the encounters of a family, whose AUVs differ in cruise and top speed only, therefore reuse the
compiled cost and every function and kernel built from it; :func:`build_count` counts the
graphs built in this process.

Every solver form is derived here from the same terms: the value and its derivatives
(:meth:`CompiledCost.expr`), the risk margins (:meth:`CompiledCost.margin`, the MPC's
constraints) and the convex model of the QP (:meth:`CompiledCost.pieces`: each term's inner
map with its outer function's convex base).
"""

from __future__ import annotations

import dataclasses
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from toolkit.cost.backend import CasadiSingle
from toolkit.cost.config import CostConfig
from toolkit.cost.context import CostContext
from toolkit.cost.parameterisation import PARAMETERISATIONS, Trajectory
from toolkit.cost.terms import Settings, Term, convex_outer, total_cost
from toolkit.vehicle import VehicleParams

if TYPE_CHECKING:
    from toolkit.optim import CompiledForm

__all__ = [
    "VEHICLE_DATA",
    "VEHICLE_STRUCTURE",
    "CompiledCost",
    "GraphVehicle",
    "ParameterLayout",
    "Piece",
    "build_count",
    "clear_cache",
    "compiled_cost",
    "structure_key",
]

#: Compiled costs kept per process (least recently used evicted).
_CACHE_SIZE = 32
_COSTS: OrderedDict[Hashable, CompiledCost] = OrderedDict()
_LOCK = threading.Lock()
_BUILDS = [0]


def build_count() -> int:
    """Compiled costs (CasADi graphs) built in this process so far (monotone)."""
    return _BUILDS[0]


#: The :class:`~toolkit.vehicle.VehicleParams` that fix the graph: the Eq. (1) rollout's lags
#: and yaw-rate limit (the speed lag's decay ``exp(-t / tau_v)`` at the quadrature nodes is one
#: of the graph's constant tables, computed when it is built).
VEHICLE_STRUCTURE = ("tau_v", "tau_psi", "max_yaw_rate")
#: The vehicle parameters that are numbers of ``p``: the rollout's speed clip ``max_speed``, and
#: ``cruise_speed`` and ``fov`` for a term that reads them (the stock terms do not: the Eq. 3
#: window is context data, computed from ``fov`` by ``build_context``).
VEHICLE_DATA = ("cruise_speed", "max_speed", "fov")


@dataclass(frozen=True)
class GraphVehicle:
    """The vehicle parameters as the compiled cost reads them: the structure's lags as numbers
    (:data:`VEHICLE_STRUCTURE`), the others slices of ``p`` (:data:`VEHICLE_DATA`)."""

    cruise_speed: Any
    max_speed: Any
    tau_v: float
    tau_psi: float
    max_yaw_rate: float
    fov: Any


def _structure_value(v: Any) -> Any:
    """A structural field's value in the key (vehicle parameters: :data:`VEHICLE_STRUCTURE`)."""
    if isinstance(v, VehicleParams):
        return ("vehicle", *(getattr(v, n) for n in VEHICLE_STRUCTURE))
    return v


_FIELDS: dict[Any, tuple[tuple[str, ...], tuple[str, ...]]] = {}


def _fields(ctx_type: Any) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """``(structural, data)`` field names of a context dataclass (cached per class)."""
    got = _FIELDS.get(ctx_type)
    if got is None:
        structural: list[str] = []
        data: list[str] = []
        for f in dataclasses.fields(ctx_type):
            (structural if f.metadata.get("structure") else data).append(f.name)
        got = _FIELDS[ctx_type] = (tuple(structural), tuple(data))
    return got


def structure_key(kind: str, ctx: CostContext, cfg: CostConfig, terms: list[Term]) -> tuple:
    """The structure key of a problem: shapes, prediction model and term choices, no data.

    ``(kind, type, structural field values, (name, shape or None) of each data field, term
    choices, active term names)``.
    """
    structural, data = _fields(type(ctx))
    shapes = []
    for name in data:
        v = getattr(ctx, name)
        if type(v) is np.ndarray:  # np.shape's dispatch costs more than the attribute
            shapes.append(v.shape)
        else:
            shapes.append(None if v is None else () if type(v) is float else np.shape(v))
    return (
        kind,
        type(ctx).__qualname__,
        tuple(_structure_value(getattr(ctx, n)) for n in structural),
        tuple(shapes),
        Settings.choices(cfg),
        tuple(t.name for t in terms),
    )


@dataclass(frozen=True)
class ParameterLayout:
    """Where each number sits in ``p``.

    Attributes
    ----------
    arrays : tuple of (name, shape)
        Array data fields, each raveled in C order, in this order, from index 0.
    scalars : tuple of str
        Scalar data fields, after the arrays.
    vehicle : tuple of str
        ``(field, name)`` of each vehicle parameter in ``p`` (:data:`VEHICLE_DATA` of the
        context's :class:`~toolkit.vehicle.VehicleParams` field), after the scalars.
    weights : tuple of str
        Weights of the active terms, after the vehicle; then ``smooth_eps``, ``softplus_beta``.
    n_p : int
        Length of ``p``.
    """

    arrays: tuple[tuple[str, tuple[int, ...]], ...]
    scalars: tuple[str, ...]
    weights: tuple[str, ...]
    n_p: int
    vehicle: tuple[tuple[str, str], ...] = ()

    @classmethod
    def of(cls, ctx: CostContext, terms: list[Term]) -> ParameterLayout:
        structural, data = _fields(type(ctx))
        arrays, scalars = [], []
        for name in data:
            v = getattr(ctx, name)
            if v is None:
                continue
            shape = np.shape(v)
            if shape == ():
                scalars.append(name)
            else:
                arrays.append((name, tuple(int(s) for s in shape)))
        vehicle = tuple(
            (name, n)
            for name in structural
            if isinstance(getattr(ctx, name), VehicleParams)
            for n in VEHICLE_DATA
        )
        n_p = (
            sum(int(np.prod(s, dtype=int)) for _, s in arrays)
            + len(scalars)
            + len(vehicle)
            + len(terms)
            + 2
        )
        return cls(tuple(arrays), tuple(scalars), tuple(t.name for t in terms), n_p, vehicle)

    def pack(self, ctx: CostContext, cfg: CostConfig) -> np.ndarray:
        """``p`` of a context and a configuration, shape ``(n_p,)``, float64."""
        parts = [
            np.asarray(getattr(ctx, name), dtype=np.float64).ravel() for name, _ in self.arrays
        ]
        tail = [getattr(ctx, name) for name in self.scalars]
        tail += [getattr(getattr(ctx, f), n) for f, n in self.vehicle]
        w = cfg.weights
        tail += [getattr(w, name) for name in self.weights]
        tail += [cfg.smooth_eps, cfg.softplus_beta]
        parts.append(np.array(tail, dtype=np.float64))
        out = np.concatenate(parts)
        if out.shape != (self.n_p,):
            raise ValueError(f"ParameterLayout.pack: {out.shape[0]} numbers for n_p={self.n_p}")
        return out

    def context(self, ctx: CostContext, p: Any) -> tuple[CostContext, dict[str, Any], Any, Any]:
        """A context like ``ctx`` whose data are slices of the symbol ``p`` (structure fields
        kept; vehicle parameters a :class:`GraphVehicle`), and the weights, ``eps``, ``beta``."""
        data, weights, eps, beta = self.unpack(p)
        structural, data_names = _fields(type(ctx))
        values: dict[str, Any] = {n: getattr(ctx, n) for n in structural}
        for f in dict.fromkeys(f for f, _ in self.vehicle):
            real = getattr(ctx, f)
            values[f] = GraphVehicle(
                **{n: getattr(real, n) for n in VEHICLE_STRUCTURE},
                **{n: data[f"{f}.{n}"] for g, n in self.vehicle if g == f},
            )
        values.update({n: data.get(n) for n in data_names})
        return type(ctx)(**values), weights, eps, beta

    def unpack(self, p: Any) -> tuple[dict[str, Any], dict[str, Any], Any, Any]:
        """The symbolic data fields (vehicle parameters as ``"field.name"``), weights, ``eps``
        and ``beta`` as slices of ``p``."""
        import casadi as ca

        fields: dict[str, Any] = {}
        k = 0
        for name, shape in self.arrays:
            size = int(np.prod(shape, dtype=int))
            sl = p[k : k + size]
            if len(shape) == 1:
                fields[name] = sl
            else:  # C order: rows of the numpy array are consecutive
                fields[name] = ca.reshape(sl, shape[1], shape[0]).T
            k += size
        for name in self.scalars:
            fields[name] = p[k]
            k += 1
        for f, name in self.vehicle:
            fields[f"{f}.{name}"] = p[k]
            k += 1
        weights = {}
        for name in self.weights:
            weights[name] = p[k]
            k += 1
        return fields, weights, p[k], p[k + 1]


@dataclass(frozen=True)
class Piece:
    """One term as ``sum_e weight_e * outer(inner_e; offset_e)`` (the QP's convex model).

    Attributes
    ----------
    name : str
        Term name.
    inner : casadi.SX, shape (k, 1)
        The term's inner map of ``(x, p)`` (smooth almost everywhere).
    outer : {"abs", "hinge", "linear", "hinge-abs"}
        The convex base of the term's outer function (:func:`toolkit.cost.convex_outer`).
    weight : casadi.SX, shape (k, 1)
        Weight per entry: the term weight times the entry weight (mask).
    offset : casadi.SX, shape (k, 1)
        Offset of the outer function (zero where it has none).
    """

    name: str
    inner: Any
    outer: str
    weight: Any
    offset: Any


class CompiledCost:
    """The cost of one structure as CasADi SX expressions of ``(x, p)``.

    Built by :func:`compiled_cost` (once per structure key); every number of the step, the
    weights included, is a parameter (module docstring).

    Attributes
    ----------
    key : tuple
        The structure key.
    layout : ParameterLayout
    dim : int
        Decision dimension ``d``.
    kind : str
        Parameterisation name.
    smooth : bool
        Whether the configuration itself is the smooth variant.
    x : casadi.SX, shape (d, 1)
        Decision symbol.
    p : casadi.SX, shape (n_p, 1)
        Parameter symbol.
    ctx : CostContext
        A context whose data fields are slices of ``p``.
    bk : CasadiSingle
        The backend the terms run on.
    traj : Trajectory
        The parameterisation's trajectory of ``x``.
    terms : tuple of Term
        The active terms.
    """

    def __init__(
        self, key: tuple, kind: str, ctx: CostContext, cfg: CostConfig, terms: list[Term]
    ) -> None:
        import casadi as ca

        self.key = key
        self.kind = kind
        self.terms = tuple(terms)
        self.layout = ParameterLayout.of(ctx, terms)
        # Only the choices of cfg are kept (its numbers are parameters).
        self._choices = CostConfig(
            phi=cfg.phi, change=cfg.change, clearance=cfg.clearance, smooth=cfg.smooth
        )
        self.smooth = bool(cfg.smooth)
        self.param = PARAMETERISATIONS[kind]
        self.dim = int(self.param.dim(ctx))
        self.x = ca.SX.sym("x", self.dim)
        self.p = ca.SX.sym("p", self.layout.n_p)
        self.ctx, self.weights, self.eps, self.beta = self.layout.context(ctx, self.p)
        self.bk = CasadiSingle()
        self.traj = self.param.predict(self.bk, self.x.T, self.ctx)
        self._fns: dict[Hashable, Any] = {}
        self._fn_lock = threading.RLock()  # builds nest (a FastFunction of value_function)
        _BUILDS[0] += 1

    def settings(self, smooth: bool = False) -> Settings:
        """The term settings (``smooth``: of the smooth variant), numbers symbolic."""
        cfg = self._choices.smoothed(True) if smooth else self._choices
        return Settings.of(cfg, eps=self.eps, beta=self.beta)

    # -- expressions -------------------------------------------------------------------------
    def expr(
        self, *, smooth: bool = False, drop: tuple[str, ...] = (), traj: Trajectory | None = None
    ) -> Any:
        """``J(x, p)`` (SX 1 x 1): of the smooth variant when ``smooth``, without the terms in
        ``drop``, along ``traj`` instead of the parameterisation's trajectory if given."""
        import casadi as ca

        terms = [t for t in self.terms if t.name not in drop]
        J = total_cost(
            self.bk, self.traj if traj is None else traj, self.ctx, self.settings(smooth),
            terms, self.weights,
        )  # fmt: skip
        return J if isinstance(J, ca.SX) else ca.SX(J)

    def margin(self, *, smooth: bool = False) -> Any:
        """``R_ij - l_ij``, the risk term's inner map, SX ``(M, N)``."""
        from toolkit.cost.terms import TERMS

        return TERMS["risk"].inner(self.bk, self.traj, self.ctx, self.settings(smooth))

    def pieces(self) -> list[Piece]:
        """Every active term as a :class:`Piece`: its inner map and its outer function's convex
        base (a ``smooth`` configuration is modelled by its non-smooth base). With non-smooth
        penalties ``sum_pieces sum_e weight * outer(inner; offset)`` is exactly the cost."""
        import casadi as ca

        s = self.settings()
        out = []
        for t in self.terms:
            inner = ca.vec(ca.SX(t.inner(self.bk, self.traj, self.ctx, s)))
            k = int(inner.shape[0])
            m = t.entry_weight(self.ctx)
            ones = ca.SX.ones(k)
            weight = self.weights[t.name] * (ones if m is None else ca.vec(m))
            off = t.offset(self.ctx)
            offset = ca.SX.zeros(k) if off is None else off * ones
            out.append(Piece(t.name, inner, convex_outer(t.outer(s)), weight, offset))
        return out

    # -- functions ---------------------------------------------------------------------------
    def function(self, name: Hashable, build: Callable[[], Any]) -> Any:
        """A cached object built by ``build()`` under ``name`` (solvers keep their NLPs, QP
        layouts and kernels of this structure here)."""
        fn = self._fns.get(name)
        if fn is None:
            with self._fn_lock:
                fn = self._fns.get(name)
                if fn is None:
                    fn = build()
                    self._fns[name] = fn
        return fn

    def value_function(self, smooth: bool = False) -> Any:
        """``casadi.Function`` ``(x, p) -> J``."""
        import casadi as ca

        return self.function(
            ("value", smooth),
            lambda: ca.Function("J", [self.x, self.p], [self.expr(smooth=smooth)]),
        )

    def value_grad_function(self, smooth: bool = False) -> Any:
        """``casadi.Function`` ``(x, p) -> (J, dJ/dx (d,))`` (exact, by CasADi AD)."""
        import casadi as ca

        def build() -> Any:
            J = self.expr(smooth=smooth)
            g = ca.densify(ca.gradient(J, self.x))
            return ca.Function("J_grad", [self.x, self.p], [J, g], ["x", "p"], ["J", "g"])

        return self.function(("value_grad", smooth), build)


def compiled_cost(
    key: tuple, kind: str, ctx: CostContext, cfg: CostConfig, terms: list[Term]
) -> CompiledCost:
    """The :class:`CompiledCost` of ``key`` (built from this problem on a cache miss)."""
    with _LOCK:
        c = _COSTS.get(key)
        if c is not None:
            _COSTS.move_to_end(key)
        else:
            c = CompiledCost(key, kind, ctx, cfg, terms)
            _COSTS[key] = c
            while len(_COSTS) > _CACHE_SIZE:
                _COSTS.popitem(last=False)
        return c


def clear_cache() -> None:
    """Forget every compiled cost of this process (tests use it to count builds)."""
    with _LOCK:
        _COSTS.clear()


if TYPE_CHECKING:  # a CompiledCost is what the solvers use: mypy checks it here

    def _is_compiled_form(c: CompiledCost) -> CompiledForm:
        return c

"""The avoidance problem of one planner step: Eq. (22), ``min J`` over a bounded decision.

:class:`AvoidanceProblem` satisfies :class:`toolkit.optim.StructuredProblem`: ``bounds`` and
a batched numpy ``evaluate`` (for population solvers), and its compiled form
(:meth:`AvoidanceProblem.compile`, a CasADi function ``J(x, p)`` of the *same* terms, built once
per :attr:`~AvoidanceProblem.structure_key` with this step's numbers in
:meth:`~AvoidanceProblem.parameters`), from which exact derivatives
(:meth:`AvoidanceProblem.value_and_grad`), the MPC's NLPs and the QP's convex model are derived.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from toolkit.collision.scd import ScdResult
from toolkit.cost.backend import NumpyBatch
from toolkit.cost.compiled import CompiledCost, compiled_cost, structure_key
from toolkit.cost.config import CostConfig, DecisionConfig
from toolkit.cost.context import CostContext, build_context
from toolkit.cost.parameterisation import PARAMETERISATIONS, Trajectory
from toolkit.cost.terms import Settings, resolve_terms, term_value, total_cost
from toolkit.optim import FloatArray
from toolkit.vehicle import VehicleParams, VehicleState

__all__ = ["AvoidanceProblem", "build_problem"]

_NUMPY = NumpyBatch()


class _CommandsOnly(NumpyBatch):
    """:class:`NumpyBatch` whose rollout returns zeros: a parameterisation's commands
    (``Trajectory.psi_c`` / ``v_c``) never depend on the predicted states, so the command of a
    decision is read without integrating Eq. (1)."""

    @staticmethod
    def rollout(
        x: Any, y: Any, psi: Any, v: Any, psi_c: Any, v_c: Any, *,
        dt: float, n_steps: int, params: VehicleParams, substeps: int,
    ) -> tuple[Any, Any, Any, Any]:  # fmt: skip
        del x, y, psi, v, v_c, dt, params, substeps
        zeros = np.zeros((n_steps, np.shape(psi_c)[-1]))
        return zeros, zeros, zeros, zeros

    @staticmethod
    def rollout_sequence(
        x: Any, y: Any, psi: Any, v: Any, psi_c: Any, v_c: Any, *,
        dt: float, params: VehicleParams, substeps: int,
    ) -> tuple[Any, Any, Any, Any]:  # fmt: skip
        del x, y, psi, v, v_c, dt, params, substeps
        zeros = np.zeros(np.shape(psi_c))
        return zeros, zeros, zeros, zeros


_COMMANDS = _CommandsOnly()


class AvoidanceProblem:
    """Bounded minimisation of the SAPF objective (Eq. 20-22) for one planner step.

    Parameters
    ----------
    context : CostContext
        Decision-independent data (:func:`toolkit.cost.build_context`).
    cost : CostConfig
        Objective configuration.
    decision : DecisionConfig
        Parameterisation and bounds.

    Attributes
    ----------
    capabilities : frozenset of str
        ``{"gradient", "compiled", "composite", "starts", "smooth"}``
        (:data:`toolkit.optim.CAPABILITIES`).
    """

    capabilities: frozenset[str] = frozenset(
        {"gradient", "compiled", "composite", "starts", "smooth"}
    )

    def __init__(self, context: CostContext, cost: CostConfig, decision: DecisionConfig) -> None:
        try:
            self._param = PARAMETERISATIONS[decision.kind]
        except KeyError:
            raise ValueError(
                f"AvoidanceProblem: decision.kind must be one of {sorted(PARAMETERISATIONS)}, "
                f"got {decision.kind!r}"
            ) from None
        self.context = context
        self.cost = cost
        self.decision = decision
        self._terms = resolve_terms(cost, context)
        self._settings = Settings.of(cost)
        self._weights = {t.name: float(getattr(cost.weights, t.name)) for t in self._terms}
        lo, hi = self._param.bounds(context, decision)
        lo.setflags(write=False)
        hi.setflags(write=False)
        self._bounds = (lo, hi)
        self._dim = int(lo.shape[0])
        self._key: tuple | None = None
        self._compiled: CompiledCost | None = None
        self._p: FloatArray | None = None

    # --- Problem protocol -------------------------------------------------------------------
    @property
    def bounds(self) -> tuple[FloatArray, FloatArray]:
        """``(lower, upper)``, each shape ``(d,)``."""
        return self._bounds

    @property
    def dim(self) -> int:
        """Dimension ``d`` of the decision vector."""
        return self._dim

    def evaluate(self, X: FloatArray) -> FloatArray:
        """Objective of each row of ``X`` (B, d) -> (B,), numpy backend.

        Points outside the bounds are evaluated as they are (the commanded speed is clipped to
        ``[0, max_speed]`` by the vehicle model); solvers keep their iterates inside.
        """
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != self._dim:
            raise ValueError(
                f"AvoidanceProblem.evaluate: X must have shape (B, {self._dim}), got {X.shape}"
            )
        traj = self._param.predict(_NUMPY, X, self.context)
        J = total_cost(_NUMPY, traj, self.context, self._settings, self._terms, self._weights)
        if np.ndim(J) == 0:
            return np.full(X.shape[0], float(J))
        return np.asarray(J, dtype=float)

    # --- richer interface -------------------------------------------------------------------
    def terms(self, X: FloatArray) -> dict[str, FloatArray]:
        """Unweighted value of each active term at each row of ``X`` (B, d): name -> (B,)."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        traj = self._param.predict(_NUMPY, X, self.context)
        out = {}
        for term in self._terms:
            val = term_value(_NUMPY, term, traj, self.context, self._settings)
            out[term.name] = np.broadcast_to(np.asarray(val, dtype=float), (X.shape[0],)).copy()
        return out

    def trajectory(self, x: FloatArray) -> Trajectory:
        """Numpy trajectory of one decision ``x`` (d,): arrays of shape (1, N) / (1,)."""
        return self._param.predict(_NUMPY, np.asarray(x, dtype=float).reshape(1, -1), self.context)

    def command(self, x: FloatArray) -> tuple[float, float]:
        """The command to issue now for decision ``x``: ``(psi_c, V_c)`` of the first step, rad
        and m/s (heading not wrapped)."""
        X = np.asarray(x, dtype=float).reshape(1, -1)
        traj = self._param.predict(_COMMANDS, X, self.context)
        return float(np.asarray(traj.psi_c[0])[0]), float(np.asarray(traj.v_c[0])[0])

    @property
    def decision_kind(self) -> str:
        """The parameterisation of ``x``: ``"potential-field"``, ``"direct"`` or ``"sequence"``."""
        return self.decision.kind

    def start(self) -> FloatArray:
        """A feasible start point without avoidance (zero gains / current heading and speed)."""
        return self._param.start(self.context, self.decision)

    def escape(self, x: FloatArray) -> FloatArray:
        """``x`` (d,) with its heading turned to clear the flagged detection zones on their
        Eq. (19) side, speeds kept, clipped into the bounds.

        The symmetry break of the local solvers (:mod:`solvers._start`): where the AUV, an
        obstacle and the target are collinear (paper scenario 2) the cost is symmetric about
        the line, so the no-avoidance point is stationary; this point lies on the side
        Eq. (19)'s tie-break picks (starboard). See
        :func:`toolkit.cost.parameterisation.escape_gains`.
        """
        xv = np.asarray(x, dtype=float).reshape(-1)
        if xv.shape != (self._dim,):
            raise ValueError(
                f"AvoidanceProblem.escape: x must have shape ({self._dim},), got {xv.shape}"
            )
        lo, hi = self._bounds
        return np.clip(self._param.escape(self.context, self.decision, xv), lo, hi)

    def brake(self, x: FloatArray) -> FloatArray:
        """``x`` (d,) with every commanded speed at its lower bound (``DecisionConfig.v_min``),
        the rest kept: the other start of the local solvers (:mod:`solvers._start`), the basin
        of slowing down to let an obstacle pass ahead. With no obstacle flagged, ``x`` (clipped):
        nothing to let pass."""
        xv = np.array(x, dtype=float).reshape(-1)
        if xv.shape != (self._dim,):
            raise ValueError(
                f"AvoidanceProblem.brake: x must have shape ({self._dim},), got {xv.shape}"
            )
        lo, hi = self._bounds
        if np.any(self.context.flagged):
            sl = self._param.speeds(self.context)
            xv[sl] = lo[sl]
        return np.clip(xv, lo, hi)

    # --- the compiled form (toolkit.optim.StructuredProblem) ---------------------------------
    @property
    def structure_key(self) -> tuple:
        """What fixes the compiled cost: parameterisation, context sizes and prediction model,
        term choices and active terms; never data or weights (:mod:`toolkit.cost.compiled`)."""
        if self._key is None:
            self._key = structure_key(self.decision.kind, self.context, self.cost, self._terms)
        return self._key

    def compile(self) -> CompiledCost:
        """The compiled cost ``J(x, p)`` of this problem's structure (built once per key in the
        process, then shared by every problem of that structure)."""
        if self._compiled is None:
            self._compiled = compiled_cost(
                self.structure_key, self.decision.kind, self.context, self.cost, self._terms
            )
        return self._compiled

    def parameters(self) -> FloatArray:
        """This step's parameter vector ``p`` of :meth:`compile` (read-only), shape ``(n_p,)``."""
        if self._p is None:
            p = self.compile().layout.pack(self.context, self.cost)
            p.setflags(write=False)
            self._p = p
        return self._p

    def value_and_grad(self, x: FloatArray) -> tuple[float, FloatArray]:
        """Objective and its exact gradient at ``x`` (d,), by CasADi AD of :meth:`compile`."""
        xv = np.asarray(x, dtype=float).reshape(-1)
        if xv.shape != (self._dim,):
            raise ValueError(
                f"AvoidanceProblem.value_and_grad: x must have shape ({self._dim},), got {xv.shape}"
            )
        J, g = self.compile().value_grad_function(False)(xv, self.parameters())
        return float(J), np.asarray(g, dtype=float).reshape(-1)

    def smooth_variant(self, smooth: bool = True) -> AvoidanceProblem:
        """The same problem with ``CostConfig.smooth`` set (for gradient solvers)."""
        if self.cost.smooth == smooth:
            return self
        return AvoidanceProblem(self.context, self.cost.smoothed(smooth), self.decision)


def build_problem(
    scd: ScdResult,
    auv: VehicleState,
    params: VehicleParams,
    dt: float,
    target_position: np.ndarray,
    target_prediction: np.ndarray,
    cost: CostConfig,
    decision: DecisionConfig,
    *,
    substeps: int = 1,
) -> AvoidanceProblem:
    """Build the avoidance problem of one planner step (precomputation included).

    Parameters are those of :func:`toolkit.cost.build_context`.
    """
    ctx = build_context(
        scd, auv, params, dt, target_position, target_prediction, cost, decision,
        substeps=substeps,
    )  # fmt: skip
    return AvoidanceProblem(ctx, cost, decision)

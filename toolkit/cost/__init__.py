"""The SAPF objective, Eq. (20)-(21), as one pluggable cost.

``parameterisation -> Trajectory -> terms -> J``: the decision vector is mapped to the AUV's
predicted trajectory (:mod:`toolkit.cost.parameterisation`), the named, weighted terms
(:mod:`toolkit.cost.terms`, each an inner map and an outer penalty) are written once against
:mod:`toolkit.ops` and evaluated either over a numpy batch (for simulated annealing) or as one
compiled CasADi cost ``J(x, p)`` per structure (:mod:`toolkit.cost.compiled`: exact
derivatives, MPC, the QP's convex model, the C kernel), and :class:`AvoidanceProblem` wraps it
in the :class:`toolkit.optim.StructuredProblem` protocol.
"""

from toolkit.cost.backend import CasadiSingle, NumpyBatch
from toolkit.cost.compiled import CompiledCost, ParameterLayout, Piece, build_count
from toolkit.cost.config import PRESETS, CostConfig, DecisionConfig, Weights, cost_preset
from toolkit.cost.context import STRUCTURE, CostContext, attraction_vector, build_context
from toolkit.cost.parameterisation import PARAMETERISATIONS, Parameterisation, Trajectory
from toolkit.cost.problem import AvoidanceProblem, build_problem
from toolkit.cost.terms import (
    OUTER_KINDS,
    TERMS,
    Settings,
    Term,
    convex_outer,
    outer,
    outer_value,
    penalty,
    resolve_terms,
    risk_margin,
    term_value,
    total_cost,
)

__all__ = [
    "OUTER_KINDS",
    "PARAMETERISATIONS",
    "PRESETS",
    "STRUCTURE",
    "TERMS",
    "AvoidanceProblem",
    "CasadiSingle",
    "CompiledCost",
    "CostConfig",
    "CostContext",
    "DecisionConfig",
    "NumpyBatch",
    "ParameterLayout",
    "Parameterisation",
    "Piece",
    "Settings",
    "Term",
    "Trajectory",
    "Weights",
    "attraction_vector",
    "build_context",
    "build_count",
    "build_problem",
    "convex_outer",
    "cost_preset",
    "outer",
    "outer_value",
    "penalty",
    "resolve_terms",
    "risk_margin",
    "term_value",
    "total_cost",
]

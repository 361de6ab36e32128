"""The SAPF objective, Eq. (20)-(21), as one pluggable cost.

``parameterisation -> Trajectory -> terms -> J``: the decision vector is mapped to the AUV's
predicted trajectory (:mod:`toolkit.cost.parameterisation`), the named, weighted terms
(:mod:`toolkit.cost.terms`) are written once against :mod:`toolkit.ops` and evaluated either
over a numpy batch (for simulated annealing) or as a CasADi graph (for MPC and exact
derivatives), and :class:`AvoidanceProblem` wraps it in the :class:`toolkit.optim.Problem`
protocol.
"""

from toolkit.cost.backend import CasadiSingle, NumpyBatch
from toolkit.cost.config import PRESETS, CostConfig, DecisionConfig, Weights, cost_preset
from toolkit.cost.context import CostContext, attraction_vector, build_context
from toolkit.cost.parameterisation import PARAMETERISATIONS, Parameterisation, Trajectory
from toolkit.cost.problem import AvoidanceProblem, SymbolicCost, build_problem
from toolkit.cost.terms import TERMS, penalty, resolve_terms, risk_margin, total_cost

__all__ = [
    "PARAMETERISATIONS",
    "PRESETS",
    "TERMS",
    "AvoidanceProblem",
    "CasadiSingle",
    "CostConfig",
    "CostContext",
    "DecisionConfig",
    "NumpyBatch",
    "Parameterisation",
    "SymbolicCost",
    "Trajectory",
    "Weights",
    "attraction_vector",
    "build_context",
    "build_problem",
    "cost_preset",
    "penalty",
    "resolve_terms",
    "risk_margin",
    "total_cost",
]

"""Optimisers behind one entry point, :func:`minimize`, and one result type.

``solvers.minimize(problem, x0, method="sa", budget=..., rng=..., options={...})`` dispatches
to a registered solver; ``solvers.get_minimizer(method, options)`` binds the options into the
callable a planner takes (``toolkit.optim.Minimizer``). See ``docs/solvers.md``.

Every solver module is imported here so that it registers itself; a new solver adds its import
below and is then covered by the contract suite in ``tests/solvers/test_contract.py``.
Heavy dependencies (scipy.optimize, casadi, cvxpy) are imported inside the solve functions.
"""

from . import dual_annealing as _dual_annealing  # noqa: F401  (registers "dual-annealing")
from . import gradient as _gradient  # noqa: F401  (registers "gradient")
from . import mpc as _mpc  # noqa: F401  (registers "mpc")
from . import qp as _qp  # noqa: F401  (registers "qp")
from . import sa as _sa  # noqa: F401  (registers "sa")
from ._objective import ObjectiveError
from .dual_annealing import DualAnnealingOptions
from .registry import (
    BoundMinimizer,
    SolverSpec,
    available,
    build_counts,
    display,
    get_minimizer,
    get_spec,
    make_options,
    minimize,
    register,
    search_space,
)
from .sa import SAOptions

__all__ = [
    "BoundMinimizer",
    "DualAnnealingOptions",
    "ObjectiveError",
    "SAOptions",
    "SolverSpec",
    "available",
    "build_counts",
    "display",
    "get_minimizer",
    "get_spec",
    "make_options",
    "minimize",
    "register",
    "search_space",
]

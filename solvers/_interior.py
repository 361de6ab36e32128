"""Bounds pulled a hair inside, for the derivative-based solvers.

The Eq. (1) vehicle clips the commanded speed to ``[0, max_speed]`` with ``fmin``/``fmax``, and
the speed bound of the decision *is* ``max_speed``. At a point exactly on that bound the clip is
at its kink, where CasADi's derivative of ``fmin`` is the average of the two one-sided
slopes: the gradient then points to a descent direction that is not one (the cost rises on
both sides), trust regions collapse and line searches abort. Keeping the iterates
``1e-9`` of the bound width inside every bound removes the tie; the loss of feasible set is
negligible and the result still lies inside the true bounds.
"""

from __future__ import annotations

from toolkit.optim import FloatArray

#: Relative inset of each bound (fraction of the bound's width).
INSET = 1e-9


def interior_bounds(lower: FloatArray, upper: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(lower + e, upper - e)`` with ``e = INSET * (upper - lower)`` (0 for fixed coordinates)."""
    e = INSET * (upper - lower)
    return lower + e, upper - e

"""Where the local solvers start: the warm start, the no-avoidance point, or their Eq. (19) escapes.

A local solver (``gradient``, ``mpc``, ``qp``) finds the minimum of the basin it starts in.
Two situations defeat a start without avoidance:

* **Symmetry.** When the AUV, an obstacle and the target are collinear (paper scenario 2) the
  cost is symmetric about the line: the no-avoidance point is stationary (zero gain, or the
  heading along the line), and the heading and speed change terms (``|.|`` at zero change)
  make it a local minimum. The paper's Eq. (19) breaks this tie with a fixed side (starboard,
  ``ScdConfig.tie_break``); the SA finds that side by sampling.
* **Slowing down.** Over the short horizon, slowing is often locally cheaper than turning; a
  planner warm-started at "slow, no turn" stays there until the obstacle arrives.
* **Racing.** The other way round: from the current speed, the descent direction can be to
  speed up and run along an obstacle crossing ahead (paper scenario 4: ``gradient`` and
  ``mpc`` raced an accelerating obstacle to the maximum speed and were run over), while the
  basin of letting it pass ahead (braking, which the SA finds by sampling) is never reached.

So every local solve first evaluates (one ``problem.evaluate`` call, counted in ``nfev``) these
candidates, in order, and starts from the one with the lowest true cost (the first on ties):

1. ``x0``, the caller's warm start;
2. ``problem.escape(x0)``: ``x0`` with the heading turned to pass each flagged detection zone
   tangentially on its Eq. (19) side (:meth:`toolkit.cost.AvoidanceProblem.escape`);
3. ``problem.start()``, the no-avoidance point;
4. ``problem.escape(problem.start())``;
5. ``problem.brake(problem.escape(x0))`` and 6. ``problem.brake(problem.escape(start))``:
   the escapes with every commanded speed at its lower bound
   (:meth:`toolkit.cost.AvoidanceProblem.brake`). Braking is only offered with the escape
   heading: a braking start on the line of a collinear encounter is as symmetric as the
   no-avoidance point (in scenario 2 it won the choice and ``qp`` stayed on the line).

The rule is the same in every scenario and changes nothing when the warm start is already the
best of them. Problems without ``escape`` (anything but an avoidance problem) start at ``x0``
with no evaluation. The population solvers (``sa``, ``dual-annealing``) are not affected.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from toolkit.optim import FloatArray, Problem

from ._objective import ObjectiveError, as_plus_inf, evaluate_rows

__all__ = ["LocalStart", "local_start"]

#: Names of the candidates, in order (``LocalStart.index``).
CANDIDATES = (
    "x0",
    "escape(x0)",
    "start",
    "escape(start)",
    "brake(escape(x0))",
    "brake(escape(start))",
)


@dataclass(frozen=True)
class LocalStart:
    """The chosen start of a local solve.

    Attributes
    ----------
    x : ndarray, shape (d,)
        The start.
    f : float or None
        Its true cost (``+inf`` if not finite); ``None`` when nothing was evaluated.
    rows : int
        Rows of ``problem.evaluate`` spent choosing (0 when nothing was evaluated).
    index : int
        Which candidate (:data:`CANDIDATES`); 0 when nothing was evaluated.
    """

    x: FloatArray
    f: float | None
    rows: int
    index: int

    @property
    def name(self) -> str:
        """The candidate's name (:data:`CANDIDATES`)."""
        return CANDIDATES[self.index]


def local_start(problem: Problem, x0: FloatArray, *, max_rows: int | None = None) -> LocalStart:
    """The start of a local solve from the warm start ``x0`` (module docstring).

    Parameters
    ----------
    problem : Problem
        The problem; candidates other than ``x0`` need ``escape(x)``, ``brake(x)`` and
        ``start()``.
    x0 : ndarray, shape (d,)
        The caller's warm start, inside the bounds.
    max_rows : int or None
        Evaluation rows the choice may spend; when the distinct candidates need more, only the
        first ``max_rows`` of them (in the order above) are evaluated, and with fewer than two
        rows ``x0`` is kept unevaluated.

    Returns
    -------
    LocalStart
        When ``problem.evaluate`` raises or answers in the wrong shape, ``x0`` with ``f`` None
        and the rows spent (the solver's own evaluation of ``x0`` then reports the error).
    """
    escape = getattr(problem, "escape", None)
    start = getattr(problem, "start", None)
    brake = getattr(problem, "brake", None)
    if escape is None or start is None or brake is None:
        return LocalStart(x0, None, 0, 0)
    s = np.asarray(start(), dtype=float)
    cands = [x0, escape(x0), s, escape(s)]
    cands += [brake(cands[1]), brake(cands[3])]
    keep: list[int] = []  # distinct rows, first occurrence first
    for i, c in enumerate(cands):
        if not any(np.array_equal(c, cands[j]) for j in keep):
            keep.append(i)
    if max_rows is not None:
        keep = keep[: max(max_rows, 0)]
    if len(keep) <= 1:
        return LocalStart(x0, None, 0, 0)
    X = np.vstack([cands[i] for i in keep])
    try:
        f = as_plus_inf(evaluate_rows(problem.evaluate, X, X.shape[0]))
    except ObjectiveError:  # the solver meets it again at x0 and reports it
        return LocalStart(x0, None, X.shape[0], 0)
    k = int(np.argmin(f))
    return LocalStart(np.array(X[k]), float(f[k]), X.shape[0], keep[k])

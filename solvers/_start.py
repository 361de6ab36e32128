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
   no-avoidance point (in scenario 2 it won the choice and ``qp`` stayed on the line);
7. for a sequence decision (``DecisionConfig(kind="sequence")``) only: a **fan** of constant
   command sequences, the start's heading turned by each of :data:`FAN_TURNS` to either side
   (the escape's side first; starboard when nothing is flagged) at the start's speed and at
   the upper speed bound. A sequence is ``2 N`` numbers, and a cold one (no previous plan, or a
   previous plan in another basin) is far from its optimum in most of them: in the MPC
   benchmark's first step the braking escape was the best of 1-6 and the own SQP needed 57
   iterations from it, 36 from the fan's best point (the same minimum). Over 105 N = 5-20
   sequence problems (cold steps of the families and paper scenarios, and the benchmark's
   ten) the fan cut the SQP's iterations from 1885 to 1070 (the most from 100 to 42), and
   lowered the final cost in 15 of them, raised it in 4 (another local minimum). The fan wins only
   when strictly better than candidates 1-6; within the fan a cost within a relative
   :data:`FAN_TIE_RTOL` of its best counts as a tie (the first wins), so that a collinear
   encounter, whose mirrored turns cost the same up to rounding, keeps the escape's side.

All candidates are evaluated in one call (the fan last, so a tight ``max_rows`` drops it
first). The rule is the same in every scenario and changes nothing when the warm start is
already the best of them. Problems without ``escape`` (anything but an avoidance problem)
start at ``x0`` with no evaluation. The population solvers (``sa``, ``dual-annealing``) are
not affected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import numpy as np

from toolkit.optim import FloatArray, Problem, StartsProblem, capabilities_of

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
    "fan",
)
#: Heading turns of the fan (candidate 7), rad: 15 to 90 degrees in steps of 15.
FAN_TURNS = tuple(math.radians(15.0 * k) for k in range(1, 7))
#: Relative cost difference within which fan candidates tie (floating-point rounding of
#: mirrored turns is ~1e-15; a real asymmetry is far larger).
FAN_TIE_RTOL = 1e-9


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
    turn : float
        For the fan, its heading turn from the start's heading, rad (signed, positive to
        port); 0.0 otherwise.
    """

    x: FloatArray
    f: float | None
    rows: int
    index: int
    turn: float = 0.0

    @property
    def name(self) -> str:
        """The candidate's name (:data:`CANDIDATES`)."""
        return CANDIDATES[self.index]


def local_start(problem: Problem, x0: FloatArray, *, max_rows: int | None = None) -> LocalStart:
    """The start of a local solve from the warm start ``x0`` (module docstring).

    Parameters
    ----------
    problem : Problem
        The problem; candidates other than ``x0`` need its ``"starts"`` capability
        (:class:`toolkit.optim.StartsProblem`); without it ``x0`` is kept.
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
    if "starts" not in capabilities_of(problem):
        return LocalStart(x0, None, 0, 0)
    sp = cast(StartsProblem, problem)
    s = np.asarray(sp.start(), dtype=float)
    cands = [x0, sp.escape(x0), s, sp.escape(s)]
    cands += [sp.brake(cands[1]), sp.brake(cands[3])]
    keep: list[int] = []  # distinct rows, first occurrence first
    for i, c in enumerate(cands):
        if not any(np.array_equal(c, cands[j]) for j in keep):
            keep.append(i)
    fan, turns = _fan(problem, s, cands[3])
    rows = [cands[i] for i in keep] + fan
    if max_rows is not None:
        rows = rows[: max(max_rows, 0)]
    if len(rows) <= 1:
        return LocalStart(x0, None, 0, 0)
    X = np.vstack(rows)
    try:
        f = as_plus_inf(evaluate_rows(problem.evaluate, X, X.shape[0]))
    except ObjectiveError:  # the solver meets it again at x0 and reports it
        return LocalStart(x0, None, X.shape[0], 0)
    n_old = min(len(keep), X.shape[0])
    k = int(np.argmin(f[:n_old]))
    if X.shape[0] > n_old:
        g = f[n_old:]
        best = float(np.min(g))
        if best < f[k]:  # the fan only replaces a strictly worse choice
            tied = np.flatnonzero(g <= best + FAN_TIE_RTOL * max(1.0, abs(best)))
            i = int(tied[0])
            return LocalStart(np.array(X[n_old + i]), float(g[i]), X.shape[0], 6, turns[i])
    return LocalStart(np.array(X[k]), float(f[k]), X.shape[0], keep[k])


def _fan(problem: Problem, s: FloatArray, e: FloatArray) -> tuple[list[FloatArray], list[float]]:
    """Candidate 7 (module docstring): constant command sequences around the start ``s``.

    Parameters
    ----------
    problem : Problem
        An avoidance problem; only a ``"sequence"`` decision gets a fan.
    s : ndarray, shape (2 N,)
        The no-avoidance start ``(psi_0, V_0, psi_0, V_0, ...)``: rad and m/s.
    e : ndarray, shape (2 N,)
        Its escape; the side it turns to comes first.

    Returns
    -------
    rows : list of ndarray, shape (2 N,)
        Clipped into the bounds; for each turn (:data:`FAN_TURNS`, the escape's side first, then
        the other side) the start's speed, then the upper speed bound.
    turns : list of float
        The signed heading turn of each row, rad.
    """
    if cast(StartsProblem, problem).decision_kind != "sequence" or s.size < 2:
        return [], []
    lo, hi = problem.bounds
    first = 1.0 if float(e[0]) > float(s[0]) else -1.0  # nothing flagged: starboard first
    speeds = [float(s[1])] if hi[1] == s[1] else [float(s[1]), float(hi[1])]
    rows, turns = [], []
    for turn in FAN_TURNS:
        for side in (first, -first):
            for v in speeds:
                x = np.empty_like(s)
                x[0::2] = s[0] + side * turn
                x[1::2] = v
                rows.append(np.clip(x, lo, hi))
                turns.append(side * turn)
    return rows, turns

"""Micro-benchmark: the paper's SA (``solvers`` ``"sa"``) against ``scipy.optimize.dual_annealing``.

Both solvers get the same problem, warm start and evaluation budget (1,760 rows, the SA's
default schedule of 16 levels x 110 proposals). The SA evaluates each level in one batch call;
SciPy's dual annealing evaluates one point per call. Reported: median wall time per solve,
the mean objective reached over several seeds, and the SA's time on a cost whose batch call
costs exactly 60 us (a busy-wait), the planner's real-time budget case.

The problem is :class:`SyntheticSAPFCost`, a self-contained stand-in with the shape of the
paper's Eq. (20) (three obstacles, five prediction steps, decision = three repulsion gains and
the speed). It is not the project's cost (``toolkit.cost``); the benchmark is meant to be
re-pointed at it once that exists.
"""

from __future__ import annotations

import math
import statistics
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from solvers import get_minimizer
from toolkit.optim import Budget, FloatArray

from ._timing import median_ms

#: Evaluation budget shared by both solvers (= the SA's default schedule).
N_EVALS = 1760
#: Target for one SA solve in the planner loop (milliseconds, median).
TARGET_MS = 1.0
#: Batch-call cost of the fixed-cost timing problem (seconds).
FIXED_CALL_S = 60e-6


@dataclass(frozen=True, kw_only=True)
class SyntheticSAPFCost:
    """Eq. (20)-shaped test cost over ``x = (k_1, k_2, k_3, V)``: repulsion gains and speed.

    The heading follows from the potential field ``F = a + sum_i k_i g_i n_i``: unit attraction
    ``a`` towards the goal plus, per obstacle, an Eq. (19)-like repulsion of fixed magnitude
    ``g_i`` perpendicular to the nominal track, ``psi = atan2(F_y, F_x)``. The AUV then moves
    straight at speed ``V`` for ``N`` steps of ``dt`` seconds from the origin, and

    .. math:: J = \\sum_{i,j} |R_{ij} - l_{ij}| + |\\psi - \\psi_0| + |V - V_0|,
              \\quad l_{ij} = d + d_1 + d_2 \\quad \\text{(Eq. 20-21)}

    with ``d`` the distance from the detection-zone centre ``c_ij`` to the trajectory line,
    ``d1`` to the current position and ``d2`` to the predicted position at step ``j``.

    Attributes
    ----------
    n_steps : int
        Prediction steps ``N``.
    dt : float
        Prediction step, s.
    k_max : float
        Upper bound of each repulsion gain (lower bound 0).
    v_max : float
        Upper bound of the speed, m/s (lower bound 0).
    psi0 : float
        Current heading, rad (from +x).
    v0 : float
        Current speed, m/s.
    goal : tuple of float
        Goal position, m.
    """

    n_steps: int = 5
    dt: float = 1.0
    k_max: float = 10.0
    v_max: float = 2.6
    psi0: float = 0.2
    v0: float = 1.2
    goal: tuple[float, float] = (40.0, 8.0)
    _c: FloatArray = field(init=False, repr=False)
    _R: FloatArray = field(init=False, repr=False)
    _att: FloatArray = field(init=False, repr=False)
    _rep: FloatArray = field(init=False, repr=False)
    _t: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        j = np.arange(1, self.n_steps + 1, dtype=np.float64)
        t = j * self.dt
        # Three obstacles crossing the nominal track: start (m), velocity (m/s).
        start = np.array([[8.0, -4.0], [12.0, 6.0], [5.0, 2.5]])
        vel = np.array([[0.0, 1.0], [-0.3, -0.8], [0.4, -0.2]])
        c = start[:, None, :] + vel[:, None, :] * t[None, :, None]  # (M, N, 2)
        R = 1.0 + 0.15 * j[None, :] + np.zeros((3, 1))  # risk radius grows with the horizon
        g = np.asarray(self.goal, dtype=np.float64)
        att = g / np.linalg.norm(g)
        # Repulsion: perpendicular to the nominal track, away from the obstacle's nearest zone.
        perp = np.array([-att[1], att[0]])
        side = np.sign(c[:, 0, :] @ perp)  # which side of the track each obstacle is on
        dist = np.abs(c[:, 0, :] @ perp).clip(0.5, None)
        mag = (1.0 / dist - 1.0 / 6.0).clip(0.0, None) / dist**2
        rep = -(side * mag)[:, None] * perp[None, :]  # (M, 2)
        for name, val in (("_c", c), ("_R", R), ("_att", att), ("_rep", rep), ("_t", t)):
            object.__setattr__(self, name, val)

    @property
    def bounds(self) -> tuple[FloatArray, FloatArray]:
        """``([0, 0, 0, 0], [k_max, k_max, k_max, v_max])``."""
        lo = np.zeros(4)
        hi = np.array([self.k_max, self.k_max, self.k_max, self.v_max])
        return lo, hi

    def evaluate(self, X: FloatArray) -> FloatArray:
        """Objective of each candidate.

        Parameters
        ----------
        X : ndarray, shape (B, 4)
            Rows ``(k_1, k_2, k_3, V)``: gains (dimensionless) and speed (m/s).

        Returns
        -------
        ndarray, shape (B,)
            ``J`` (metres plus radians plus m/s, unweighted as in Eq. 20).
        """
        F = self._att + X[:, :3] @ self._rep  # (B, 2)
        psi = np.arctan2(F[:, 1], F[:, 0])
        cp, sp = np.cos(psi), np.sin(psi)
        s = X[:, 3:4] * self._t  # (B, N) distance travelled
        px, py = s * cp[:, None], s * sp[:, None]
        cx, cy = self._c[None, :, :, 0], self._c[None, :, :, 1]  # (1, M, N)
        d = np.abs(cx * sp[:, None, None] - cy * cp[:, None, None])
        d1 = np.hypot(cx, cy)
        d2 = np.hypot(cx - px[:, None, :], cy - py[:, None, :])
        risk = np.abs(self._R - (d + d1 + d2)).sum(axis=(1, 2))
        dpsi = np.abs(np.arctan2(np.sin(psi - self.psi0), np.cos(psi - self.psi0)))
        return risk + dpsi + np.abs(X[:, 3] - self.v0)


@dataclass(frozen=True)
class _FixedCostSphere:
    """A sphere whose every batch call takes ``call_s`` seconds (busy-wait), for timing only."""

    call_s: float
    d: int = 4

    @property
    def bounds(self) -> tuple[FloatArray, FloatArray]:
        return np.zeros(self.d), np.full(self.d, 10.0)

    def evaluate(self, X: FloatArray) -> FloatArray:
        t_end = time.perf_counter() + self.call_s
        f = ((X - 3.0) ** 2).sum(axis=1)
        while time.perf_counter() < t_end:
            pass
        return f


def bench_sa_vs_dual_annealing(quick: bool) -> dict[str, Any]:
    """Time and quality of ``"sa"`` vs ``scipy.optimize.dual_annealing`` at 1,760 evaluations.

    Parameters
    ----------
    quick : bool
        Fewer repeats and seeds (for CI / ``auvoa bench --quick``).

    Returns
    -------
    dict
        ``ours_ms`` / ``peer_ms``: median wall time per solve (ms); ``peer``: peer name;
        ``speedup = peer_ms / ours_ms``; ``target``: what ``ours_ms`` should meet;
        ``ours_fun_mean`` / ``peer_fun_mean`` (and ``_std``): objective reached over ``seeds``;
        ``cost_call_us``: median batch call of the synthetic cost at 110 rows;
        ``ours_overhead_ms``: ``ours_ms`` minus its evaluate calls;
        ``ours_ms_fixed60us``: SA solve time when each batch call costs exactly 60 us.
    """
    cost = SyntheticSAPFCost()
    lo, hi = cost.bounds
    x0 = np.array([1.0, 1.0, 1.0, cost.v0])
    budget = Budget(max_evals=N_EVALS)
    sa = get_minimizer("sa")
    da = get_minimizer("dual-annealing")
    seeds = list(range(5 if quick else 20))
    reps_ours, reps_peer = (50, 3) if quick else (300, 7)

    X = np.random.default_rng(0).uniform(lo, hi, size=(sa.options.L, lo.size))
    call_us = 1e3 * median_ms(lambda: cost.evaluate(X), repeats=reps_ours * 4, warmup=20)
    ours_ms = median_ms(lambda: sa(cost, x0, budget=budget, rng=1), repeats=reps_ours, warmup=10)
    peer_ms = median_ms(lambda: da(cost, x0, budget=budget, rng=1), repeats=reps_peer, warmup=1)
    n_calls = int(sa(cost, x0, budget=budget, rng=1).extra["n_calls"])

    fixed = _FixedCostSphere(FIXED_CALL_S)
    fixed_ms = median_ms(
        lambda: sa(fixed, np.full(4, 5.0), budget=budget, rng=1),
        repeats=max(20, reps_ours // 2),
        warmup=5,
    )

    ours_fun = [sa(cost, x0, budget=budget, rng=s).fun for s in seeds]
    peer_fun = [da(cost, x0, budget=budget, rng=s).fun for s in seeds]
    return {
        "ours_ms": ours_ms,
        "peer": "scipy.optimize.dual_annealing",
        "peer_ms": peer_ms,
        "speedup": peer_ms / ours_ms,
        "target": 50.0,
        "requirement": f"SA solve <= {TARGET_MS} ms median at {N_EVALS} evaluations "
        f"with a ~{FIXED_CALL_S * 1e6:.0f} us batch cost (see ours_ms_fixed60us)",
        "target_ms": TARGET_MS,
        "meets_target": fixed_ms <= TARGET_MS,
        "ours_ms_fixed60us": fixed_ms,
        "ours_overhead_ms": ours_ms - n_calls * call_us * 1e-3,
        "ours_calls": n_calls,
        "cost_call_us": call_us,
        "ours_fun_mean": statistics.fmean(ours_fun),
        "ours_fun_std": statistics.pstdev(ours_fun),
        "peer_fun_mean": statistics.fmean(peer_fun),
        "peer_fun_std": statistics.pstdev(peer_fun),
        "ours_fun_min": min(ours_fun),
        "peer_fun_min": min(peer_fun),
        "n_evals": N_EVALS,
        "dim": int(lo.size),
        "seeds": seeds,
        "quick": quick,
        "problem": "SyntheticSAPFCost (Eq. 20 shape, M=3 gains + speed), x0 = (1, 1, 1, V0)",
        "finite": all(math.isfinite(v) for v in ours_fun + peer_fun),
    }


BENCHMARKS = {"sa_synthetic": bench_sa_vs_dual_annealing}

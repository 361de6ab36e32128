"""Decision parameterisations: decision vector -> predicted AUV trajectory and commands.

The objective is structured as ``parameterisation -> Trajectory -> terms -> J``: a
parameterisation turns the decision vector into the AUV's predicted positions, headings and
speeds over the ``N`` steps (always with :func:`toolkit.vehicle.rollout`) and the commands that
produce them; the terms (:mod:`toolkit.cost.terms`) only see a :class:`Trajectory`. An MPC that
owns its own trajectory variables can therefore call the terms directly.

Registered parameterisations (``DecisionConfig.kind``):

* ``"potential-field"``: ``x = (k_1, ..., k_M, V_c)``. Heading ``psi_c = atan2(F)`` with
  ``F = F_att + sum_i k_i F_rep_i`` (``F_rep_i``: the Eq. 19 repulsion of obstacle i with
  ``k = 1``, from the SCD step), speed ``V_c``; both held over the horizon.
* ``"direct"``: ``x = (psi_c, V_c)``, held over the horizon (Eq. 22 read literally).
* ``"sequence"``: ``x = (psi_1, V_1, ..., psi_N, V_N)``, command ``j`` applied during step ``j``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from toolkit.cost.config import DecisionConfig
from toolkit.cost.context import CostContext

__all__ = ["PARAMETERISATIONS", "Parameterisation", "Trajectory"]


@dataclass(frozen=True)
class Trajectory:
    """A predicted AUV trajectory in a backend layout (see :mod:`toolkit.cost.backend`).

    Attributes
    ----------
    px, py : per step (B, N) or SX (1, N)
        Predicted positions at steps 1..N, m.
    psi, v : per step
        Predicted headings (rad, unwrapped) and speeds (m/s) at steps 1..N.
    psi_c, v_c : list of per-candidate values
        The commands, in order (one for held commands, N for a sequence), rad and m/s.
    """

    px: Any
    py: Any
    psi: Any
    v: Any
    psi_c: list[Any]
    v_c: list[Any]


class Parameterisation:
    """Base class: the dimension, bounds, start point and trajectory map of a decision."""

    name = ""

    def dim(self, ctx: CostContext) -> int:
        raise NotImplementedError

    def bounds(self, ctx: CostContext, decision: DecisionConfig) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def start(self, ctx: CostContext, decision: DecisionConfig) -> np.ndarray:
        """A feasible start point: no avoidance (attraction / current heading), current speed."""
        raise NotImplementedError

    def predict(self, bk: Any, X: Any, ctx: CostContext) -> Trajectory:
        """Trajectory of decision ``X`` (backend layout)."""
        raise NotImplementedError


def _held(bk: Any, ctx: CostContext, psi_c: Any, v_c: Any) -> Trajectory:
    px, py, ps, vv = bk.rollout(
        ctx.x0, ctx.y0, ctx.psi0, ctx.v0, psi_c, v_c,
        dt=ctx.dt, n_steps=ctx.n, params=ctx.params, substeps=ctx.substeps,
    )  # fmt: skip
    return Trajectory(px, py, ps, vv, [psi_c], [v_c])


def _speed_bounds(ctx: CostContext, decision: DecisionConfig) -> tuple[float, float]:
    hi = ctx.params.max_speed
    if decision.v_min > hi:
        raise ValueError(f"DecisionConfig.v_min: must be <= max_speed={hi}, got {decision.v_min!r}")
    return decision.v_min, hi


def _clip_speed(v: float, lo: float, hi: float) -> float:
    return float(min(max(v, lo), hi))


class PotentialField(Parameterisation):
    """``x = (k_1..k_M, V_c)``; heading = direction of ``F_att + sum k_i F_rep_i``."""

    name = "potential-field"

    def dim(self, ctx: CostContext) -> int:
        return ctx.m + 1

    def bounds(self, ctx: CostContext, decision: DecisionConfig) -> tuple[np.ndarray, np.ndarray]:
        vlo, vhi = _speed_bounds(ctx, decision)
        lo = np.concatenate([np.zeros(ctx.m), [vlo]])
        hi = np.concatenate([np.full(ctx.m, decision.k_max), [vhi]])
        return lo, hi

    def start(self, ctx: CostContext, decision: DecisionConfig) -> np.ndarray:
        vlo, vhi = _speed_bounds(ctx, decision)
        return np.concatenate([np.zeros(ctx.m), [_clip_speed(ctx.v0, vlo, vhi)]])

    def predict(self, bk: Any, X: Any, ctx: CostContext) -> Trajectory:
        m = ctx.m
        f = ctx.f_att + bk.matmul(X[:, 0:m], ctx.f_rep)
        psi_c = bk.xp.atan2(f[:, 1], f[:, 0])
        return _held(bk, ctx, psi_c, X[:, m])


class Direct(Parameterisation):
    """``x = (psi_c, V_c)`` held over the horizon."""

    name = "direct"

    def dim(self, ctx: CostContext) -> int:
        return 2

    def bounds(self, ctx: CostContext, decision: DecisionConfig) -> tuple[np.ndarray, np.ndarray]:
        vlo, vhi = _speed_bounds(ctx, decision)
        s = decision.heading_span
        return np.array([ctx.psi0 - s, vlo]), np.array([ctx.psi0 + s, vhi])

    def start(self, ctx: CostContext, decision: DecisionConfig) -> np.ndarray:
        vlo, vhi = _speed_bounds(ctx, decision)
        return np.array([ctx.psi0, _clip_speed(ctx.v0, vlo, vhi)])

    def predict(self, bk: Any, X: Any, ctx: CostContext) -> Trajectory:
        return _held(bk, ctx, X[:, 0], X[:, 1])


class Sequence(Parameterisation):
    """``x = (psi_1, V_1, ..., psi_N, V_N)``; command j acts during step j."""

    name = "sequence"

    def dim(self, ctx: CostContext) -> int:
        return 2 * ctx.n

    def bounds(self, ctx: CostContext, decision: DecisionConfig) -> tuple[np.ndarray, np.ndarray]:
        vlo, vhi = _speed_bounds(ctx, decision)
        s = decision.heading_span
        lo = np.tile([ctx.psi0 - s, vlo], ctx.n)
        hi = np.tile([ctx.psi0 + s, vhi], ctx.n)
        return lo, hi

    def start(self, ctx: CostContext, decision: DecisionConfig) -> np.ndarray:
        vlo, vhi = _speed_bounds(ctx, decision)
        return np.tile([ctx.psi0, _clip_speed(ctx.v0, vlo, vhi)], ctx.n)

    def predict(self, bk: Any, X: Any, ctx: CostContext) -> Trajectory:
        seq = getattr(bk, "rollout_sequence", None)
        if seq is not None:  # the numpy batch: all steps in one vectorised call
            cmd_psi = [X[:, 2 * j] for j in range(ctx.n)]
            cmd_v = [X[:, 2 * j + 1] for j in range(ctx.n)]
            px, py, ps, vv = seq(
                ctx.x0, ctx.y0, ctx.psi0, ctx.v0, X[:, 0::2].T, X[:, 1::2].T,
                dt=ctx.dt, params=ctx.params, substeps=ctx.substeps,
            )  # fmt: skip
            return Trajectory(px, py, ps, vv, cmd_psi, cmd_v)
        x: Any = ctx.x0
        y: Any = ctx.y0
        psi: Any = ctx.psi0
        v: Any = ctx.v0
        cols: list[list[Any]] = [[], [], [], []]
        cmd_psi, cmd_v = [], []
        # A loop over the N steps (not over candidates): each step starts where the last ended.
        for j in range(ctx.n):
            pc, vc = X[:, 2 * j], X[:, 2 * j + 1]
            out = bk.rollout(
                x, y, psi, v, pc, vc,
                dt=ctx.dt, n_steps=1, params=ctx.params, substeps=ctx.substeps,
            )  # fmt: skip
            x, y, psi, v = (bk.first(o) for o in out)
            for col, val in zip(cols, (x, y, psi, v)):
                col.append(val)
            cmd_psi.append(pc)
            cmd_v.append(vc)
        px, py, ps, vv = (bk.hstack(c) for c in cols)
        return Trajectory(px, py, ps, vv, cmd_psi, cmd_v)


PARAMETERISATIONS: dict[str, Parameterisation] = {
    p.name: p for p in (PotentialField(), Direct(), Sequence())
}

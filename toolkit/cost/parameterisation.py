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

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from toolkit.cost.config import DecisionConfig
from toolkit.cost.context import CostContext

__all__ = [
    "ESCAPE_MAX_TURN",
    "PARAMETERISATIONS",
    "Parameterisation",
    "Trajectory",
    "escape_gains",
    "escape_heading",
]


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

    def escape(self, ctx: CostContext, decision: DecisionConfig, x: np.ndarray) -> np.ndarray:
        """``x`` with its heading turned to the Eq. (19) side of the flagged obstacles
        (:func:`escape_heading`), speeds kept; not clipped into the bounds."""
        raise NotImplementedError

    def speeds(self, ctx: CostContext) -> slice:
        """Where the commanded speeds are in ``x``."""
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


#: Largest turn of the escape heading from the attraction, rad (a zone the AUV is already
#: inside asks for a right angle; a little less keeps the potential-field gain finite).
ESCAPE_MAX_TURN = math.radians(85.0)


def escape_gains(ctx: CostContext) -> np.ndarray:
    """Potential-field gains ``k_i`` that turn the heading to clear each flagged zone.

    For each flagged obstacle ``i``, ``theta_i = max_j asin(min(1, R_ij / d1_ij))`` is the turn
    from the current position that passes tangent to the widest-looking of its detection zones
    (at most :data:`ESCAPE_MAX_TURN`), and ``k_i = |F_att| tan(theta_i) / |F_rep_i^perp|`` turns
    ``F_att + k_i F_rep_i`` by about ``theta_i`` (exactly when ``F_rep_i`` is perpendicular to
    ``F_att``, as it is for the default nominal prediction) toward ``F_rep_i``: the side of
    Eq. (19), starboard when the obstacle is on the trajectory line (``ScdConfig.tie_break``).

    Returns
    -------
    ndarray, shape (M,)
        Gains (0 for obstacles not flagged, without repulsion, or when ``F_att = 0``); not
        clipped to ``k_max``.
    """
    fa = ctx.f_att.reshape(-1)
    na = math.hypot(fa[0], fa[1])
    k = np.zeros(ctx.m)
    if na == 0.0 or ctx.m == 0:
        return k
    rep = ctx.f_rep
    perp = rep - np.outer(rep @ fa / (na * na), fa)
    n_perp = np.hypot(perp[:, 0], perp[:, 1])
    ratio = np.minimum(ctx.radius / np.maximum(ctx.d1, 1e-12), 1.0)
    turn = np.minimum(np.arcsin(ratio).max(axis=1, initial=0.0), ESCAPE_MAX_TURN)
    ok = ctx.flagged & (n_perp > 0.0)
    k[ok] = na * np.tan(turn[ok]) / n_perp[ok]
    return k


def escape_heading(ctx: CostContext) -> float:
    """The heading ``atan2(F_att + sum_i k_i F_rep_i)`` with the gains of :func:`escape_gains`,
    rad (the current heading when that force is zero)."""
    f = ctx.f_att.reshape(-1) + escape_gains(ctx) @ ctx.f_rep
    if f[0] == 0.0 and f[1] == 0.0:
        return ctx.psi0
    return math.atan2(f[1], f[0])


def _near(psi: float, psi0: float) -> float:
    """``psi`` expressed within pi of ``psi0`` (the direct/sequence headings' window)."""
    return psi0 + math.atan2(math.sin(psi - psi0), math.cos(psi - psi0))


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

    def escape(self, ctx: CostContext, decision: DecisionConfig, x: np.ndarray) -> np.ndarray:
        out = np.array(x, dtype=float)
        out[: ctx.m] = escape_gains(ctx)
        return out

    def speeds(self, ctx: CostContext) -> slice:
        return slice(ctx.m, ctx.m + 1)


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

    def escape(self, ctx: CostContext, decision: DecisionConfig, x: np.ndarray) -> np.ndarray:
        out = np.array(x, dtype=float)
        out[0] = _near(escape_heading(ctx), ctx.psi0)
        return out

    def speeds(self, ctx: CostContext) -> slice:
        return slice(1, 2)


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

    def escape(self, ctx: CostContext, decision: DecisionConfig, x: np.ndarray) -> np.ndarray:
        out = np.array(x, dtype=float)
        out[0::2] = _near(escape_heading(ctx), ctx.psi0)
        return out

    def speeds(self, ctx: CostContext) -> slice:
        return slice(1, None, 2)


PARAMETERISATIONS: dict[str, Parameterisation] = {
    p.name: p for p in (PotentialField(), Direct(), Sequence())
}

"""The terms of the SAPF objective, Eq. (20)-(21), each written once for every backend.

Each term maps a :class:`~toolkit.cost.parameterisation.Trajectory` (in a backend layout, see
:mod:`toolkit.cost.backend`) and the per-step :class:`~toolkit.cost.context.CostContext` to one
value per candidate. The same Python code builds a numpy batch ``(B,)`` and a CasADi scalar;
only the backend's ``xp`` ops and layout helpers differ. ``J = sum_k w_k term_k``.

Terms (weights in :class:`~toolkit.cost.config.Weights`):

``risk``
    ``sum_ij mask_ij phi(R_ij - l_ij)``, Eq. (20) first sum, with ``l_ij`` per
    ``CostConfig.clearance`` (Eq. 21: ``d + d1 + d2``).
``heading``
    ``sum_c change(wrap(psi_c - psi_{c-1}))``, ``psi_0`` the current heading: for a held
    command this is Eq. (20)'s ``|psi - psi_0|``; for a sequence, the total heading change.
``speed``
    ``sum_c change(V_c - V_{c-1})``, ``V_0`` the current speed: Eq. (20)'s ``|V - V_0|``.
``goal``
    Distance from the AUV's predicted position at step N to the target's (not in Eq. 20).
``fov``
    ``hinge(|wrap(psi_c1 - beta)| - alpha/2)``: how far the next commanded heading leaves the
    Eq. (3) window ``beta +- alpha/2`` (:func:`toolkit.vehicle.fov_heading_window`, bearing
    ``beta`` from the current AUV position to the target predicted one step ahead).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from toolkit.cost.config import CostConfig
from toolkit.cost.context import CostContext
from toolkit.cost.parameterisation import Trajectory
from toolkit.ops import NUMPY, wrap_angle

__all__ = ["TERMS", "penalty", "resolve_terms", "risk_margin", "total_cost"]

Term = Callable[[Any, Trajectory, CostContext, CostConfig], Any]


def penalty(xp: Any, kind: str, x: Any, *, eps: float, beta: float) -> Any:
    """Scalar penalty ``phi(x)`` by name, elementwise.

    ``"abs"``: ``|x|``; ``"smooth-abs"``: ``sqrt(x^2 + eps^2) - eps`` (zero at 0, within
    ``eps`` of ``|x|``); ``"hinge"``: ``max(0, x)``; ``"smooth-hinge"``: the softplus
    ``log(1 + exp(beta x)) / beta``, evaluated as ``max(x, 0) + log1p(exp(-beta |x|)) / beta``
    so it cannot overflow (within ``log(2)/beta`` of the hinge).
    """
    if kind == "abs":
        return xp.fabs(x)
    if kind == "smooth-abs":
        return xp.sqrt(x * x + eps * eps) - eps
    if kind == "hinge":
        return xp.fmax(x, 0.0)
    if kind == "smooth-hinge":
        return xp.fmax(x, 0.0) + xp.log1p(xp.exp(-beta * xp.fabs(x))) / beta
    raise ValueError(f"penalty: kind must be abs, smooth-abs, hinge or smooth-hinge, got {kind!r}")


def risk_margin(bk: Any, traj: Trajectory, ctx: CostContext, cfg: CostConfig) -> Any:
    """``R_ij - l_ij`` per obstacle and step (Eq. 20-21), the argument of the risk penalty.

    ``d2 = |C_ij - P_j|`` is the distance from the centre to the AUV's predicted position at
    step j. For the "paper" clearance ``l = d + d1 + d2`` with ``d = |h(psi_c) x (C_ij - P_0)|``
    (distance from the centre to the AUV trajectory line: through the current position along
    the first commanded heading; smooth abs when ``cfg.smooth``) and ``d1 = |C_ij - P_0|``
    (precomputed); otherwise ``l = d2``. Shape: the backend's per-obstacle-step layout.
    """
    xp = bk.xp
    const = bk.obstacle_const
    dx = const(ctx.centre_x) - bk.per_obstacle_step(traj.px, ctx.m)
    dy = const(ctx.centre_y) - bk.per_obstacle_step(traj.py, ctx.m)
    clear = xp.sqrt(dx * dx + dy * dy)
    if cfg.clearance == "paper":
        psi1 = traj.psi_c[0]
        hx = bk.per_obstacle_candidate(xp.cos(psi1))
        hy = bk.per_obstacle_candidate(xp.sin(psi1))
        cross = hx * const(ctx.rel_y) - hy * const(ctx.rel_x)
        kind = "smooth-abs" if cfg.smooth else "abs"
        d = penalty(xp, kind, cross, eps=cfg.smooth_eps, beta=cfg.softplus_beta)
        clear = clear + d + const(ctx.d1)
    return const(ctx.radius) - clear


def risk_term(bk: Any, traj: Trajectory, ctx: CostContext, cfg: CostConfig) -> Any:
    """``sum_ij mask_ij phi(R_ij - l_ij)``, Eq. (20) first sum (see :func:`risk_margin`)."""
    val = penalty(
        bk.xp,
        cfg.effective_phi,
        risk_margin(bk, traj, ctx, cfg),
        eps=cfg.smooth_eps,
        beta=cfg.softplus_beta,
    )
    if ctx.mask is not None:
        val = val * bk.obstacle_const(ctx.mask)
    return bk.total(val)


def heading_term(bk: Any, traj: Trajectory, ctx: CostContext, cfg: CostConfig) -> Any:
    """``sum_c change(wrap(psi_c - psi_{c-1}))`` from the current heading (Eq. 20)."""
    xp = bk.xp
    kind = cfg.effective_change
    if bk.name == "numpy" and len(traj.psi_c) > 1:  # a sequence: all changes at once
        return _changes_numpy(traj.psi_c, ctx.psi0, kind, cfg.smooth_eps, wrap=True)
    acc: Any = 0.0
    prev: Any = ctx.psi0
    for c in traj.psi_c:
        acc = acc + penalty(xp, kind, wrap_angle(xp, c - prev), eps=cfg.smooth_eps, beta=1.0)
        prev = c
    return acc


def _changes_numpy(cmds: list[Any], first: Any, kind: str, eps: float, *, wrap: bool) -> Any:
    """``sum_c change(c - c_prev)`` over stacked commands ``(N, B)``: the loop of
    :func:`heading_term` / :func:`speed_term` vectorised (same operations, summed in the same
    order: ``np.add.reduce`` over the leading axis adds row by row)."""
    c = np.stack(cmds)
    prev = np.empty_like(c)
    prev[0] = first
    prev[1:] = c[:-1]
    d = c - prev
    if wrap:
        d = wrap_angle(NUMPY, d)
    return np.add.reduce(penalty(NUMPY, kind, d, eps=eps, beta=1.0), axis=0)


def speed_term(bk: Any, traj: Trajectory, ctx: CostContext, cfg: CostConfig) -> Any:
    """``sum_c change(V_c - V_{c-1})`` from the current speed (Eq. 20)."""
    xp = bk.xp
    kind = cfg.effective_change
    if bk.name == "numpy" and len(traj.v_c) > 1:
        return _changes_numpy(traj.v_c, ctx.v0, kind, cfg.smooth_eps, wrap=False)
    acc: Any = 0.0
    prev: Any = ctx.v0
    for c in traj.v_c:
        acc = acc + penalty(xp, kind, c - prev, eps=cfg.smooth_eps, beta=1.0)
        prev = c
    return acc


def goal_term(bk: Any, traj: Trajectory, ctx: CostContext, cfg: CostConfig) -> Any:
    """Distance (m) from the predicted AUV position at step N to the predicted target."""
    xp = bk.xp
    dx = bk.last(traj.px) - ctx.target_xn
    dy = bk.last(traj.py) - ctx.target_yn
    eps2 = cfg.smooth_eps**2 if cfg.smooth else 0.0
    return xp.sqrt(dx * dx + dy * dy + eps2)


def fov_term(bk: Any, traj: Trajectory, ctx: CostContext, cfg: CostConfig) -> Any:
    """``hinge(|wrap(psi_c1 - beta)| - alpha/2)``: the next commanded heading outside Eq. (3).

    Only the first command is penalised: the window is the one of the next step (bearing to the
    target predicted one step ahead, from the current position).
    """
    xp = bk.xp
    eps, beta = cfg.smooth_eps, cfg.softplus_beta
    abs_kind, hinge_kind = ("smooth-abs", "smooth-hinge") if cfg.smooth else ("abs", "hinge")
    off = penalty(xp, abs_kind, wrap_angle(xp, traj.psi_c[0] - ctx.fov_centre), eps=eps, beta=beta)
    return penalty(xp, hinge_kind, off - ctx.fov_half, eps=eps, beta=beta)


TERMS: dict[str, Term] = {
    "risk": risk_term,
    "heading": heading_term,
    "speed": speed_term,
    "goal": goal_term,
    "fov": fov_term,
}


def resolve_terms(cfg: CostConfig, ctx: CostContext) -> list[tuple[str, float, Term]]:
    """The active ``(name, weight, term)`` triples: positive weights only; no risk term if M = 0."""
    out = []
    for name, term in TERMS.items():
        w = float(getattr(cfg.weights, name))
        if w > 0.0 and not (name == "risk" and ctx.m == 0):
            out.append((name, w, term))
    return out


def total_cost(
    bk: Any,
    traj: Trajectory,
    ctx: CostContext,
    cfg: CostConfig,
    terms: list[tuple[str, float, Term]] | None = None,
) -> Any:
    """``J = sum_k w_k term_k`` for a trajectory, in the backend's layout (Eq. 20).

    Returns ``0.0`` (a Python float) when no term is active.
    """
    acc: Any = 0.0
    for _, w, term in resolve_terms(cfg, ctx) if terms is None else terms:
        acc = acc + w * term(bk, traj, ctx, cfg)
    return acc

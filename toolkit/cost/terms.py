"""The terms of the SAPF objective, Eq. (20)-(21), each written once for every backend.

Each term is a :class:`Term`: an **inner** map from a
:class:`~toolkit.cost.parameterisation.Trajectory` (in a backend layout, see
:mod:`toolkit.cost.backend`) and the per-step :class:`~toolkit.cost.context.CostContext` to a
block of entries, and an **outer** penalty applied to every entry:

.. math::

    \\mathrm{term}(x) = \\sum_e m_e \\, \\mathrm{outer}(z_e(x) ; o_e), \\qquad
    J(x) = \\sum_k w_k \\, \\mathrm{term}_k(x)

(``m_e`` the entry weights, e.g. the risk mask; ``o_e`` an offset of the outer function). The
numpy batch (``evaluate``), the compiled CasADi cost (:mod:`toolkit.cost.compiled`: gradients,
Hessians, MPC, the C kernel) and the QP's convex model (each outer replaced by its convex,
non-smooth base, each inner linearised) are all derived from this one definition, so they
cannot drift. Adding a term is one entry in :data:`TERMS` (and its weight in
:class:`~toolkit.cost.config.Weights`).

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
``approach``
    ``sum_i hinge(R_iN - d_cpa,i)`` over every obstacle in view (the risk term's mask does not
    apply): beyond the horizon (not in Eq. 20). The AUV and each obstacle carried on from step
    N at their step-N velocities; ``d_cpa,i`` their closest distance within
    ``CostConfig.approach_horizon`` seconds (weight 10 by default; 0 removes it).
``fov``
    ``hinge(|wrap(psi_c1 - beta)| - alpha/2)``: how far the next commanded heading leaves the
    Eq. (3) window ``beta +- alpha/2`` (:func:`toolkit.vehicle.fov_heading_window`, bearing
    ``beta`` from the current AUV position to the target predicted one step ahead).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from toolkit.cost.config import CostConfig
from toolkit.cost.context import CostContext
from toolkit.cost.parameterisation import Trajectory
from toolkit.ops import wrap_angle

__all__ = [
    "OUTER_KINDS",
    "TERMS",
    "Settings",
    "Term",
    "approach_margin",
    "convex_outer",
    "outer",
    "outer_value",
    "penalty",
    "resolve_terms",
    "risk_margin",
    "term_value",
    "total_cost",
]


def penalty(xp: Any, kind: str, x: Any, *, eps: Any, beta: Any) -> Any:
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


#: Outer functions of the terms: ``z -> outer(z; o)``, and the convex non-smooth base of each
#: (the QP's model keeps the base and linearises the inner map).
OUTER_KINDS: dict[str, str] = {
    "abs": "abs",
    "smooth-abs": "abs",
    "hinge": "hinge",
    "smooth-hinge": "hinge",
    "linear": "linear",
    "hinge-abs": "hinge-abs",
    "smooth-hinge-abs": "hinge-abs",
}


def convex_outer(kind: str) -> str:
    """The convex base of an outer kind: ``abs``, ``hinge``, ``linear`` or ``hinge-abs``."""
    try:
        return OUTER_KINDS[kind]
    except KeyError:
        raise ValueError(
            f"outer: kind must be one of {sorted(OUTER_KINDS)}, got {kind!r}"
        ) from None


def outer(xp: Any, kind: str, z: Any, offset: Any, *, eps: Any, beta: Any) -> Any:
    """Outer function ``outer(z; offset)`` elementwise (:data:`OUTER_KINDS`).

    The penalties of :func:`penalty` ignore ``offset``; ``"linear"`` is ``z``;
    ``"hinge-abs"`` is ``max(|z| - offset, 0)`` and ``"smooth-hinge-abs"`` its smooth form
    ``smooth-hinge(smooth-abs(z) - offset)``.
    """
    if kind in ("abs", "smooth-abs", "hinge", "smooth-hinge"):
        return penalty(xp, kind, z, eps=eps, beta=beta)
    if kind == "linear":
        return z
    if kind in ("hinge-abs", "smooth-hinge-abs"):
        a, h = ("smooth-abs", "smooth-hinge") if kind == "smooth-hinge-abs" else ("abs", "hinge")
        return penalty(xp, h, penalty(xp, a, z, eps=eps, beta=beta) - offset, eps=eps, beta=beta)
    raise ValueError(f"outer: kind must be one of {sorted(OUTER_KINDS)}, got {kind!r}")


def outer_value(kind: str, z: np.ndarray, weight: np.ndarray, offset: np.ndarray) -> float:
    """``sum weight * outer(z; offset)`` of a convex base kind, numerically (the QP's model)."""
    if kind == "square":
        return float(np.dot(weight, z * z))
    if kind not in ("abs", "hinge", "linear", "hinge-abs"):
        raise ValueError(f"outer_value: kind must be abs, hinge, linear or hinge-abs, got {kind!r}")
    from toolkit.ops import NUMPY

    return float(np.dot(weight, outer(NUMPY, kind, z, offset, eps=0.0, beta=1.0)))


@dataclass(frozen=True)
class Settings:
    """What a term may read besides the trajectory and the context.

    The term *choices* (which penalty, which clearance, smooth or not) are structure; ``eps``
    and ``beta`` are numbers (floats for numpy, parameters of the compiled cost).

    Attributes
    ----------
    phi : str
        Effective risk penalty (``CostConfig.effective_phi``).
    change : str
        Effective change penalty (``CostConfig.effective_change``).
    clearance : str
        ``CostConfig.clearance``.
    smooth : bool
        ``CostConfig.smooth``.
    eps, beta : float or symbol
        ``CostConfig.smooth_eps`` and ``CostConfig.softplus_beta``.
    """

    phi: str
    change: str
    clearance: str
    smooth: bool
    eps: Any
    beta: Any

    @staticmethod
    def choices(cfg: CostConfig) -> tuple[str, str, str, bool]:
        """The structural part of ``cfg``: ``(phi, change, clearance, smooth)``, effective."""
        return (cfg.effective_phi, cfg.effective_change, cfg.clearance, cfg.smooth)

    @classmethod
    def of(cls, cfg: CostConfig, eps: Any = None, beta: Any = None) -> Settings:
        """The settings of ``cfg`` (numbers from ``cfg`` unless given)."""
        return cls(
            *cls.choices(cfg),
            eps=cfg.smooth_eps if eps is None else eps,
            beta=cfg.softplus_beta if beta is None else beta,
        )


Inner = Callable[[Any, Trajectory, CostContext, Settings], Any]


def _none(ctx: CostContext) -> None:
    del ctx


def _always(ctx: CostContext) -> bool:
    del ctx
    return True


@dataclass(frozen=True)
class Term:
    """One term of Eq. (20): ``sum_e m_e outer(inner_e; offset_e)``.

    Attributes
    ----------
    name : str
        Name, also the name of its weight in :class:`~toolkit.cost.config.Weights`.
    inner : callable
        ``(bk, traj, ctx, settings) -> entries`` in the backend's layout (per candidate, per
        step or per obstacle-step); smooth almost everywhere.
    outer : callable
        ``settings -> kind`` (:data:`OUTER_KINDS`).
    offset : callable
        ``ctx -> offset`` of the outer function (``None``: none).
    entry_weight : callable
        ``ctx -> m`` per obstacle-step constant (``None``: every entry weighs 1).
    active : callable
        ``ctx -> bool``: whether the term exists for this context (the risk needs M > 0).
    """

    name: str
    inner: Inner
    outer: Callable[[Settings], str]
    offset: Callable[[CostContext], Any] = _none
    entry_weight: Callable[[CostContext], Any] = _none
    active: Callable[[CostContext], bool] = _always


def risk_margin(bk: Any, traj: Trajectory, ctx: CostContext, s: Settings) -> Any:
    """``R_ij - l_ij`` per obstacle and step (Eq. 20-21), the inner map of the risk term.

    ``d2 = |C_ij - P_j|`` is the distance from the centre to the AUV's predicted position at
    step j. For the "paper" clearance ``l = d + d1 + d2`` with ``d = |h(psi_c) x (C_ij - P_0)|``
    (distance from the centre to the AUV trajectory line: through the current position along
    the first commanded heading; smooth abs when ``smooth``) and ``d1 = |C_ij - P_0|``
    (precomputed); otherwise ``l = d2``. Shape: the backend's per-obstacle-step layout.
    """
    xp = bk.xp
    const = bk.obstacle_const
    dx = const(ctx.centre_x) - bk.per_obstacle_step(traj.px, ctx.m)
    dy = const(ctx.centre_y) - bk.per_obstacle_step(traj.py, ctx.m)
    clear = xp.sqrt(dx * dx + dy * dy)
    if s.clearance == "paper":
        psi1 = traj.psi_c[0]
        hx = bk.per_obstacle_candidate(xp.cos(psi1))
        hy = bk.per_obstacle_candidate(xp.sin(psi1))
        cross = hx * const(ctx.rel_y) - hy * const(ctx.rel_x)
        kind = "smooth-abs" if s.smooth else "abs"
        d = penalty(xp, kind, cross, eps=s.eps, beta=s.beta)
        clear = clear + d + const(ctx.d1)
    return const(ctx.radius) - clear


def _heading_changes(bk: Any, traj: Trajectory, ctx: CostContext, s: Settings) -> Any:
    """``wrap(psi_c - psi_{c-1})`` per command, from the current heading."""
    return wrap_angle(bk.xp, bk.changes(traj.psi_c, ctx.psi0))


def _speed_changes(bk: Any, traj: Trajectory, ctx: CostContext, s: Settings) -> Any:
    """``V_c - V_{c-1}`` per command, from the current speed."""
    return bk.changes(traj.v_c, ctx.v0)


def _goal_distance(bk: Any, traj: Trajectory, ctx: CostContext, s: Settings) -> Any:
    """Distance (m) from the predicted AUV position at step N to the predicted target
    (``sqrt(|.|^2 + eps^2)`` when smooth)."""
    dx = bk.last(traj.px) - ctx.target_xn
    dy = bk.last(traj.py) - ctx.target_yn
    eps2 = s.eps * s.eps if s.smooth else 0.0
    return bk.xp.sqrt(dx * dx + dy * dy + eps2)


def approach_margin(bk: Any, traj: Trajectory, ctx: CostContext, s: Settings) -> Any:
    """``R_iN - d_cpa,i`` per obstacle, the inner map of the ``approach`` term.

    From step N the AUV is carried on at its predicted step-N velocity
    ``v_N (cos psi_N, sin psi_N)`` and obstacle i at its velocity over the last prediction
    step; ``d_cpa,i = |r + w t*|`` with ``r`` the relative position at step N, ``w`` the
    relative velocity and ``t* = clip(-r.w / |w|^2, 0, T)``, ``T = approach_horizon``: the
    closest approach within T seconds past the horizon (when smooth: ``sqrt(|.|^2 + eps^2)``,
    and the clip by two softplus clamps of ``CostConfig.softplus_beta``).
    It sees the end of a race that the N-step horizon cuts off. Shape: the backend's
    per-obstacle layout (one entry per obstacle).
    """
    xp = bk.xp
    const = bk.obstacle_const
    px = bk.last(traj.px)
    py = bk.last(traj.py)
    psi = bk.last(traj.psi)
    v = bk.last(traj.v)
    rx = px - const(ctx.obs_xn)
    ry = py - const(ctx.obs_yn)
    wx = v * xp.cos(psi) - const(ctx.obs_vxn)
    wy = v * xp.sin(psi) - const(ctx.obs_vyn)
    t = -(rx * wx + ry * wy) / (wx * wx + wy * wy + 1e-9)
    if s.smooth:  # softplus clamps, so that the smooth variant has no kink at 0 or T
        t = penalty(xp, "smooth-hinge", t, eps=s.eps, beta=s.beta)
        t = ctx.approach_horizon - penalty(
            xp, "smooth-hinge", ctx.approach_horizon - t, eps=s.eps, beta=s.beta
        )
    else:
        t = xp.fmin(xp.fmax(t, 0.0), ctx.approach_horizon)
    dx = rx + wx * t
    dy = ry + wy * t
    eps2 = s.eps * s.eps if s.smooth else 0.0
    return const(ctx.approach_radius) - xp.sqrt(dx * dx + dy * dy + eps2)


def _fov_offset(bk: Any, traj: Trajectory, ctx: CostContext, s: Settings) -> Any:
    """``wrap(psi_c1 - beta)``: the next commanded heading relative to the Eq. (3) window's
    centre (only the first command: the window is the next step's)."""
    return wrap_angle(bk.xp, traj.psi_c[0] - ctx.fov_centre)


TERMS: dict[str, Term] = {
    t.name: t
    for t in (
        Term(
            "risk",
            risk_margin,
            lambda s: s.phi,
            entry_weight=lambda ctx: ctx.mask,
            active=lambda ctx: ctx.m > 0,
        ),
        Term("heading", _heading_changes, lambda s: s.change),
        Term("speed", _speed_changes, lambda s: s.change),
        Term("goal", _goal_distance, lambda s: "linear"),
        Term(
            "approach",
            approach_margin,
            lambda s: "smooth-hinge" if s.smooth else "hinge",
            active=lambda ctx: ctx.m > 0,
        ),
        Term(
            "fov",
            _fov_offset,
            lambda s: "smooth-hinge-abs" if s.smooth else "hinge-abs",
            offset=lambda ctx: ctx.fov_half,
        ),
    )
}


def resolve_terms(cfg: CostConfig, ctx: CostContext) -> list[Term]:
    """The active terms, in :data:`TERMS` order: positive weight and ``Term.active``."""
    out = []
    for name, term in TERMS.items():
        if float(getattr(cfg.weights, name, 0.0)) > 0.0 and term.active(ctx):
            out.append(term)
    return out


def term_value(bk: Any, term: Term, traj: Trajectory, ctx: CostContext, s: Settings) -> Any:
    """Unweighted value of one term, ``sum_e m_e outer(inner_e; offset_e)`` (backend layout:
    per candidate)."""
    val = outer(
        bk.xp, term.outer(s), term.inner(bk, traj, ctx, s), term.offset(ctx), eps=s.eps,
        beta=s.beta,
    )  # fmt: skip
    m = term.entry_weight(ctx)
    if m is not None:
        val = val * bk.obstacle_const(m)
    return bk.total(val)


def total_cost(
    bk: Any,
    traj: Trajectory,
    ctx: CostContext,
    s: Settings,
    terms: list[Term],
    weights: dict[str, Any],
) -> Any:
    """``J = sum_k w_k term_k`` for a trajectory, in the backend's layout (Eq. 20).

    ``weights`` maps each term's name to its weight (floats, or parameters of the compiled
    cost). Returns ``0.0`` (a Python float) when no term is active.
    """
    acc: Any = 0.0
    for term in terms:
        acc = acc + weights[term.name] * term_value(bk, term, traj, ctx, s)
    return acc

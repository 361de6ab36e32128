"""Velocity obstacles (Fiorini and Shiller 1998) for the tracked, moving obstacles.

For obstacle ``i`` at (estimated) position ``p_i`` with velocity ``v_i``, seen from the AUV at
``p`` with the widened radius ``R_i`` (:class:`~toolkit.planners._common.SafetyRadiusConfig`),
the velocity obstacle over the horizon ``tau`` is the set of AUV velocities ``v`` whose
relative velocity ``w = v - v_i`` brings the AUV within ``R_i`` of the obstacle before
``tau``:

.. math::

    VO_i^\\tau = \\{ v : \\exists\\, t \\in [0, \\tau],\\ |d_i - (v - v_i)\\, t| < R_i \\},
    \\qquad d_i = p_i - p,

the collision cone of half-angle :math:`\\arcsin(R_i / |d_i|)` about :math:`d_i`, with apex
``v_i`` and truncated at relative speeds below ``(|d_i| - R_i) / tau`` along its axis. It is
evaluated through the time to collision, the smallest root of
:math:`|d - w t|^2 = R^2`: ``v`` is in the cone when that root lies in ``[0, tau]``. An
obstacle already within ``R_i`` (``|d_i| <= R_i``) forbids every velocity that closes on it
(``w . d_i > 0``).

Obstacles move with their tracked velocity (linear extrapolation of
``obs.obstacles.estimate()``), as in Fiorini and Shiller's linear VO.

The command is the admissible velocity closest (Euclidean, m/s) to the preferred one, the
cruise speed towards the tracked target. Admissible: heading within ``max_yaw_rate * dt`` of
the current heading (what the yaw-rate limit turns through in one step), commanded speed in
``[0, max_speed]`` (a speed *command*: the speed lag follows it, so the speed window is not
narrowed to the one-step reach as DWA's is); sampled on a
polar grid of ``n_headings`` x ``n_speeds`` plus the preferred velocity projected into that
window. Ties (candidates within ``tie_tol`` of the best distance) go to the most starboard
(clockwise) heading, as COLREG rule 14 asks of a head-on encounter and the paper's AUV does
in scenario 2. When every candidate is inside some cone, the one with the latest first
collision is taken (ties again by distance, then starboard).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, StrictInt

from toolkit.planners._common import (
    MAX_DISTANCE_M,
    SafetyRadiusConfig,
    bearing,
    cruise_speed,
    signed_offset,
)
from toolkit.planners.base import Command, Observation

__all__ = [
    "MODE_BLOCKED",
    "MODE_DEFLECT",
    "MODE_FREE",
    "SEARCH_SPACE",
    "VoConfig",
    "VoPlanner",
    "collision_time",
]

#: The tuning space of ``auvoa tune --planner vo`` (plain dicts; ``studies.tune``).
SEARCH_SPACE: tuple[dict[str, Any], ...] = (
    {"name": "planner.horizon_s", "low": 2.0, "high": 20.0, "log": True},
    {"name": "planner.safety.margin", "low": 0.0, "high": 2.0},
    {"name": "planner.safety.sqrt_scale", "low": 0.0, "high": 4.0},
)

#: ``Command.info["mode"]`` values.
MODE_FREE = 0  #: the preferred velocity is outside every cone
MODE_DEFLECT = 1  #: the closest free velocity differs from the preferred one
MODE_BLOCKED = 2  #: no free admissible velocity: latest first collision taken


class VoSafety(SafetyRadiusConfig):
    """The widening of VO's cones; defaults of the documented set (a partial ``--set
    planner.safety.X`` keeps the others)."""

    margin: float = Field(
        default=0.65, ge=0.0, le=MAX_DISTANCE_M, description="added to the safety radius, m"
    )
    sqrt_scale: float = Field(default=0.5, ge=0.0, le=1e3, description="c of 'sqrt', -")


class VoConfig(BaseModel):
    """Parameters of the velocity-obstacle planner.

    The defaults are the one documented set, chosen once with
    ``auvoa tune --config studies/configs/tune/vo.toml`` (best of 27 trials, rounded; see
    ``docs/planners.md``).

    Attributes
    ----------
    horizon_s : float
        Time horizon ``tau`` of the truncated cones, s.
    safety : SafetyRadiusConfig
        How each cone is widened (margin, optional track uncertainty).
    n_headings, n_speeds : int
        Polar candidate grid over the admissible window.
    tie_tol : float
        Candidates within this distance (m/s) of the best are tied; the starboard-most wins.
    cruise_speed : float or None
        Preferred speed, m/s; ``None`` = ``VehicleParams.cruise_speed``.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    horizon_s: float = Field(default=5.6, gt=0.0, le=600.0)
    safety: VoSafety = Field(default_factory=lambda: VoSafety())
    n_headings: StrictInt = Field(default=41, ge=3, le=721)
    n_speeds: StrictInt = Field(default=6, ge=1, le=101)
    tie_tol: float = Field(default=1e-6, ge=0.0, le=1e3)
    cruise_speed: float | None = Field(default=None, ge=0.0, le=1e3)


def collision_time(d: np.ndarray, w: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Time until relative motion ``d - w t`` first comes within ``radius`` (``inf``: never).

    Parameters
    ----------
    d : ndarray, shape (..., 2)
        Obstacle position relative to the AUV, m.
    w : ndarray, shape (..., 2)
        AUV velocity relative to the obstacle, m/s.
    radius : ndarray, shape (...)
        Radius, m.

    Returns
    -------
    ndarray, shape (...)
        Smallest ``t >= 0`` with ``|d - w t| <= radius``, s; 0 when already inside and
        closing (``w . d > 0``), ``inf`` when inside and not closing, or never reached.
    """
    a = np.sum(w * w, axis=-1)
    b = np.sum(d * w, axis=-1)  # half the linear coefficient, sign flipped: |d|^2 - 2 b t + a t^2
    c = np.sum(d * d, axis=-1) - radius**2
    disc = b * b - a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (b - np.sqrt(np.maximum(disc, 0.0))) / a
    outside = c > 0
    hit = outside & (disc > 0) & (b > 0) & (a > 0)
    t = np.where(hit, t, np.inf)
    return np.where(~outside, np.where(b > 0, 0.0, np.inf), t)


class VoPlanner:
    """Velocity obstacles over the tracked obstacles (:mod:`toolkit.planners.vo`)."""

    name = "vo"

    def __init__(self, config: VoConfig | None = None) -> None:
        self.config = config or VoConfig()

    def reset(self, *, rng: np.random.Generator) -> None:  # deterministic: rng unused
        del rng

    def candidates(self, obs: Observation, psi_pref: float, v_pref: float) -> np.ndarray:
        """Admissible (heading, speed) candidates, shape (C, 2): a polar grid over the one-step
        window and the preferred velocity projected into it (its first row)."""
        c = self.config
        psi, params = obs.auv.psi, obs.vehicle
        half = min(params.max_yaw_rate * obs.dt, math.pi)
        off = float(np.clip(signed_offset(np.array(psi_pref), psi), -half, half))
        heads = psi + np.linspace(-half, half, c.n_headings)
        speeds = np.linspace(0.0, params.max_speed, c.n_speeds + 1)[1:]
        grid = np.stack(np.meshgrid(heads, speeds, indexing="ij"), axis=-1).reshape(-1, 2)
        first = np.array([[psi + off, min(v_pref, params.max_speed)]])
        stop = np.array([[psi, 0.0]])
        return np.concatenate([first, grid, stop])

    def plan(self, obs: Observation) -> Command:
        c = self.config
        p = obs.auv.position
        target = np.asarray(obs.target.estimate().position, dtype=float)[0]
        psi_pref = bearing(p, target, obs.auv.psi)
        v_pref = cruise_speed(obs, c.cruise_speed)
        cand = self.candidates(obs, psi_pref, v_pref)
        vel = cand[:, 1:2] * np.stack([np.cos(cand[:, 0]), np.sin(cand[:, 0])], axis=1)
        pref = v_pref * np.array([math.cos(psi_pref), math.sin(psi_pref)])

        est = obs.obstacles.estimate()
        pos = np.asarray(est.position, dtype=float).reshape(-1, 2)
        m = pos.shape[0]
        if m:
            radius = c.safety.radius(obs.obstacle_radii, est.position_cov)
            d = pos - p  # (M, 2)
            w = vel[:, None, :] - np.asarray(est.velocity, dtype=float)[None, :, :]  # (C, M, 2)
            t_hit = collision_time(d[None], w, radius[None]).min(axis=1)  # (C,)
        else:
            radius = np.zeros(0)
            t_hit = np.full(cand.shape[0], np.inf)
        free = t_hit > c.horizon_s
        dist = np.hypot(*(vel - pref).T)
        side = signed_offset(cand[:, 0], psi_pref)  # negative = starboard of preferred
        if free.any():
            pool = free & (dist <= dist[free].min() + c.tie_tol)
            mode = MODE_FREE if free[0] and dist[0] <= c.tie_tol else MODE_DEFLECT
        else:
            late = t_hit >= t_hit.max() - 1e-9
            pool = late & (dist <= dist[late].min() + c.tie_tol)
            mode = MODE_BLOCKED
        idx = np.flatnonzero(pool)
        k = int(idx[np.argmin(side[idx])])
        info: dict[str, Any] = {
            "mode": mode,
            "free": float(free.sum()),
            "deviation": float(dist[k]),
            "time_to_collision": float(min(t_hit[k], 1e9)),
            "radius": radius.copy(),
        }
        return Command(psi_c=float(cand[k, 0]), v_c=float(cand[k, 1]), info=info)

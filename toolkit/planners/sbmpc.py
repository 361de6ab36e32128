"""Scenario-based MPC (Johansen, Perez and Cristofaro 2016, "SB-MPC").

A finite set of *control behaviours* (scenarios) ``k``: a course offset ``chi_k`` added to the
nominal course and a speed factor ``P_k`` applied to the nominal speed, each held over the
horizon. The nominal course is the bearing to the tracked target, the nominal speed the cruise
speed. Each behaviour is simulated with the vehicle model (:func:`toolkit.vehicle.rollout`)
against the tracked obstacles' predictions (``obs.obstacles.predict(n_steps)``), and the
behaviour of least cost is applied for one step. The cost is Johansen et al.'s Eq. (5)-(9)
without the COLREG terms:

.. math::

    H_k = \\max_i \\max_{t \\in D} C_i^k(t)\\, R_i^k(t) + f(P_k, \\chi_k) + g(P_k, \\chi_k),

    R_i^k(t) = \\frac{1}{t^{p}} \\left(\\frac{d_i^{safe}(t)}{d_i^k(t)}\\right)^q
    \\ \\text{if}\\ d_i^k(t) \\le d_i^{close}(t),\\ \\text{else } 0,
    \\qquad C_i^k(t) = K_{coll} |v^k(t) - v_i(t)|^2,

    f = k_P (1 - P_k) + k_\\chi \\chi_k^2, \\qquad
    g = k_{\\Delta P} |P_k - P_{last}| + k_{\\Delta\\chi} (\\chi_k - \\chi_{last})^2,

``D`` the prediction times ``dt, 2 dt, ..., n_steps dt``, ``d_i^k(t)`` the distance between
the AUV's and obstacle ``i``'s predicted centres, ``d_safe = R_i`` (the widened radius of
:class:`~toolkit.planners._common.SafetyRadiusConfig`, per step) and
``d_close = R_i + close_distance``, ``v_i`` the obstacle's predicted velocity (finite
differences of its prediction). ``k_chi`` and ``k_dchi`` take their starboard or port value by
the sign of the offset (negative = clockwise = starboard; port weights larger: COLREG rules
14-15 prefer starboard turns); equal costs go to the starboard-most offset. The COLREG
violation and transitional terms (``kappa``, ``lambda``) need an encounter classification and
are left out (weight 0).

Over the same predictions SB-MPC is an exhaustive search on a coarse grid, the brute-force
peer of the continuous Eq. (20) optimisers of SCD-SAPF (``docs/planners.md``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from toolkit.ops import NUMPY
from toolkit.planners._common import SafetyRadiusConfig, bearing, cruise_speed
from toolkit.planners.base import Command, Observation
from toolkit.vehicle import rollout

__all__ = ["SbmpcConfig", "SbmpcPlanner", "behaviour_costs"]

_OFFSETS_DEG = [-90.0, -75.0, -60.0, -45.0, -30.0, -15.0, 0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 90.0]


class SbmpcSafety(SafetyRadiusConfig):
    """SB-MPC's ``d_safe``; defaults of the documented set."""

    margin: float = Field(default=1.0, ge=0.0, description="added to the safety radius, m")


class SbmpcConfig(BaseModel):
    """Parameters of SB-MPC, in Johansen et al.'s symbols.

    The defaults are the one documented set: Johansen et al.'s weights (port course weight
    twice the starboard one), distances at AUV scale. ``auvoa tune --config
    studies/configs/tune/sbmpc.toml`` found a better objective on families-small with
    ``k_p < k_dp``, which makes a stop absorbing (from ``P_last = 0`` staying costs ``k_p``,
    leaving at least ``k_dp``): it deadlocked in every noise-free paper scenario, so it was
    not adopted (``docs/planners.md``). Keep ``k_p > k_dp`` when ``0`` is a speed factor.

    Attributes
    ----------
    n_steps, substeps : int
        Horizon (planner steps) and Simpson panels per step of the rollouts.
    course_offsets_deg : list of float
        Course offsets ``chi_k``, degrees (CCW positive: negative offsets turn to starboard).
    speed_factors : list of float
        Speed factors ``P_k`` in [0, 1] of the nominal speed (the AUV does not reverse).
    p, q : float
        Exponents of the time discount and the distance ratio in ``R``.
    k_coll : float
        ``K_coll`` of ``C = K_coll |dv|^2``, s^2/m^2.
    close_distance : float
        ``d_close - d_safe``, m: the distance beyond the widened radius within which ``R`` counts.
    k_p, k_dp : float
        Weights of the speed deviation and of its change.
    k_chi_starboard, k_chi_port, k_dchi_starboard, k_dchi_port : float
        Weights (1/rad^2) of the course deviation and of its change, by side.
    safety : SafetyRadiusConfig
        ``d_safe`` (widened radius).
    cruise_speed : float or None
        Nominal speed, m/s; ``None`` = ``VehicleParams.cruise_speed``.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    n_steps: int = Field(default=20, ge=1, le=400)
    substeps: int = Field(default=1, ge=1, le=20)
    course_offsets_deg: list[float] = Field(default_factory=lambda: list(_OFFSETS_DEG))
    speed_factors: list[float] = Field(default_factory=lambda: [0.0, 0.5, 1.0])
    p: float = Field(default=1.0, ge=0.0, le=4.0)
    q: float = Field(default=4.0, ge=0.0, le=16.0)
    k_coll: float = Field(default=0.5, ge=0.0)
    close_distance: float = Field(default=5.0, ge=0.0)
    k_p: float = Field(default=2.5, ge=0.0)
    k_dp: float = Field(default=2.0, ge=0.0)
    k_chi_starboard: float = Field(default=1.3, ge=0.0)
    k_chi_port: float = Field(default=2.6, ge=0.0)
    k_dchi_starboard: float = Field(default=0.9, ge=0.0)
    k_dchi_port: float = Field(default=1.2, ge=0.0)
    safety: SbmpcSafety = Field(default_factory=lambda: SbmpcSafety())
    cruise_speed: float | None = Field(default=None, ge=0.0)

    @field_validator("course_offsets_deg")
    @classmethod
    def _offsets(cls, v: list[float]) -> list[float]:
        if not v:
            raise ValueError("needs at least one course offset")
        if any(abs(x) > 180.0 for x in v):
            raise ValueError(f"course offsets must lie in [-180, 180] degrees, got {v}")
        return v

    @field_validator("speed_factors")
    @classmethod
    def _factors(cls, v: list[float]) -> list[float]:
        if not v:
            raise ValueError("needs at least one speed factor")
        if any(not 0.0 <= x <= 1.0 for x in v):
            raise ValueError(f"speed factors must lie in [0, 1], got {v}")
        return v


def behaviour_costs(
    config: SbmpcConfig,
    *,
    chi: np.ndarray,
    factor: np.ndarray,
    auv_xy: np.ndarray,
    auv_vel: np.ndarray,
    obstacles: np.ndarray,
    obstacle_vel: np.ndarray,
    radii: np.ndarray,
    dt: float,
    last: tuple[float, float],
) -> tuple[np.ndarray, np.ndarray]:
    """The SB-MPC cost ``H_k`` of each behaviour, and its collision-risk part.

    Parameters
    ----------
    config : SbmpcConfig
    chi, factor : ndarray, shape (B,)
        Course offsets (rad, CCW) and speed factors of the behaviours.
    auv_xy, auv_vel : ndarray, shape (B, N, 2)
        Predicted AUV positions (m) and velocities (m/s) at ``dt, ..., N dt``.
    obstacles, obstacle_vel : ndarray, shape (M, N, 2)
        Predicted obstacle positions and velocities at the same times.
    radii : ndarray, shape (M, N)
        ``d_safe`` per obstacle and time, m.
    dt : float
        Step, s.
    last : (float, float)
        ``(chi_last, P_last)``: the behaviour applied at the previous step.

    Returns
    -------
    H, risk : ndarray, shape (B,)
    """
    c = config
    n = auv_xy.shape[1]
    if obstacles.shape[0]:
        rel = auv_xy[:, None] - obstacles[None]  # (B, M, N, 2)
        d = np.maximum(np.hypot(rel[..., 0], rel[..., 1]), 1e-9)
        dv = auv_vel[:, None] - obstacle_vel[None]
        cost_coll = c.k_coll * np.sum(dv * dv, axis=-1)
        t = dt * np.arange(1, n + 1)
        r = np.where(d <= radii + c.close_distance, (radii / d) ** c.q / t**c.p, 0.0)  # (B, M, N)
        risk = (cost_coll * r).max(axis=(1, 2))
    else:
        risk = np.zeros(chi.shape[0])
    chi_last, p_last = last
    starboard = chi < 0
    k_chi = np.where(starboard, c.k_chi_starboard, c.k_chi_port)
    dchi = chi - chi_last
    k_dchi = np.where(dchi < 0, c.k_dchi_starboard, c.k_dchi_port)
    f = c.k_p * (1.0 - factor) + k_chi * chi**2
    g = c.k_dp * np.abs(factor - p_last) + k_dchi * dchi**2
    return risk + f + g, risk


class SbmpcPlanner:
    """SB-MPC over the tracked obstacles' predictions (:mod:`toolkit.planners.sbmpc`)."""

    name = "sbmpc"

    def __init__(self, config: SbmpcConfig | None = None) -> None:
        self.config = config or SbmpcConfig()
        offsets = np.deg2rad(np.asarray(self.config.course_offsets_deg, dtype=float))
        factors = np.asarray(self.config.speed_factors, dtype=float)
        grid = np.stack(np.meshgrid(offsets, factors, indexing="ij"), axis=-1).reshape(-1, 2)
        self._chi, self._factor = grid[:, 0].copy(), grid[:, 1].copy()
        self._last = (0.0, 1.0)

    def reset(self, *, rng: np.random.Generator) -> None:
        """Start an episode: the previous behaviour is the nominal one (no offset, full speed)."""
        del rng  # deterministic
        self._last = (0.0, 1.0)

    def plan(self, obs: Observation) -> Command:
        c = self.config
        n, auv, params = c.n_steps, obs.auv, obs.vehicle
        target = np.asarray(obs.target.estimate().position, dtype=float)[0]
        chi_d = bearing(auv.position, target, auv.psi)
        u_d = cruise_speed(obs, c.cruise_speed)
        psi_c = chi_d + self._chi
        v_c = u_d * self._factor
        px, py, ps, vv = rollout(
            NUMPY, auv.x, auv.y, auv.psi, auv.v, psi_c, v_c,
            dt=obs.dt, n_steps=n, params=params, substeps=c.substeps,
        )  # fmt: skip
        auv_xy = np.stack([px, py], axis=-1)
        auv_vel = np.stack([vv * np.cos(ps), vv * np.sin(ps)], axis=-1)
        pred = obs.obstacles.predict(n)
        pos = np.asarray(pred.position, dtype=float)
        radii = (
            c.safety.radius(obs.obstacle_radii, pred.position_cov)[:, 1:]
            if pos.shape[0]
            else np.zeros((0, n))
        )
        h, risk = behaviour_costs(
            c, chi=self._chi, factor=self._factor, auv_xy=auv_xy, auv_vel=auv_vel,
            obstacles=pos[:, 1:], obstacle_vel=np.diff(pos, axis=1) / obs.dt, radii=radii,
            dt=obs.dt, last=self._last,
        )  # fmt: skip
        idx = np.flatnonzero(h <= h.min() + 1e-12)
        k = int(idx[np.argmin(self._chi[idx])])
        self._last = (float(self._chi[k]), float(self._factor[k]))
        info: dict[str, Any] = {
            "course_offset": float(self._chi[k]),
            "speed_factor": float(self._factor[k]),
            "H": float(h[k]),
            "risk": float(risk[k]),
        }
        return Command(
            psi_c=float(math.remainder(psi_c[k], 2 * math.pi)), v_c=float(v_c[k]), info=info
        )

"""The dynamic window (Fox, Burgard and Thrun 1997), adapted to the Eq. (1) vehicle.

The Eq. (1) AUV is commanded by a heading and a speed, which first-order lags follow (the
heading at most at ``r_max``). The *dynamic window* is the set of commands the vehicle can
reach within one step ``dt`` from its current state:

.. math::

    \\psi_c \\in [\\psi - r_{max}\\,dt,\\ \\psi + r_{max}\\,dt], \\qquad
    V_c \\in [V e^{-dt/\\tau_V},\\ V e^{-dt/\\tau_V} + V_{max}(1 - e^{-dt/\\tau_V})]
    \\cap [0, V_{max}],

headings within what the yaw-rate limit turns through in one step, speeds the speed lag
reaches in one step from ``V`` with commands in ``[0, V_max]``. It is sampled on an
``n_headings`` x ``n_speeds`` grid. Each candidate is held for ``n_steps`` steps and rolled out
with the vehicle model (:func:`toolkit.vehicle.rollout`, the simulator's own integration) against
the tracked obstacles' predictions (``obs.obstacles.predict(n_steps)``). As in Fox et al., a
candidate whose path meets an obstacle (its widened radius) is not admissible, and the
admissible ones are scored by

.. math::

    G = w_h\\, \\mathrm{heading} + w_c\\, \\mathrm{clearance} + w_v\\, \\mathrm{velocity},

each term in [0, 1]: ``heading = 1 - |theta| / pi``, ``theta`` the angle between the AUV's
heading after ``heading_step`` steps and the bearing from there to the target's prediction at
that time (Fox et al. score the position reached over the next interval: ``heading_step = 1``;
scored at the horizon's end, a pursuer prefers to trail the target rather than overshoot it); ``clearance = min(c, clearance_cap) / clearance_cap``, ``c`` the smallest distance
to any obstacle's widened radius along the path; ``velocity = V_c / V_max``. Fox et al. smooth
the terms over the window; here they are not smoothed. Ties go to the most starboard
(clockwise) heading. When no candidate is admissible, the one with the largest clearance
(deepest intrusion least deep) is taken.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from toolkit.ops import NUMPY
from toolkit.planners._common import SafetyRadiusConfig, path_clearance, signed_offset
from toolkit.planners.base import Command, Observation
from toolkit.vehicle import VehicleParams, VehicleState, rollout

__all__ = ["MODE_ADMISSIBLE", "MODE_BLOCKED", "DwaConfig", "DwaPlanner", "dynamic_window"]

MODE_ADMISSIBLE = 0  #: best admissible candidate taken
MODE_BLOCKED = 1  #: no admissible candidate: the largest clearance taken


class DwaWeights(BaseModel):
    """Weights of the score ``G`` (each term normalised to [0, 1])."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    heading: float = Field(default=4.8, ge=0.0)
    clearance: float = Field(default=0.09, ge=0.0)
    velocity: float = Field(default=0.56, ge=0.0)


class DwaSafety(SafetyRadiusConfig):
    """DWA's widened radii; defaults of the documented set."""

    margin: float = Field(default=1.8, ge=0.0, description="added to the safety radius, m")


class DwaConfig(BaseModel):
    """Parameters of the dynamic-window planner.

    The defaults are the one documented set, chosen once with
    ``auvoa tune --config studies/configs/tune/dwa.toml`` (best of 11 trials, rounded; see
    ``docs/planners.md``).

    Attributes
    ----------
    n_steps : int
        Rollout horizon, planner steps.
    substeps : int
        Simpson panels per step of the rollouts.
    n_headings, n_speeds : int
        Candidate grid over the window.
    weights : DwaWeights
        ``w_h``, ``w_c``, ``w_v``.
    clearance_cap : float
        Clearance beyond which the clearance term saturates, m.
    heading_step : int
        The step (``1..n_steps``) whose position and heading the heading term scores.
    speed_cap : float or None
        Top of the speed window, m/s; ``None`` = the vehicle's cruise speed, the speed every
        other planner here cruises at, so that tracking times compare paths, not top speeds.
    safety : SafetyRadiusConfig
        Widened obstacle radii (per prediction step, from the predicted covariance).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    n_steps: int = Field(default=10, ge=1, le=200)
    substeps: int = Field(default=1, ge=1, le=20)
    n_headings: int = Field(default=21, ge=1, le=361)
    n_speeds: int = Field(default=5, ge=1, le=51)
    weights: DwaWeights = Field(default_factory=DwaWeights)
    clearance_cap: float = Field(default=5.1, gt=0.0)
    heading_step: int = Field(default=1, ge=1, le=200)
    speed_cap: float | None = Field(default=None, ge=0.0)
    safety: DwaSafety = Field(default_factory=lambda: DwaSafety())


def dynamic_window(
    state: VehicleState, params: VehicleParams, dt: float, speed_cap: float | None = None
) -> tuple[tuple[float, float], tuple[float, float]]:
    """The window of commands reachable within one step: ``((psi_lo, psi_hi), (v_lo, v_hi))``.

    Parameters
    ----------
    state : VehicleState
        Current state.
    params : VehicleParams
    dt : float
        Planner step, s.
    speed_cap : float, optional
        Upper end of the admissible speeds, m/s (default ``params.max_speed``); the window is
        intersected with ``[0, speed_cap]``.
    """
    half = min(params.max_yaw_rate * dt, math.pi)
    c = math.exp(-dt / params.tau_v)
    top = params.max_speed if speed_cap is None else min(speed_cap, params.max_speed)
    v0 = min(max(state.v, 0.0), params.max_speed)
    lo, hi = v0 * c, v0 * c + params.max_speed * (1.0 - c)
    return (state.psi - half, state.psi + half), (min(lo, top), min(hi, top))


class DwaPlanner:
    """The dynamic window over the tracked obstacles' predictions (:mod:`toolkit.planners.dwa`)."""

    name = "dwa"

    def __init__(self, config: DwaConfig | None = None) -> None:
        self.config = config or DwaConfig()

    def reset(self, *, rng: np.random.Generator) -> None:  # deterministic: rng unused
        del rng

    def candidates(self, obs: Observation) -> np.ndarray:
        """Commands ``(psi_c, v_c)`` on the window grid, shape (C, 2)."""
        c = self.config
        cap = obs.vehicle.cruise_speed if c.speed_cap is None else c.speed_cap
        (plo, phi), (vlo, vhi) = dynamic_window(obs.auv, obs.vehicle, obs.dt, cap)
        heads = np.linspace(plo, phi, c.n_headings) if c.n_headings > 1 else np.array([obs.auv.psi])
        speeds = np.linspace(vlo, vhi, c.n_speeds) if c.n_speeds > 1 else np.array([vhi])
        return np.stack(np.meshgrid(heads, speeds, indexing="ij"), axis=-1).reshape(-1, 2)

    def scores(self, obs: Observation, cand: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Score ``G`` and minimum clearance (m) of each candidate, shapes (C,)."""
        c = self.config
        n, auv, params = c.n_steps, obs.auv, obs.vehicle
        px, py, ps, _ = rollout(
            NUMPY, auv.x, auv.y, auv.psi, auv.v, cand[:, 0], cand[:, 1],
            dt=obs.dt, n_steps=n, params=params, substeps=c.substeps,
        )  # fmt: skip
        pred = obs.obstacles.predict(n)
        pos = np.asarray(pred.position, dtype=float)
        if pos.shape[0]:
            radius = c.safety.radius(obs.obstacle_radii, pred.position_cov)[:, 1:]
            clear = path_clearance(px, py, pos[:, 1:], radius).min(axis=(1, 2))
        else:
            clear = np.full(cand.shape[0], np.inf)
        j = min(c.heading_step, n)
        tgt = np.asarray(obs.target.predict(n).position, dtype=float)[0, j]
        to_target = np.arctan2(tgt[1] - py[:, j - 1], tgt[0] - px[:, j - 1])
        theta = np.abs(signed_offset(ps[:, j - 1] - to_target, 0.0))
        w = c.weights
        g = (
            w.heading * (1.0 - theta / math.pi)
            + w.clearance * np.minimum(clear, c.clearance_cap) / c.clearance_cap
            + w.velocity * cand[:, 1] / params.max_speed
        )
        return g, clear

    def plan(self, obs: Observation) -> Command:
        cand = self.candidates(obs)
        g, clear = self.scores(obs, cand)
        ok = clear > 0.0
        if ok.any():
            key, mode = np.where(ok, g, -np.inf), MODE_ADMISSIBLE
        else:
            key, mode = clear, MODE_BLOCKED
        best = key.max()
        idx = np.flatnonzero(key >= best - 1e-12)
        k = int(idx[np.argmin(signed_offset(cand[idx, 0], obs.auv.psi))])
        info: dict[str, Any] = {
            "mode": mode,
            "admissible": float(ok.sum()),
            "score": float(g[k]),
            "clearance": float(min(clear[k], 1e9)),
        }
        return Command(psi_c=float(cand[k, 0]), v_c=float(cand[k, 1]), info=info)

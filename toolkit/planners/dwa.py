"""The dynamic window (Fox, Burgard and Thrun 1997), adapted to the Eq. (1) vehicle.

The Eq. (1) AUV is commanded by a heading and a speed, which first-order lags follow (the
heading at most at ``r_max``). Fox et al. search the *velocities* ``(v, omega)`` a robot can
reach within one step, each held over the horizon: a circular arc. Here (``family = "arc"``,
the default) a candidate is a commanded speed ``V_c`` and a yaw rate ``omega``, held for
``n_steps`` steps: the heading command of step ``j`` leads the arc by the heading lag,

.. math::

    \\psi_{c,j} = \\psi_0 + \\omega\\, (\\tau_\\psi + (j + 1)\\, dt),

which a first-order lag follows at the rate ``omega`` (its steady ramp-following error is
``omega tau_psi``, which the lead cancels; the step-end ``(j + 1)`` makes the zero-lag limit
PythonRobotics' unicycle update ``yaw += omega dt; x += v cos(yaw) dt`` exactly, and leads a
lagged vehicle's heading by half a step), rolled out with the simulator's own integration
(:func:`toolkit.vehicle.rollout_sequence_numpy`). The *dynamic window*:

.. math::

    \\omega \\in [-\\omega_{max}, \\omega_{max}], \\qquad
    V_c \\in [V e^{-dt/\\tau_V},\\ V e^{-dt/\\tau_V} + V_{max}(1 - e^{-dt/\\tau_V})]
    \\cap [0, V_{cap}],

``omega_max = min(r_max, yaw_rate_cap)``: the Eq. (1) heading lag has no yaw-rate state (its
rate is ``(psi_c - psi) / tau_psi``), so every rate up to ``r_max`` is reachable within one step;
speeds are those the speed lag reaches in one step from ``V``. The window is sampled on an
``n_headings`` (yaw rates) x ``n_speeds`` grid.

Admissibility (Fox et al., Eq. 15: ``v <= sqrt(2 dist(v, omega) vdot_b)``): a candidate is
admissible when the vehicle could still stop before its first contact along the arc. Braking
with the Eq. (1) speed lag (command 0) from ``V_c`` covers ``V_c tau_V``, so: admissible iff
``dist(V_c, omega) > V_c tau_V``, ``dist`` the path length along the arc before it first comes
within an obstacle's widened radius (against the tracked obstacles' predictions,
``obs.obstacles.predict(n_steps)``; ``inf`` if never within the horizon). The admissible ones
are scored by

.. math::

    G = w_h\\, \\mathrm{heading} + w_c\\, \\mathrm{clearance} + w_v\\, \\mathrm{velocity},

``heading = 1 - |theta| / pi``, ``theta`` the angle between the AUV's heading after
``heading_step`` steps and the bearing from there to the target's prediction at that time
(Fox et al.: the next interval, ``heading_step = 1``); ``clearance = min(c, clearance_cap) /
clearance_cap``, ``c`` the smallest distance to any widened radius along the arc (negative
inside; Fox's ``dist`` term, measured as a clearance as in PythonRobotics' DWA);
``velocity = V_c / V_max``. Ties go to the most starboard (clockwise) candidate. When no
candidate is admissible, the one with the largest clearance is taken.

Stuck recovery: the planner keeps the distance to the target; when it has not come
``stuck_progress_m`` closer within ``stuck_window_s``, it scores the candidates for
``recovery_s`` seconds with the heading term taken at the horizon's end (where the arc has
left the trap) and without the velocity term (slowing down to let a vessel pass is free), then
heads for the target as before.

``family = "heading-hold"`` is the earlier variant: candidates are heading commands within
``r_max dt`` of the current heading, each held constant over the horizon (lateral reach at most
about 1 m in 5 s), admissible when contact-free over the horizon, no recovery.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, StrictInt, model_validator

from toolkit.ops import NUMPY
from toolkit.planners._common import (
    MAX_DISTANCE_M,
    MAX_WEIGHT,
    SafetyRadiusConfig,
    path_clearance,
    rollout_size_error,
    signed_offset,
)
from toolkit.planners.base import Command, Observation
from toolkit.vehicle import VehicleParams, VehicleState, rollout, rollout_sequence_numpy

__all__ = [
    "MODE_ADMISSIBLE",
    "MODE_BLOCKED",
    "MODE_RECOVERY",
    "SEARCH_SPACE",
    "DwaConfig",
    "DwaPlanner",
    "dynamic_window",
]

MODE_ADMISSIBLE = 0  #: best admissible candidate taken
MODE_BLOCKED = 1  #: no admissible candidate: the largest clearance taken
MODE_RECOVERY = 2  #: stuck: scored without the heading term

#: The tuning space of ``auvoa tune --planner dwa`` (plain dicts; ``studies.tune``).
SEARCH_SPACE: tuple[dict[str, Any], ...] = (
    {"name": "planner.n_steps", "type": "int", "low": 6, "high": 30},
    {"name": "planner.weights.heading", "low": 0.1, "high": 5.0, "log": True},
    {"name": "planner.weights.clearance", "low": 0.05, "high": 5.0, "log": True},
    {"name": "planner.weights.velocity", "low": 0.05, "high": 5.0, "log": True},
    {"name": "planner.clearance_cap", "low": 1.0, "high": 8.0},
    {"name": "planner.yaw_rate_cap", "low": 0.2, "high": 1.5},
    {"name": "planner.safety.margin", "low": 0.0, "high": 2.0},
)


class DwaWeights(BaseModel):
    """Weights of the score ``G`` (each term normalised to [0, 1])."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    heading: float = Field(default=1.0, ge=0.0, le=MAX_WEIGHT)
    clearance: float = Field(default=0.5, ge=0.0, le=MAX_WEIGHT)
    velocity: float = Field(default=0.3, ge=0.0, le=MAX_WEIGHT)


class DwaSafety(SafetyRadiusConfig):
    """DWA's widened radii; defaults of the documented set."""

    margin: float = Field(
        default=1.0, ge=0.0, le=MAX_DISTANCE_M, description="added to the safety radius, m"
    )


class DwaConfig(BaseModel):
    """Parameters of the dynamic-window planner.

    Attributes
    ----------
    family : {"arc", "heading-hold"}
        Held ``(V_c, omega)`` arcs (Fox et al.) or held heading commands (module docstring).
    n_steps : int
        Rollout horizon, planner steps.
    substeps : int
        Simpson panels per step of the rollouts.
    n_headings, n_speeds : int
        Candidate grid over the window (yaw rates, or headings for ``"heading-hold"``).
    yaw_rate_cap : float or None
        Largest yaw rate of an arc, rad/s (``None``: the vehicle's ``r_max``).
    weights : DwaWeights
        ``w_h``, ``w_c``, ``w_v``.
    clearance_cap : float
        Clearance beyond which the clearance term saturates, m.
    heading_step : int
        The step (``1..n_steps``) whose position and heading the heading term scores.
    speed_cap : float or None
        Top of the speed window, m/s; ``None`` = the vehicle's cruise speed, the speed every
        other planner here cruises at, so that tracking times compare paths, not top speeds.
    stuck_window_s, stuck_progress_m, recovery_s : float
        The stuck test and the length of a recovery (``recovery_s = 0``: no recovery).
    safety : SafetyRadiusConfig
        Widened obstacle radii (per prediction step, from the predicted covariance).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    family: Literal["arc", "heading-hold"] = "arc"
    n_steps: StrictInt = Field(default=16, ge=1, le=1000)
    substeps: StrictInt = Field(default=1, ge=1, le=20)
    n_headings: StrictInt = Field(default=21, ge=1, le=721)
    n_speeds: StrictInt = Field(default=5, ge=1, le=101)
    yaw_rate_cap: float | None = Field(default=0.6, gt=0.0, le=100.0)
    weights: DwaWeights = Field(default_factory=DwaWeights)
    clearance_cap: float = Field(default=4.0, gt=0.0, le=MAX_DISTANCE_M)
    heading_step: StrictInt = Field(default=1, ge=1, le=1000)
    speed_cap: float | None = Field(default=None, ge=0.0, le=1e3)
    stuck_window_s: float = Field(default=10.0, gt=0.0, le=1e4)
    stuck_progress_m: float = Field(default=0.5, ge=0.0, le=MAX_DISTANCE_M)
    recovery_s: float = Field(default=8.0, ge=0.0, le=1e4)
    safety: DwaSafety = Field(default_factory=lambda: DwaSafety())

    @model_validator(mode="after")
    def _size(self) -> DwaConfig:
        why = rollout_size_error(
            "n_headings", self.n_headings * self.n_speeds, self.n_steps, self.substeps
        )
        if why:
            raise ValueError(why)
        return self


def dynamic_window(
    state: VehicleState, params: VehicleParams, dt: float, speed_cap: float | None = None
) -> tuple[tuple[float, float], tuple[float, float]]:
    """The heading commands and speeds reachable within one step.

    Returns ``((psi_lo, psi_hi), (v_lo, v_hi))``: the headings the yaw-rate limit turns through
    in one step, and the speeds the speed lag reaches in one step from ``state.v`` with
    commands in ``[0, max_speed]``, intersected with ``[0, speed_cap]``.

    Parameters
    ----------
    state : VehicleState
        Current state.
    params : VehicleParams
    dt : float
        Planner step, s.
    speed_cap : float, optional
        Upper end of the admissible speeds, m/s (default ``params.max_speed``).
    """
    half = min(params.max_yaw_rate * dt, math.pi)
    c = math.exp(-dt / params.tau_v)
    top = params.max_speed if speed_cap is None else min(speed_cap, params.max_speed)
    v0 = min(max(state.v, 0.0), params.max_speed)
    lo, hi = v0 * c, v0 * c + params.max_speed * (1.0 - c)
    return (state.psi - half, state.psi + half), (min(lo, top), min(hi, top))


def arc_commands(
    psi0: float, omega: np.ndarray, v_c: np.ndarray, *, dt: float, n_steps: int, tau_psi: float
) -> tuple[np.ndarray, np.ndarray]:
    """Heading and speed commands, shape (N, C), that hold yaw rates ``omega`` (rad/s).

    ``psi_c,j = psi0 + omega (tau_psi + (j + 1) dt)``: the ramp a first-order heading lag
    follows at the rate ``omega`` (module docstring).
    """
    j = np.arange(n_steps)[:, None]
    psi_c = psi0 + np.asarray(omega)[None, :] * (tau_psi + (j + 1.0) * dt)
    return psi_c, np.broadcast_to(np.asarray(v_c, dtype=float)[None, :], psi_c.shape)


class DwaPlanner:
    """The dynamic window over the tracked obstacles' predictions (:mod:`toolkit.planners.dwa`)."""

    name = "dwa"

    def __init__(self, config: DwaConfig | None = None) -> None:
        self.config = config or DwaConfig()
        self._history: deque[tuple[float, float]] = deque()
        self._recover_until = -math.inf

    def reset(self, *, rng: np.random.Generator) -> None:  # deterministic: rng unused
        del rng
        self._history.clear()
        self._recover_until = -math.inf

    def candidates(self, obs: Observation) -> np.ndarray:
        """Candidates on the window grid, shape (C, 2): ``(omega, V_c)`` for arcs,
        ``(psi_c, V_c)`` for heading-hold."""
        c = self.config
        cap = obs.vehicle.cruise_speed if c.speed_cap is None else c.speed_cap
        (plo, phi), (vlo, vhi) = dynamic_window(obs.auv, obs.vehicle, obs.dt, cap)
        if c.family == "arc":
            w = obs.vehicle.max_yaw_rate if c.yaw_rate_cap is None else c.yaw_rate_cap
            w = min(w, obs.vehicle.max_yaw_rate)
            first = np.linspace(-w, w, c.n_headings) if c.n_headings > 1 else np.zeros(1)
        else:
            first = (
                np.linspace(plo, phi, c.n_headings) if c.n_headings > 1 else np.array([obs.auv.psi])
            )
        speeds = np.linspace(vlo, vhi, c.n_speeds) if c.n_speeds > 1 else np.array([vhi])
        return np.stack(np.meshgrid(first, speeds, indexing="ij"), axis=-1).reshape(-1, 2)

    def _rollout(
        self, obs: Observation, cand: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Positions, headings, speeds (each (C, N)) of the candidates, and the first heading
        command (C,)."""
        c, auv, params = self.config, obs.auv, obs.vehicle
        n = c.n_steps
        if c.family == "arc":
            psi_c, v_c = arc_commands(
                auv.psi, cand[:, 0], cand[:, 1], dt=obs.dt, n_steps=n, tau_psi=params.tau_psi
            )
            px, py, ps, vv = rollout_sequence_numpy(
                auv.x, auv.y, auv.psi, auv.v, psi_c, v_c, dt=obs.dt, params=params,
                substeps=c.substeps,
            )  # fmt: skip
            return px.T, py.T, ps.T, vv.T, psi_c[0]
        px, py, ps, vv = rollout(
            NUMPY, auv.x, auv.y, auv.psi, auv.v, cand[:, 0], cand[:, 1],
            dt=obs.dt, n_steps=n, params=params, substeps=c.substeps,
        )  # fmt: skip
        return px, py, ps, vv, cand[:, 0]

    def scores(
        self, obs: Observation, cand: np.ndarray, *, recovery: bool = False
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Score ``G``, minimum clearance (m), admissibility and first heading command of each
        candidate, shapes (C,). ``recovery``: the heading term scored at the horizon's end and
        no velocity term (module docstring)."""
        c = self.config
        n, auv, params = c.n_steps, obs.auv, obs.vehicle
        px, py, ps, _, psi_first = self._rollout(obs, cand)
        pred = obs.obstacles.predict(n)
        pos = np.asarray(pred.position, dtype=float)
        if pos.shape[0]:
            radius = c.safety.radius(obs.obstacle_radii, pred.position_cov)[:, 1:]
            per_step = path_clearance(px, py, pos[:, 1:], radius).min(axis=1)  # (C, N)
            clear = per_step.min(axis=1)
        else:
            per_step = np.full(px.shape, np.inf)
            clear = np.full(cand.shape[0], np.inf)
        if c.family == "arc":
            # Fox et al.'s admissibility: the path length before the first contact exceeds the
            # braking distance V_c tau_V of the speed lag.
            seg = np.hypot(np.diff(px, axis=1, prepend=auv.x), np.diff(py, axis=1, prepend=auv.y))
            travelled = np.cumsum(seg, axis=1)
            hit = per_step <= 0.0
            first = np.where(hit.any(axis=1), hit.argmax(axis=1), -1)
            dist = np.where(
                first >= 0,
                np.take_along_axis(travelled, np.maximum(first, 0)[:, None], axis=1)[:, 0]
                - seg[np.arange(seg.shape[0]), np.maximum(first, 0)],
                np.inf,
            )
            ok = dist > cand[:, 1] * params.tau_v
        else:
            ok = clear > 0.0
        j = n if recovery else min(c.heading_step, n)
        tgt = np.asarray(obs.target.predict(n).position, dtype=float)[0, j]
        to_target = np.arctan2(tgt[1] - py[:, j - 1], tgt[0] - px[:, j - 1])
        theta = np.abs(signed_offset(ps[:, j - 1] - to_target, 0.0))
        w = c.weights
        wv = 0.0 if recovery else w.velocity
        with np.errstate(over="ignore", invalid="ignore"):
            g = (
                w.heading * (1.0 - theta / math.pi)
                + w.clearance * np.minimum(clear, c.clearance_cap) / c.clearance_cap
                + wv * cand[:, 1] / params.max_speed
            )
        return np.nan_to_num(g, nan=-np.inf), clear, ok, psi_first

    def _stuck(self, obs: Observation) -> bool:
        """Record the distance to the target; True when a recovery should run now."""
        c = self.config
        if c.family != "arc" or c.recovery_s <= 0.0:
            return False
        t = obs.t
        if t < self._recover_until:
            return True
        target = np.asarray(obs.target.estimate().position, dtype=float)[0]
        d = float(np.hypot(*(target - obs.auv.position)))
        self._history.append((t, d))
        while self._history and self._history[0][0] < t - c.stuck_window_s - 1e-9:
            self._history.popleft()
        t0, d0 = self._history[0]
        if t - t0 >= c.stuck_window_s - 1e-9 and d0 - d < c.stuck_progress_m:
            self._recover_until = t + c.recovery_s
            self._history.clear()
            return True
        return False

    def plan(self, obs: Observation) -> Command:
        cand = self.candidates(obs)
        recovering = self._stuck(obs)
        g, clear, ok, psi_first = self.scores(obs, cand, recovery=recovering)
        if ok.any():
            key = np.where(ok, g, -np.inf)
            mode = MODE_RECOVERY if recovering else MODE_ADMISSIBLE
        else:
            key, mode = clear, MODE_BLOCKED
        best = key.max()
        idx = np.flatnonzero(key >= best - 1e-12)
        k = int(idx[np.argmin(signed_offset(psi_first[idx], obs.auv.psi))])
        info: dict[str, Any] = {
            "mode": mode,
            "admissible": float(ok.sum()),
            "score": float(g[k]) if math.isfinite(g[k]) else 0.0,
            "clearance": float(min(clear[k], 1e9)),
            "yaw_rate": float(cand[k, 0]) if self.config.family == "arc" else 0.0,
        }
        psi_c = float(math.remainder(float(psi_first[k]), 2 * math.pi))
        return Command(psi_c=psi_c, v_c=float(cand[k, 1]), info=info)

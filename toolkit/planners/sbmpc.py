"""Scenario-based MPC (Johansen, Perez and Cristofaro 2016, "SB-MPC"), at AUV scale.

A finite set of *control behaviours* (scenarios) ``k``: a course offset ``chi_k`` added to the
nominal course and a speed factor ``P_k`` applied to the nominal speed, each held over the
horizon. The nominal course is the bearing to the tracked target, the nominal speed the cruise
speed. Each behaviour is simulated with the vehicle model (:func:`toolkit.vehicle.rollout`)
against the tracked obstacles' predictions (``obs.obstacles.predict(n_steps)``), and the
behaviour of least cost is applied for one step. The cost is Johansen et al.'s Eq. (5)-(9):

.. math::

    H_k = \\max_i \\max_{t \\in D} \\left( C_i^k(t)\\, R_i^k(t) + \\kappa\\, \\mu_i^k(t)
          + \\lambda\\, \\tau_i^k \\right) + f(P_k, \\chi_k) + g(P_k, \\chi_k),

    R_i^k(t) = \\frac{1}{t^{p}} \\left(\\frac{d_i^{safe}(t)}{d_i^k(t)}\\right)^q
    \\ \\text{if}\\ d_i^k(t) \\le d_i^{safe}(t),\\ \\text{else } 0,
    \\qquad C_i^k(t) = K_{coll} \\left(\\frac{|v^k(t) - v_i(t)|}{u_d}\\right)^2,

    f = k_P (1 - P_k) + k_\\chi \\chi_k^2, \\qquad
    g = k_{\\Delta P} |P_k - P_{last}| + k_{\\Delta\\chi} (\\chi_k - \\chi_{last})^2,

``D`` the prediction times ``dt, 2 dt, ..., n_steps dt``, ``d_i^k(t)`` the distance between
the AUV's and obstacle ``i``'s predicted centres, ``d_safe`` the widened radius of
:class:`~toolkit.planners._common.SafetyRadiusConfig` (per step) plus ``safe_distance``,
``v_i`` the obstacle's predicted velocity (finite differences of its prediction). As in the
reference (NTNU colav-simulator's SB-MPC), ``R`` counts inside ``d_safe`` and the COLREG terms
inside ``d_close = d_safe + close_distance``. ``k_dchi`` takes its starboard or port value by
the sign of the course change (negative = clockwise = starboard); equal costs go to the
starboard-most offset.

Scaling to AUV speeds (the reference's ship is at about 7 m/s): the relative speed enters
``C`` divided by the nominal speed ``u_d``, so ``K_coll`` is dimensionless and equals the
reference's ``K_coll = 0.5 s^2/m^2`` times its squared ship speed, ``0.5 x 7^2 ~ 25``; kept at
ship scale it is about 50 times too weak at 1 m/s. Distances: ``d_safe`` is the AUV's widened
radius (the reference's 40 m is four ship lengths), ``d_close - d_safe`` five times a radius
(the reference's 200 m against 40 m). Horizon: the reference looks 300 s ahead of a
CPA about 180 s away (1.7 times); here ``n_steps = 60`` steps of 0.5 s, 30 s, 1.2 times the
25 s to the CPA of the standard encounters (:mod:`toolkit.scenarios.imazu`): it sees past the
CPA; 50 s passes the same standard and paper cases at 1.7 times the computing time.

COLREG term (``kappa mu``), classified geometrically at each prediction step, in the
reference's terms (own velocity ``v_s`` of behaviour ``k``, obstacle velocity ``v_o``, line of
sight ``L`` from the AUV to the obstacle, angles ``phi_AH, phi_OT, phi_HO, phi_CR``):
starboard ``SB``: the obstacle bears to starboard of the AUV's heading; overtaken ``OT``:
``v_s . v_o > cos(phi_OT) |v_s||v_o|`` and ``|v_s| < |v_o|``; head-on ``HO``: ``|v_o| > 0.05``,
``v_s . v_o < -cos(phi_HO) |v_s||v_o|`` and ``v_s . L > cos(phi_AH) |v_s|``; crossing ``CR``:
``|v_o| > 0.05``, ``v_s . v_o < cos(phi_CR) |v_s||v_o|``, ``SB`` and the obstacle's heading to
port of the AUV's (the reference omits ``|v_o| > 0.05`` here, so a still obstacle to starboard
counted as crossing);
``mu = (SB and HO) or (CR and not OT)``: a behaviour that leaves a head-on or a crossing
vessel on its starboard side is penalised (COLREG rules 14 and 15). (The reference's head-on
test compares ``v_s . v_o`` with ``cos(phi_AH) |v_s|``; Johansen et al.'s uses the line of sight,
as here.)

Transition term (``lambda tau``): the reference leaves it out. Here ``tau_i^k = 1`` when the
current encounter (classified as above from the AUV's present velocity) is head-on or a
crossing from starboard (the AUV gives way) and behaviour ``k`` crosses the obstacle's bow:
at the predicted closest approach (within ``d_close``) the AUV is ahead of the obstacle along
the obstacle's velocity (COLREG rule 15: "avoid crossing ahead").

Over the same predictions SB-MPC is an exhaustive search on a coarse grid, the brute-force
peer of the continuous Eq. (20) optimisers of SCD-SAPF (``docs/planners.md``).
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, StrictInt, field_validator, model_validator

from toolkit.ops import NUMPY
from toolkit.planners._common import (
    MAX_DISTANCE_M,
    MAX_WEIGHT,
    SafetyRadiusConfig,
    bearing,
    cruise_speed,
    rollout_size_error,
)
from toolkit.planners.base import Command, Observation
from toolkit.vehicle import rollout

__all__ = ["SEARCH_SPACE", "SbmpcConfig", "SbmpcPlanner", "behaviour_costs", "encounter_flags"]

#: The reference's behaviour set: 13 course offsets (degrees) x 3 speed factors.
_OFFSETS_DEG = [-90.0, -75.0, -60.0, -45.0, -30.0, -15.0, 0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 90.0]
#: At most this many behaviours (the reference has 39).
MAX_BEHAVIOURS = 10_000

#: The tuning space of ``auvoa tune --planner sbmpc`` (plain dicts; ``studies.tune``).
SEARCH_SPACE: tuple[dict[str, Any], ...] = (
    {"name": "planner.n_steps", "type": "int", "low": 40, "high": 100},
    {"name": "planner.k_coll", "low": 2.0, "high": 200.0, "log": True},
    {"name": "planner.kappa", "low": 0.3, "high": 30.0, "log": True},
    {"name": "planner.close_distance", "low": 2.0, "high": 20.0},
    {"name": "planner.k_p", "low": 0.5, "high": 10.0, "log": True},
    {"name": "planner.k_chi", "low": 0.2, "high": 5.0, "log": True},
    {"name": "planner.safety.margin", "low": 0.0, "high": 2.0},
)


class SbmpcSafety(SafetyRadiusConfig):
    """SB-MPC's widened radius; defaults of the documented set.

    ``covariance = "estimate"`` widens by the track's present position covariance, held over
    the horizon; ``"prediction"`` by the predicted covariance of each step, which over SB-MPC's
    30-50 s horizon grows to hundreds of metres under the IMM's motion models (306 m at 50 s for a
    still disc) and makes every behaviour but a stop collide. The reference widens by nothing.
    """

    margin: float = Field(
        default=1.0, ge=0.0, le=MAX_DISTANCE_M, description="added to the safety radius, m"
    )
    covariance: Literal["estimate", "prediction"] = "estimate"


def _weight(default: float, doc: str) -> Any:
    return Field(default=default, ge=0.0, le=MAX_WEIGHT, description=doc)


class SbmpcConfig(BaseModel):
    """Parameters of SB-MPC, in Johansen et al.'s symbols; provenance term by term.

    ======================  ==========  ======================================================
    parameter               default     provenance
    ======================  ==========  ======================================================
    ``n_steps`` x dt        60 x 0.5 s  scaled: 1.2 x the 25 s to the CPA (ref. 300 s, 1.7 x)
    course offsets          -90..90/15  reference (13 offsets)
    speed factors           0, 0.5, 1   reference
    ``p``, ``q``            1, 4        reference (Johansen et al.)
    ``k_coll``              25          reference 0.5 s^2/m^2 x (7 m/s)^2 (module docstring)
    ``safe_distance``       0 m         ``d_safe`` = the widened radius (ref. 40 m, 4 lengths)
    ``close_distance``      7.5 m       reference ``d_close = 5 d_safe``: 5 x 1.5 m
    ``kappa``               3           reference ``KAPPA_``
    ``lambda_``             3           not in the reference; set equal to ``kappa``
    ``phi_ah, phi_ot``      68.5 deg    reference
    ``phi_ho``, ``phi_cr``  22.5, 68.5  reference
    ``k_p``, ``k_dp``       2.5, 2      reference
    ``k_chi``               1.3         reference (one weight for both sides)
    ``k_dchi`` sb / port    0.9 / 1.2   reference
    safety margin           1 m         ours: the widening every baseline gets
    ======================  ==========  ======================================================

    Keep ``k_p > k_dp`` when ``0`` is a speed factor: otherwise a stop is absorbing (from
    ``P_last = 0`` staying costs ``k_p``, leaving at least ``k_dp``).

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
        ``K_coll`` of ``C = K_coll (|dv| / u_d)^2``, dimensionless.
    safe_distance, close_distance : float
        ``d_safe`` beyond the widened radius, and ``d_close - d_safe``, m.
    kappa, lambda_ : float
        Weights of the COLREG violation and the transition indicators.
    phi_ah_deg, phi_ot_deg, phi_ho_deg, phi_cr_deg : float
        The classification angles, degrees.
    k_p, k_dp, k_chi : float
        Weights of the speed deviation, its change and the course deviation (1/rad^2).
    k_dchi_starboard, k_dchi_port : float
        Weights (1/rad^2) of the course change, by side.
    safety : SafetyRadiusConfig
        The widened radius.
    cruise_speed : float or None
        Nominal speed, m/s; ``None`` = ``VehicleParams.cruise_speed``.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    n_steps: StrictInt = Field(default=60, ge=1, le=1000)
    substeps: StrictInt = Field(default=1, ge=1, le=20)
    course_offsets_deg: list[float] = Field(
        default_factory=lambda: list(_OFFSETS_DEG), max_length=MAX_BEHAVIOURS
    )
    speed_factors: list[float] = Field(
        default_factory=lambda: [0.0, 0.5, 1.0], max_length=MAX_BEHAVIOURS
    )
    p: float = Field(default=1.0, ge=0.0, le=4.0)
    q: float = Field(default=4.0, ge=0.0, le=16.0)
    k_coll: float = _weight(25.0, "K_coll, dimensionless")
    safe_distance: float = Field(default=0.0, ge=0.0, le=MAX_DISTANCE_M)
    close_distance: float = Field(default=7.5, ge=0.0, le=MAX_DISTANCE_M)
    kappa: float = _weight(3.0, "COLREG violation weight")
    lambda_: float = _weight(3.0, "transition weight")
    phi_ah_deg: float = Field(default=68.5, ge=0.0, le=180.0)
    phi_ot_deg: float = Field(default=68.5, ge=0.0, le=180.0)
    phi_ho_deg: float = Field(default=22.5, ge=0.0, le=180.0)
    phi_cr_deg: float = Field(default=68.5, ge=0.0, le=180.0)
    k_p: float = _weight(2.5, "speed deviation weight")
    k_dp: float = _weight(2.0, "speed change weight")
    k_chi: float = _weight(1.3, "course deviation weight, 1/rad^2")
    k_dchi_starboard: float = _weight(0.9, "starboard course change weight, 1/rad^2")
    k_dchi_port: float = _weight(1.2, "port course change weight, 1/rad^2")
    safety: SbmpcSafety = Field(default_factory=lambda: SbmpcSafety())
    cruise_speed: float | None = Field(default=None, ge=0.0, le=1e3)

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

    @model_validator(mode="after")
    def _size(self) -> SbmpcConfig:
        b = len(self.course_offsets_deg) * len(self.speed_factors)
        if b > MAX_BEHAVIOURS:
            raise ValueError(
                f"@course_offsets_deg={len(self.course_offsets_deg)} offsets x "
                f"{len(self.speed_factors)} speed factors = {b} behaviours exceeds the limit "
                f"{MAX_BEHAVIOURS}"
            )
        why = rollout_size_error("n_steps", b, self.n_steps, self.substeps)
        if why:
            raise ValueError(why)
        return self


def encounter_flags(
    config: SbmpcConfig,
    own_vel: np.ndarray,
    own_heading: np.ndarray,
    rel: np.ndarray,
    obstacle_vel: np.ndarray,
) -> dict[str, np.ndarray]:
    """The reference's geometric encounter classification, elementwise.

    Parameters
    ----------
    config : SbmpcConfig
    own_vel, obstacle_vel : ndarray, shape (..., 2)
        AUV and obstacle velocities, m/s.
    own_heading : ndarray, shape (...)
        AUV heading, rad (CCW from +x).
    rel : ndarray, shape (..., 2)
        Obstacle position minus AUV position, m.

    Returns
    -------
    dict of bool ndarrays, shape (...)
        ``SB`` (obstacle to starboard), ``OT`` (AUV overtaken), ``OTK`` (AUV overtaking),
        ``HO`` (head-on), ``CR`` (crossing from starboard) and ``mu`` (COLREG violation).
    """
    c = config
    vs = np.sqrt(np.sum(own_vel * own_vel, axis=-1))
    vo = np.sqrt(np.sum(obstacle_vel * obstacle_vel, axis=-1))
    dot = np.sum(own_vel * obstacle_vel, axis=-1)
    dist = np.maximum(np.sqrt(np.sum(rel * rel, axis=-1)), 1e-12)
    los_dot = np.sum(own_vel * rel, axis=-1) / dist
    bearing_rel = np.arctan2(rel[..., 1], rel[..., 0]) - own_heading
    bearing_rel = np.arctan2(np.sin(bearing_rel), np.cos(bearing_rel))
    sb = bearing_rel <= 0.0  # clockwise of the heading: starboard
    psi_o = np.arctan2(obstacle_vel[..., 1], obstacle_vel[..., 0])
    psi_rel = np.arctan2(np.sin(psi_o - own_heading), np.cos(psi_o - own_heading))
    cos_ot = math.cos(math.radians(c.phi_ot_deg))
    ot = (dot > cos_ot * vs * vo) & (vs < vo)
    otk = (dot > cos_ot * vs * vo) & (vs > vo)
    ho = (
        (vo > 0.05)
        & (dot < -math.cos(math.radians(c.phi_ho_deg)) * vs * vo)
        & (los_dot > math.cos(math.radians(c.phi_ah_deg)) * vs)
    )
    # A still obstacle is no vessel: it is never head-on (as in the reference) nor crossing.
    cr = (vo > 0.05) & (dot < math.cos(math.radians(c.phi_cr_deg)) * vs * vo) & sb & (psi_rel > 0.0)
    mu = (sb & ho) | (cr & ~ot)
    return {"SB": sb, "OT": ot, "OTK": otk, "HO": ho, "CR": cr, "mu": mu}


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
    nominal_speed: float = 1.0,
    current: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    auv_heading: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The SB-MPC cost ``H_k`` of each behaviour, and its obstacle part.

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
        Widened radii per obstacle and time, m (``d_safe = radii + safe_distance``).
    dt : float
        Step, s.
    last : (float, float)
        ``(chi_last, P_last)``: the behaviour applied at the previous step.
    nominal_speed : float
        ``u_d``, m/s: the relative speed of ``C`` is divided by it.
    current : (ndarray (2,), ndarray (M, 2), ndarray (M, 2)), optional
        The AUV's present velocity, the obstacles' present positions relative to the AUV and
        their velocities, for the transition term (``None``: no transition term).
    auv_heading : ndarray, shape (B, N), optional
        Predicted AUV headings, rad (default: the direction of ``auv_vel``).

    Returns
    -------
    H, obstacle_cost : ndarray, shape (B,)
    """
    c = config
    b, n = auv_xy.shape[0], auv_xy.shape[1]
    if obstacles.shape[0]:
        rel = obstacles[None] - auv_xy[:, None]  # (B, M, N, 2), obstacle minus AUV
        d = np.maximum(np.hypot(rel[..., 0], rel[..., 1]), 1e-9)
        dv = auv_vel[:, None] - obstacle_vel[None]
        u = max(float(nominal_speed), 1e-3)
        cost_coll = c.k_coll * np.sum(dv * dv, axis=-1) / (u * u)
        t = dt * np.arange(1, n + 1)
        d_safe = radii + c.safe_distance  # (M, N)
        d_close = d_safe + c.close_distance
        with np.errstate(over="ignore", invalid="ignore"):
            r = np.where(d <= d_safe, (d_safe / d) ** c.q / t**c.p, 0.0)  # (B, M, N)
            term = cost_coll * r
        heading = (
            np.arctan2(auv_vel[..., 1], auv_vel[..., 0]) if auv_heading is None else auv_heading
        )  # (B, N)
        flags = encounter_flags(
            c,
            np.broadcast_to(auv_vel[:, None], rel.shape),
            np.broadcast_to(heading[:, None], d.shape),
            rel,
            np.broadcast_to(obstacle_vel[None], rel.shape),
        )
        term = term + c.kappa * (flags["mu"] & (d <= d_close))
        if current is not None and c.lambda_ > 0.0:
            term = (
                term
                + c.lambda_ * _transition(c, current, rel, d, d_close, obstacle_vel)[:, :, None]
            )
        risk = np.nan_to_num(term.max(axis=(1, 2)), nan=np.inf, posinf=np.inf)
    else:
        risk = np.zeros(b)
    chi_last, p_last = last
    dchi = chi - chi_last
    k_dchi = np.where(dchi < 0, c.k_dchi_starboard, c.k_dchi_port)
    f = c.k_p * (1.0 - factor) + c.k_chi * chi**2
    g = c.k_dp * np.abs(factor - p_last) + k_dchi * dchi**2
    return risk + f + g, risk


def _transition(
    c: SbmpcConfig,
    current: tuple[np.ndarray, np.ndarray, np.ndarray],
    rel: np.ndarray,
    d: np.ndarray,
    d_close: np.ndarray,
    obstacle_vel: np.ndarray,
) -> np.ndarray:
    """``tau`` per (behaviour, obstacle): a give-way encounter whose CPA is ahead of its bow."""
    own_v, rel0, vel0 = current
    heading0 = math.atan2(float(own_v[1]), float(own_v[0]))
    now = encounter_flags(c, np.broadcast_to(own_v, rel0.shape), np.full(rel0.shape[0], heading0),
                          rel0, vel0)  # fmt: skip
    give_way = now["HO"] | (now["CR"] & ~now["OT"])  # (M,)
    k = np.argmin(d, axis=2)  # (B, M): step of the closest approach
    bi, mi = np.indices(k.shape)
    at = rel[bi, mi, k]  # (B, M, 2) obstacle minus AUV at the CPA
    vo = obstacle_vel[mi, k]
    ahead = np.sum(-at * vo, axis=-1) > 0.0  # the AUV is ahead of the obstacle
    close = d[bi, mi, k] <= d_close[mi, k]
    return (give_way[None] & ahead & close).astype(float)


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
        est = obs.obstacles.estimate()
        if not pos.shape[0]:
            radii = np.zeros((0, n))
        elif c.safety.covariance == "prediction":
            radii = c.safety.radius(obs.obstacle_radii, pred.position_cov)[:, 1:]
        else:
            now = c.safety.radius(obs.obstacle_radii, est.position_cov)  # (M,)
            radii = np.repeat(np.asarray(now, dtype=float).reshape(-1, 1), n, axis=1)
        v_now = max(auv.v, 1e-3)
        current = (
            np.array([v_now * math.cos(auv.psi), v_now * math.sin(auv.psi)]),
            np.asarray(est.position, dtype=float).reshape(-1, 2) - auv.position,
            np.asarray(est.velocity, dtype=float).reshape(-1, 2),
        )
        h, risk = behaviour_costs(
            c, chi=self._chi, factor=self._factor, auv_xy=auv_xy, auv_vel=auv_vel,
            obstacles=pos[:, 1:], obstacle_vel=np.diff(pos, axis=1) / obs.dt, radii=radii,
            dt=obs.dt, last=self._last, nominal_speed=max(u_d, 0.1), current=current,
            auv_heading=ps,
        )  # fmt: skip
        # Ties (to rounding) go to the starboard-most offset; if every cost overflowed to inf
        # they all tie and the same rule picks one.
        best = float(np.min(h))
        tol = 1e-12 * max(1.0, abs(best)) if math.isfinite(best) else 0.0
        idx = np.flatnonzero(h <= best + tol) if math.isfinite(best) else np.arange(h.size)
        k = int(idx[np.argmin(self._chi[idx])])
        self._last = (float(self._chi[k]), float(self._factor[k]))
        info: dict[str, Any] = {
            "course_offset": float(self._chi[k]),
            "speed_factor": float(self._factor[k]),
            "H": float(min(h[k], 1e300)),
            "risk": float(min(risk[k], 1e300)),
        }
        return Command(
            psi_c=float(math.remainder(psi_c[k], 2 * math.pi)), v_c=float(v_c[k]), info=info
        )

"""State-tracking collision detection (SCD): the paper's Algorithm 1, Eq. (16)-(19).

Given the AUV state and the tracker's predictions of ``M`` obstacles over ``N`` steps, SCD

1. predicts the AUV ``N`` steps ahead with the Eq. (1) vehicle (:func:`toolkit.vehicle.rollout`)
   under a *nominal* command: the current heading and speed held (the paper's reading), or a
   given command (the planner passes the attraction-only command it would otherwise issue);
2. computes each obstacle's collision-risk radius ``R_ij`` at every step, Eq. (17), in one of the
   named variants of :class:`RiskRadiusConfig`;
3. flags a risk at step ``j`` (1..N) when ``|X_auv_j - X_obs_ij| <= R_ij`` (Algorithm 1, step 3);
4. builds the detection zone of step ``j``, the smallest circle enclosing the risk circles at
   ``j - 1`` and ``j`` (Eq. 18, corrected), and measures the distance ``d`` from its centre to
   the AUV's trajectory line;
5. evaluates the improved repulsion of Eq. (19), ``k (1/d - 1/R) / d^2``, directed perpendicular
   to the trajectory line, away from the zone centre.

**The AUV trajectory line** (used for ``d`` and the repulsion direction) is the straight line
through the AUV's *current* position along the nominal command heading. Under the "hold"
nominal it is exactly the predicted path (the heading lag has zero error, so the AUV goes
straight); under a turning command it is the asymptote of the predicted path.

Everything is vectorised over obstacles and steps; the results are plain arrays in an
:class:`ScdResult`, so that the cost (:mod:`toolkit.cost`) precomputes its per-step constants
from them once per planner step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from toolkit.collision import _scd_kernel
from toolkit.ops import NUMPY
from toolkit.vehicle import VehicleParams, VehicleState, rollout

__all__ = [
    "RiskRadiusConfig",
    "ScdConfig",
    "ScdResult",
    "detect",
    "detection_zones",
    "line_geometry",
    "repulsion_direction",
    "repulsion_magnitude",
    "risk_radii",
]


class RiskRadiusConfig(BaseModel):
    """How the collision-risk radius ``R_ij`` of Eq. (17) is computed.

    ``R_safe = safety_radius_i + safety_margin`` is the radius of a perfectly tracked obstacle
    (zero covariance): the obstacle's own safety radius (the radius within which the AUV counts
    as colliding, given by the scenario) plus a margin. With the scenarios' 1 m safety radius and
    the default 1 m margin, ``R_safe = 2 m``, the paper's "obstacle avoidance radius of 2 m"
    (scenario 5), which then grows with the prediction covariance.

    Variants (``variant``):

    * ``"literal"``: Eq. (17) as printed, ``R = tr(P_full)``, the trace of the predicted *full*
      state covariance (position, velocity and, for acceleration models, acceleration blocks).
      It adds m^2, (m/s)^2 and (m/s^2)^2 into one "radius" and has no physical size in it (a
      perfect track gives ``R ~ 0``). ``literal_includes_safe_radius`` adds ``R_safe`` to it.
    * ``"trace"``: ``R = R_safe + tr(P_pos)``, the position block only (m + m^2: still mixes
      units, but only position uncertainty enters).
    * ``"sqrt"``: ``R = R_safe + c sqrt(tr(P_pos))``, dimensionally consistent; ``c``
      (``sqrt_scale``) is a multiple of the RMS radial position error.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    variant: Literal["literal", "trace", "sqrt"] = "sqrt"
    safety_margin: float = Field(default=1.0, ge=0.0, description="added to safety radius, m")
    sqrt_scale: float = Field(default=2.0, ge=0.0, description="c of the 'sqrt' variant, -")
    literal_includes_safe_radius: bool = Field(
        default=False, description="'literal' variant: R = R_safe + tr(P_full) instead of tr"
    )


class ScdConfig(BaseModel):
    """Parameters of the SCD model (Algorithm 1). Every reading of the paper is named here."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    risk_radius: RiskRadiusConfig = Field(default_factory=RiskRadiusConfig)
    d_min: float = Field(
        default=0.25, gt=0.0, description="floor on d in Eq. (19), m (collinear case)"
    )
    repulsion_radius: Literal["zone", "risk"] = Field(
        default="zone",
        description="R in Eq. (19): the detection-zone radius, or the risk radius R_ij",
    )
    zone_steps: Literal["first", "all"] = Field(
        default="first",
        description="repulsion of an obstacle from its first flagged step, or summed over all",
    )
    tie_break: Literal["starboard", "port"] = Field(
        default="starboard",
        description="side pushed to when the zone centre is on the trajectory line (COLREG 14)",
    )
    collinear_tol: float = Field(
        default=1e-9, ge=0.0, description="|signed distance| <= this counts as collinear, m"
    )


@dataclass(frozen=True, kw_only=True)
class ScdResult:
    """Output of :func:`detect`: the SCD geometry of one planner step.

    Shapes use ``M`` obstacles and ``N`` prediction steps. Step arrays of length ``N`` are
    indexed ``j - 1`` for ``j = 1..N``; arrays of length ``N + 1`` include the current step.

    Attributes
    ----------
    auv_positions : ndarray, shape (N + 1, 2)
        Nominal AUV prediction, m (row 0: current position).
    line_origin : ndarray, shape (2,)
        A point of the AUV trajectory line (the current position), m.
    line_heading : float
        Direction of the trajectory line (the nominal command heading), rad.
    nominal_command : tuple of float
        ``(psi_c, v_c)`` of the nominal prediction, rad and m/s.
    obstacle_positions : ndarray, shape (M, N + 1, 2)
        Predicted obstacle positions (input), m.
    radii : ndarray, shape (M, N + 1)
        Collision-risk radii ``R_ij``, Eq. (17), m.
    risk : ndarray of bool, shape (M, N)
        ``|X_auv_j - X_obs_ij| <= R_ij`` for ``j = 1..N``.
    flagged : ndarray of bool, shape (M,)
        Obstacles with a risk at any step.
    first_risk_step : ndarray of int, shape (M,)
        First flagged ``j`` (1..N), 0 when the obstacle is not flagged.
    zone_centres : ndarray, shape (M, N, 2)
        Detection-zone centres, Eq. (18): zone ``j`` encloses the risk circles at ``j - 1``
        and ``j``, m.
    zone_radii : ndarray, shape (M, N)
        Detection-zone radii, m.
    zone_distance : ndarray, shape (M, N)
        ``d``: distance from each zone centre to the AUV trajectory line, m.
    zone_side : ndarray, shape (M, N)
        Side of the line each zone's repulsion pushes to: +1 starboard (right of the line's
        heading), -1 port.
    repulsion_unit : ndarray, shape (M, N, 2)
        Unit direction of the Eq. (19) repulsion of each zone (perpendicular to the line, away
        from the centre).
    repulsion_magnitude : ndarray, shape (M, N)
        Eq. (19) magnitude with ``k = 1`` (zero where ``d >= R``), 1/m^3 with R and d in m.
    repulsion : ndarray, shape (M, 2)
        Per-obstacle repulsion vector with ``k = 1``: the zone of the first flagged step, or
        the sum over flagged steps (``ScdConfig.zone_steps``); zero for unflagged obstacles.
    """

    auv_positions: np.ndarray
    line_origin: np.ndarray
    line_heading: float
    nominal_command: tuple[float, float]
    obstacle_positions: np.ndarray
    radii: np.ndarray
    risk: np.ndarray
    flagged: np.ndarray
    first_risk_step: np.ndarray
    zone_centres: np.ndarray
    zone_radii: np.ndarray
    zone_distance: np.ndarray
    zone_side: np.ndarray
    repulsion_unit: np.ndarray
    repulsion_magnitude: np.ndarray
    repulsion: np.ndarray

    @property
    def any_risk(self) -> bool:
        """True when at least one obstacle is flagged."""
        return bool(np.count_nonzero(self.flagged))  # ndarray.any's Python wrapper: ~2 us

    @property
    def n_obstacles(self) -> int:
        return int(self.radii.shape[0])

    @property
    def n_steps(self) -> int:
        return int(self.risk.shape[1])


def risk_radii(
    safety_radii: np.ndarray,
    position_cov: np.ndarray,
    config: RiskRadiusConfig,
    full_cov: np.ndarray | None = None,
) -> np.ndarray:
    """Collision-risk radii ``R_ij``, Eq. (17) and its named variants.

    Parameters
    ----------
    safety_radii : ndarray, shape (M,)
        Obstacle safety radii, m.
    position_cov : ndarray, shape (M, K, 2, 2)
        Predicted position covariances, m^2.
    config : RiskRadiusConfig
        Variant and parameters.
    full_cov : ndarray, shape (M, K, n, n), optional
        Predicted full-state covariances (mixed units); required by the ``"literal"`` variant.

    Returns
    -------
    ndarray, shape (M, K)
        Radii, m (the ``"literal"`` and ``"trace"`` variants mix units, see the config).
    """
    radii = np.asarray(safety_radii, dtype=float)
    cov = np.asarray(position_cov, dtype=float)
    if radii.ndim != 1:
        raise ValueError(f"risk_radii: safety_radii must have shape (M,), got {radii.shape}")
    if cov.ndim != 4 or cov.shape[0] != radii.shape[0] or cov.shape[2:] != (2, 2):
        raise ValueError(
            f"risk_radii: position_cov must have shape (M={radii.shape[0]}, K, 2, 2), "
            f"got {cov.shape}"
        )
    r_safe = radii + config.safety_margin
    if config.variant == "literal":
        if full_cov is None:
            raise ValueError(
                "risk_radii: full_cov is required by the 'literal' variant (Eq. 17 takes the "
                "trace of the full state covariance), got None"
            )
        full = np.asarray(full_cov, dtype=float)
        if full.ndim != 4 or full.shape[:2] != cov.shape[:2] or full.shape[2] != full.shape[3]:
            raise ValueError(
                f"risk_radii: full_cov must have shape {(*cov.shape[:2], 'n', 'n')}, "
                f"got {full.shape}"
            )
        tr_full = np.trace(full, axis1=2, axis2=3)
        if config.literal_includes_safe_radius:
            return r_safe[:, None] + tr_full
        return tr_full
    tr_pos = cov[..., 0, 0] + cov[..., 1, 1]
    if config.variant == "trace":
        return r_safe[:, None] + tr_pos
    if config.variant == "sqrt":
        # A covariance that is PSD up to rounding can have a trace of -1e-18: clip before sqrt.
        return r_safe[:, None] + config.sqrt_scale * np.sqrt(np.maximum(tr_pos, 0.0))
    raise ValueError(f"risk_radii: unknown variant {config.variant!r}")


def detection_zones(centres: np.ndarray, radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Detection zones, Eq. (18) corrected: smallest circles enclosing consecutive risk circles.

    For the circles ``(X_{j-1}, R_{j-1})`` and ``(X_j, R_j)`` with ``D = |X_j - X_{j-1}|`` and
    ``u = (X_j - X_{j-1}) / D`` (the paper's ``(cos phi, sin phi)`` with ``phi`` from ``atan2``,
    so every quadrant is right)::

        centre = X_{j-1} + ((D + R_j - R_{j-1}) / 2) u,   radius = (D + R_{j-1} + R_j) / 2

    When one circle contains the other (``D + R_{j-1} <= R_j`` or ``D + R_j <= R_{j-1}``, which
    includes ``D = 0``) the zone is the larger circle itself.

    Parameters
    ----------
    centres : ndarray, shape (..., K, 2)
        Circle centres over ``K`` consecutive steps, m.
    radii : ndarray, shape (..., K)
        Circle radii, m (>= 0).

    Returns
    -------
    zone_centres : ndarray, shape (..., K - 1, 2)
        Zone ``j`` (index ``j - 1``) encloses circles ``j - 1`` and ``j``, m.
    zone_radii : ndarray, shape (..., K - 1)
        m.
    """
    a = centres[..., :-1, :]
    b = centres[..., 1:, :]
    ra = radii[..., :-1]
    rb = radii[..., 1:]
    diff = b - a
    sq = diff * diff
    dist = np.sqrt(sq[..., 0] + sq[..., 1])
    dist_ra = dist + ra
    dist_rb = dist + rb
    a_in_b = dist_ra <= rb
    b_in_a = dist_rb <= ra
    # u is only used when neither circle contains the other, which implies dist > 0.
    safe = np.where(dist > 0.0, dist, 1.0)
    shift = 0.5 * (dist_rb - ra) / safe
    centre = a + shift[..., None] * diff
    radius = 0.5 * (dist_ra + rb)
    # Contained circles: the larger one (a_in_b wins when both hold, i.e. equal circles).
    # (Usually none is: the copies are skipped then.)
    if np.count_nonzero(b_in_a):
        np.copyto(centre, a, where=b_in_a[..., None])
        np.copyto(radius, ra, where=b_in_a)
    if np.count_nonzero(a_in_b):
        np.copyto(centre, b, where=a_in_b[..., None])
        np.copyto(radius, rb, where=a_in_b)
    return centre, radius


def line_geometry(
    points: np.ndarray, origin: np.ndarray, heading: float
) -> tuple[np.ndarray, np.ndarray]:
    """Distance and side of points relative to the line through ``origin`` along ``heading``.

    Parameters
    ----------
    points : ndarray, shape (..., 2)
        Points, m.
    origin : ndarray, shape (2,)
        A point of the line, m.
    heading : float
        Line direction, rad from +x, CCW.

    Returns
    -------
    distance : ndarray, shape (...)
        Perpendicular distance to the (infinite) line, m.
    cross : ndarray, shape (...)
        Signed distance ``h x (p - origin)``: > 0 to the left (port) of the heading, m.
    """
    hx, hy = math.cos(heading), math.sin(heading)
    rel = np.asarray(points, dtype=float) - np.asarray(origin, dtype=float)
    cross = hx * rel[..., 1] - hy * rel[..., 0]
    return np.abs(cross), cross


def repulsion_magnitude(d: np.ndarray, radius: np.ndarray, d_min: float) -> np.ndarray:
    """Improved repulsion of Eq. (19) with ``k = 1``: ``(1/d - 1/R) / d^2``, zero for ``d >= R``.

    ``d`` is floored at ``d_min`` (the collinear case ``d = 0`` would diverge); the floored value
    is used in both factors, so the magnitude is continuous and zero whenever ``d >= R``.

    Parameters
    ----------
    d : ndarray
        Distance from the detection-zone centre to the AUV trajectory line, m.
    radius : ndarray
        ``R`` (zone or risk radius, see ``ScdConfig.repulsion_radius``), m; broadcasts with d.
    d_min : float
        Floor on ``d``, m (> 0).
    """
    if not d_min > 0:
        raise ValueError(f"repulsion_magnitude: d_min must be > 0, got {d_min!r}")
    de = np.maximum(d, d_min)
    return np.maximum(1.0 / de - 1.0 / np.asarray(radius, dtype=float), 0.0) / (de * de)


def repulsion_direction(
    cross: np.ndarray,
    heading: float,
    *,
    tie_break: Literal["starboard", "port"] = "starboard",
    collinear_tol: float = 1e-9,
) -> tuple[np.ndarray, np.ndarray]:
    """Direction of the Eq. (19) repulsion: perpendicular to the trajectory line, away from it.

    A zone centre to port of the line (``cross > tol``) pushes the AUV to starboard and vice
    versa; a centre on the line (``|cross| <= tol``, the collinear case of scenario 2) pushes to
    the fixed ``tie_break`` side (starboard by default: COLREG rule 14, and the paper's
    scenario 2 result).

    Parameters
    ----------
    cross : ndarray
        Signed distance of the zone centre from the line (> 0 port), m; see :func:`line_geometry`.
    heading : float
        Line direction, rad.

    Returns
    -------
    unit : ndarray, shape cross.shape + (2,)
        Unit repulsion directions (earth frame).
    side : ndarray, shape cross.shape
        +1 starboard, -1 port.
    """
    if tie_break not in ("starboard", "port"):
        raise ValueError(
            f"repulsion_direction: tie_break must be starboard or port, got {tie_break!r}"
        )
    tie = 1.0 if tie_break == "starboard" else -1.0
    cross = np.asarray(cross, dtype=float)
    side = np.where(cross > collinear_tol, 1.0, np.where(cross < -collinear_tol, -1.0, tie))
    starboard = np.array([math.sin(heading), -math.cos(heading)])
    return side[..., None] * starboard, side


def detect(
    auv: VehicleState,
    params: VehicleParams,
    dt: float,
    obstacle_positions: np.ndarray,
    obstacle_position_cov: np.ndarray,
    safety_radii: np.ndarray,
    config: ScdConfig,
    *,
    obstacle_full_cov: np.ndarray | None = None,
    command: tuple[float, float] | None = None,
    substeps: int = 1,
) -> ScdResult:
    """Algorithm 1: state-tracking collision detection over the prediction horizon.

    Parameters
    ----------
    auv : VehicleState
        Current AUV state (position m, heading rad, speed m/s).
    params : VehicleParams
        AUV parameters (Eq. 1 lags and limits).
    dt : float
        Prediction step, s (the planner step).
    obstacle_positions : ndarray, shape (M, N + 1, 2)
        Predicted obstacle positions, Eq. (16), m; index 0 is the current estimate.
    obstacle_position_cov : ndarray, shape (M, N + 1, 2, 2)
        Their position covariances, m^2.
    safety_radii : ndarray, shape (M,)
        Obstacle safety radii, m.
    config : ScdConfig
        SCD parameters.
    obstacle_full_cov : ndarray, shape (M, N + 1, n, n), optional
        Full-state covariances, for the ``"literal"`` risk radius.
    command : (psi_c, v_c), optional
        Nominal command (rad, m/s) for the AUV prediction; ``None`` holds the current heading
        and speed.
    substeps : int
        Simpson panels per step of the AUV prediction (see :func:`toolkit.vehicle.rollout`).

    Returns
    -------
    ScdResult
    """
    pos = np.asarray(obstacle_positions, dtype=float)
    if pos.ndim != 3 or pos.shape[2] != 2 or pos.shape[1] < 2:
        raise ValueError(
            f"detect: obstacle_positions must have shape (M, N + 1, 2) with N >= 1, got {pos.shape}"
        )
    m, k = pos.shape[:2]
    n = k - 1
    cov = np.asarray(obstacle_position_cov, dtype=float)
    if cov.shape != (m, k, 2, 2):
        raise ValueError(
            f"detect: obstacle_position_cov must have shape {(m, k, 2, 2)}, got {cov.shape}"
        )
    radii_in = np.asarray(safety_radii, dtype=float)
    if radii_in.shape != (m,):
        raise ValueError(f"detect: safety_radii must have shape ({m},), got {radii_in.shape}")
    psi_c, v_c = (auv.psi, auv.v) if command is None else (float(command[0]), float(command[1]))

    px, py, _, _ = rollout(
        NUMPY, auv.x, auv.y, auv.psi, auv.v, psi_c, v_c,
        dt=dt, n_steps=n, params=params, substeps=substeps,
    )  # fmt: skip
    p0 = np.array([auv.x, auv.y])
    auv_pos = np.empty((k, 2))
    auv_pos[0] = p0
    auv_pos[1:, 0] = px
    auv_pos[1:, 1] = py

    rr = config.risk_radius
    fn = _scd_kernel.kernel() if config.d_min > 0 else None  # d_min <= 0: numpy's error
    if fn is not None:  # the same arithmetic in one C call, bit for bit (_scd_kernel)
        given = (
            risk_radii(radii_in, cov, rr, obstacle_full_cov) if rr.variant == "literal" else None
        )
        out = _scd_kernel.run(
            fn, auv_pos, pos, cov, radii_in + rr.safety_margin, given,
            variant=rr.variant, sqrt_scale=rr.sqrt_scale, heading=float(psi_c), origin=p0,
            tie=1.0 if config.tie_break == "starboard" else -1.0,
            collinear_tol=config.collinear_tol, d_min=config.d_min,
            zone_first=config.zone_steps == "first",
            repulsion_zone=config.repulsion_radius == "zone",
        )  # fmt: skip
        return ScdResult(
            auv_positions=auv_pos,
            line_origin=p0,
            line_heading=float(psi_c),
            nominal_command=(float(psi_c), float(v_c)),
            obstacle_positions=pos,
            **out._asdict(),
        )
    return _detect_numpy(auv_pos, p0, pos, cov, radii_in, config, obstacle_full_cov, psi_c, v_c)


def _detect_numpy(
    auv_pos: np.ndarray,
    p0: np.ndarray,
    pos: np.ndarray,
    cov: np.ndarray,
    radii_in: np.ndarray,
    config: ScdConfig,
    obstacle_full_cov: np.ndarray | None,
    psi_c: float,
    v_c: float,
) -> ScdResult:
    """:func:`detect` after the AUV prediction, in numpy (the reference of the C kernel)."""
    n = pos.shape[1] - 1
    radii = risk_radii(radii_in, cov, config.risk_radius, obstacle_full_cov)
    gap = auv_pos[1:] - pos[:, 1:]
    sq = gap * gap
    risk = np.sqrt(sq[..., 0] + sq[..., 1]) <= radii[:, 1:]
    flagged = np.logical_or.reduce(risk, axis=1)  # risk.any(axis=1), without its wrapper
    first = np.where(flagged, risk.argmax(axis=1) + 1, 0)

    zc, zr = detection_zones(pos, radii)
    dist, cross = line_geometry(zc, p0, psi_c)
    unit, side = repulsion_direction(
        cross, psi_c, tie_break=config.tie_break, collinear_tol=config.collinear_tol
    )
    r_rep = zr if config.repulsion_radius == "zone" else radii[:, 1:]
    mag = repulsion_magnitude(dist, r_rep, config.d_min)
    # "first": the zone of the first flagged step only (first = 0, no step, when unflagged).
    use = np.arange(1, n + 1) == first[:, None] if config.zone_steps == "first" else risk
    rep = ((mag * use)[..., None] * unit).sum(axis=1)
    return ScdResult(
        auv_positions=auv_pos,
        line_origin=p0,
        line_heading=float(psi_c),
        nominal_command=(float(psi_c), float(v_c)),
        obstacle_positions=pos,
        radii=radii,
        risk=risk,
        flagged=flagged,
        first_risk_step=first,
        zone_centres=zc,
        zone_radii=zr,
        zone_distance=dist,
        zone_side=side,
        repulsion_unit=unit,
        repulsion_magnitude=mag,
        repulsion=rep,
    )

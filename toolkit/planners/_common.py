"""Pieces the sampling planners (VO, DWA, SB-MPC) share: the safety radius and the geometry of
a batch of predicted AUV paths against the tracked obstacles' predictions.

All three planners act on the same tracked estimates as TAPF and SCD-SAPF
(``Observation.target`` / ``.obstacles``, a ``toolkit.tracking.TrackerBank``), and widen each
obstacle's safety radius the way SCD's risk radius does (``docs/planners.md``).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from toolkit.planners.base import Observation


class SafetyRadiusConfig(BaseModel):
    """The radius an obstacle is kept out of: ``R = r_i + margin (+ c sqrt(tr P_pos))``.

    ``uncertainty = "sqrt"`` adds ``sqrt_scale`` times the RMS radial position error of the
    track (the square root of the trace of its 2x2 position covariance, m), which is SCD's
    ``"sqrt"`` risk radius (:class:`toolkit.collision.scd.RiskRadiusConfig`) with the same
    defaults, so the baselines keep the same distance from an uncertain track as SCD-SAPF.
    ``"none"`` uses the safety radius plus the margin only.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    margin: float = Field(
        default=1.0, ge=0.0, le=1e4, description="added to the safety radius, m (<= 10 km)"
    )
    uncertainty: Literal["none", "sqrt"] = "sqrt"
    sqrt_scale: float = Field(default=2.0, ge=0.0, le=1e3, description="c of 'sqrt', -")

    def radius(self, radii: np.ndarray, position_cov: np.ndarray) -> np.ndarray:
        """Widened radii.

        Parameters
        ----------
        radii : ndarray, shape (M,)
            Safety radii, m.
        position_cov : ndarray, shape (M, ..., 2, 2)
            Position covariances, m^2 (the estimate's, or one per prediction step).

        Returns
        -------
        ndarray, shape (M, ...)
            Radii, m.
        """
        cov = np.asarray(position_cov, dtype=float)
        r = np.asarray(radii, dtype=float).reshape((-1,) + (1,) * (cov.ndim - 3))
        out = r + self.margin + np.zeros(cov.shape[:-2])
        if self.uncertainty == "sqrt":
            tr = np.maximum(cov[..., 0, 0] + cov[..., 1, 1], 0.0)
            out = out + self.sqrt_scale * np.sqrt(tr)
        return out


def cruise_speed(obs: Observation, override: float | None) -> float:
    """The commanded speed without avoidance: ``override`` or the vehicle's, capped at max."""
    v = obs.vehicle.cruise_speed if override is None else override
    return float(min(v, obs.vehicle.max_speed))


def bearing(frm: np.ndarray, to: np.ndarray, default: float) -> float:
    """Bearing (rad, from +x, CCW) from ``frm`` to ``to`` (shape (2,)); ``default`` if equal."""
    dx, dy = float(to[0] - frm[0]), float(to[1] - frm[1])
    return math.atan2(dy, dx) if (dx != 0.0 or dy != 0.0) else default


def path_clearance(
    px: np.ndarray, py: np.ndarray, obstacles: np.ndarray, radii: np.ndarray
) -> np.ndarray:
    """Clearance of a batch of predicted AUV paths from predicted obstacles, per step.

    Parameters
    ----------
    px, py : ndarray, shape (B, N)
        AUV positions at the ends of steps ``1..N``, m.
    obstacles : ndarray, shape (M, N, 2)
        Obstacle positions at the same times, m.
    radii : ndarray, shape (M, N)
        Radii kept free at those times, m.

    Returns
    -------
    ndarray, shape (B, M, N)
        Centre distance minus radius, m (negative: inside).
    """
    dx = px[:, None, :] - obstacles[None, :, :, 0]
    dy = py[:, None, :] - obstacles[None, :, :, 1]
    return np.hypot(dx, dy) - radii[None, :, :]


def signed_offset(angle: np.ndarray, reference: float) -> np.ndarray:
    """``angle - reference`` wrapped to (-pi, pi]; negative is clockwise (to starboard)."""
    d = np.asarray(angle, dtype=float) - reference
    return np.arctan2(np.sin(d), np.cos(d))


#: Upper bound on the rollout samples of one planning step (candidates x steps x substeps):
#: each sample holds about a dozen float64 intermediates, so this is about 200 MB of memory
#: and a fraction of a second per step on one core. The shipped defaults use 0.5-3 % of it.
MAX_ROLLOUT_SAMPLES = 2_000_000
#: Upper bound on a cost weight or scale: beyond it a sum of terms overflows float64 long before
#: it changes a choice (weights here are 0.1-100).
MAX_WEIGHT = 1e6
#: Upper bound on a distance the user sets (margins, caps), m: a 10 km margin already makes
#: every obstacle in every scenario fill the plane.
MAX_DISTANCE_M = 1e4


def rollout_size_error(name: str, candidates: int, steps: int, substeps: int) -> str | None:
    """Why ``candidates x steps x substeps`` rollout samples are too many (``None``: fine).

    The message starts ``@name=value``, the form :func:`toolkit.errors.from_pydantic` turns into
    a one-line error naming the field.
    """
    total = int(candidates) * int(steps) * int(substeps)
    if total <= MAX_ROLLOUT_SAMPLES:
        return None
    return (
        f"@{name}={candidates} candidates x {steps} steps x {substeps} substeps = {total} "
        f"rollout samples a step exceeds the limit {MAX_ROLLOUT_SAMPLES} (about 200 MB)"
    )

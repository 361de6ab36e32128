"""Per-planner-step constants of the objective, computed once when the problem is built.

Everything that does not depend on the decision vector (obstacle predictions, radii,
detection-zone geometry, the distances ``d1`` of Eq. 21, the masks, the Eq. 19 repulsions of
the potential-field parameterisation, the attraction, the target prediction and the Eq. 3
window) lives in a :class:`CostContext`, so that ``evaluate`` only does the decision-dependent
work.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from toolkit.collision.scd import ScdResult
from toolkit.cost.config import CostConfig, DecisionConfig
from toolkit.vehicle import VehicleParams, VehicleState, fov_heading_window

__all__ = ["STRUCTURE", "CostContext", "attraction_vector", "build_context"]

#: Field metadata of the context fields that fix the compiled cost's structure (sizes and the
#: prediction model, which the rollout builds into the graph); every other field is data, a
#: parameter of the compiled cost (:mod:`toolkit.cost.compiled`).
STRUCTURE = {"structure": True}


@dataclass(frozen=True, kw_only=True)
class CostContext:
    """Decision-independent data of one avoidance problem.

    Attributes
    ----------
    m, n : int
        Number of obstacles and of prediction steps.
    dt : float
        Prediction step, s.
    params : VehicleParams
        AUV parameters (for the predictions and the speed bound).
    substeps : int
        Simpson panels per prediction step.
    x0, y0, psi0, v0 : float
        Current AUV position (m), heading (rad), speed (m/s).
    centre_x, centre_y : ndarray, shape (M, N)
        Centres the clearance is measured from: detection-zone centres (clearance "paper" and
        "predicted") or predicted obstacle positions ("obstacle"), m.
    rel_x, rel_y : ndarray, shape (M, N)
        ``centre - current AUV position``, m (for ``d``, Eq. 21).
    d1 : ndarray, shape (M, N)
        Distance from each centre to the current AUV position, m (Eq. 21).
    radius : ndarray, shape (M, N)
        ``R_ij`` of the risk term, m.
    mask : ndarray, shape (M, N), or None
        1.0 for obstacle-steps in the risk sum, 0.0 otherwise; ``None`` = all.
    target_xn, target_yn : float
        Predicted target position at step N, m.
    fov_centre, fov_half : float
        Eq. (3) heading window ``fov_centre +- fov_half``, rad.
    f_att : ndarray, shape (1, 2)
        Attraction of the potential-field parameterisation (dimension of ``k_att``).
    f_rep : ndarray, shape (M, 2)
        Eq. (19) repulsion vectors with ``k = 1``, or their unit directions
        (``DecisionConfig.repulsion``); zero for unflagged obstacles.
    flagged : ndarray of bool, shape (M,)
        Obstacles flagged by SCD.
    obs_xn, obs_yn : ndarray, shape (M, 1)
        Predicted obstacle positions at step N, m (the ``approach`` term).
    obs_vxn, obs_vyn : ndarray, shape (M, 1)
        Predicted obstacle velocities over the last prediction step, m/s.
    approach_radius : ndarray, shape (M, 1)
        Eq. (17) risk radius at step N, m.
    approach_horizon : float
        ``CostConfig.approach_horizon``, s.

    ``m``, ``n``, ``dt``, ``params`` and ``substeps`` are structure (:data:`STRUCTURE`);
    the other fields are the step's data.
    """

    m: int = field(metadata=STRUCTURE)
    n: int = field(metadata=STRUCTURE)
    dt: float = field(metadata=STRUCTURE)
    params: VehicleParams = field(metadata=STRUCTURE)
    substeps: int = field(metadata=STRUCTURE)
    x0: float
    y0: float
    psi0: float
    v0: float
    centre_x: np.ndarray
    centre_y: np.ndarray
    rel_x: np.ndarray
    rel_y: np.ndarray
    d1: np.ndarray
    radius: np.ndarray
    mask: np.ndarray | None
    target_xn: float
    target_yn: float
    fov_centre: float
    fov_half: float
    f_att: np.ndarray
    f_rep: np.ndarray
    flagged: np.ndarray
    obs_xn: np.ndarray
    obs_yn: np.ndarray
    obs_vxn: np.ndarray
    obs_vyn: np.ndarray
    approach_radius: np.ndarray
    approach_horizon: float


def attraction_vector(
    position: np.ndarray, target: np.ndarray, *, form: str, k_att: float
) -> np.ndarray:
    """Attraction of the potential-field heading: ``k_att`` times unit vector or Eq. (4) gradient.

    Parameters
    ----------
    position, target : ndarray, shape (2,)
        AUV position and target estimate, m.
    form : {"unit", "linear"}
        ``k_att (x_g - x) / |x_g - x|`` or ``k_att (x_g - x)`` (the corrected Eq. 6).
    k_att : float
        Attraction coefficient.

    Returns
    -------
    ndarray, shape (2,)
        Zero when the AUV is on the target (unit form).
    """
    d = np.asarray(target, dtype=float) - np.asarray(position, dtype=float)
    if form == "linear":
        return k_att * d
    if form == "unit":
        rho = float(np.hypot(d[0], d[1]))
        return k_att * d / rho if rho > 0.0 else np.zeros(2)
    raise ValueError(f"attraction_vector: form must be 'unit' or 'linear', got {form!r}")


def _repulsion(rep: np.ndarray, form: str) -> np.ndarray:
    if form == "eq19":
        return np.ascontiguousarray(rep)
    if form == "unit":
        norm = np.sqrt(rep[:, 0] ** 2 + rep[:, 1] ** 2)
        return rep / np.where(norm > 0.0, norm, 1.0)[:, None]
    raise ValueError(f"build_context: decision.repulsion must be 'eq19' or 'unit', got {form!r}")


def build_context(
    scd: ScdResult,
    auv: VehicleState,
    params: VehicleParams,
    dt: float,
    target_position: np.ndarray,
    target_prediction: np.ndarray,
    cost: CostConfig,
    decision: DecisionConfig,
    *,
    substeps: int = 1,
) -> CostContext:
    """Precompute the decision-independent data of one problem from an SCD result.

    Parameters
    ----------
    scd : ScdResult
        SCD geometry of this step (:func:`toolkit.collision.detect`).
    auv : VehicleState
        Current AUV state.
    params : VehicleParams
        AUV parameters.
    dt : float
        Prediction step, s (the one SCD used).
    target_position : ndarray, shape (2,)
        Current target estimate, m (for the attraction).
    target_prediction : ndarray, shape (N + 1, 2)
        Predicted target positions, m (index 0 current; step 1 sets the Eq. 3 window, step N
        the goal term).
    cost, decision : CostConfig, DecisionConfig
        Objective and decision configuration.
    substeps : int
        Simpson panels per prediction step.
    """
    n = scd.n_steps
    tp = np.asarray(target_prediction, dtype=float)
    if tp.shape != (n + 1, 2):
        raise ValueError(
            f"build_context: target_prediction must have shape ({n + 1}, 2), got {tp.shape}"
        )
    tgt = np.asarray(target_position, dtype=float).reshape(-1)
    if tgt.shape != (2,):
        raise ValueError(f"build_context: target_position must have shape (2,), got {tgt.shape}")
    if cost.clearance == "obstacle":
        centres = scd.obstacle_positions[:, 1:, :]
        radius = scd.radii[:, 1:]
    else:
        centres = scd.zone_centres
        radius = scd.zone_radii if cost.radius == "zone" else scd.radii[:, 1:]
    cx = np.ascontiguousarray(centres[..., 0])
    cy = np.ascontiguousarray(centres[..., 1])
    rel_x = cx - auv.x
    rel_y = cy - auv.y
    if cost.mask == "none":
        mask = None
    elif cost.mask == "obstacle":
        mask = np.repeat(scd.flagged[:, None], n, axis=1).astype(float)
    else:
        mask = scd.risk.astype(float)
    p0 = np.array([auv.x, auv.y])
    obs = scd.obstacle_positions
    m = scd.n_obstacles
    obs_v = (obs[:, n, :] - obs[:, n - 1, :]) / float(dt) if n >= 1 else np.zeros((m, 2))
    lo, hi = fov_heading_window(p0, tp[1], params.fov)
    f_att = attraction_vector(p0, tgt, form=decision.attraction, k_att=decision.k_att)
    return CostContext(
        m=scd.n_obstacles,
        n=n,
        dt=float(dt),
        params=params,
        substeps=int(substeps),
        x0=float(auv.x),
        y0=float(auv.y),
        psi0=float(auv.psi),
        v0=float(auv.v),
        centre_x=cx,
        centre_y=cy,
        rel_x=rel_x,
        rel_y=rel_y,
        d1=np.sqrt(rel_x * rel_x + rel_y * rel_y),
        radius=np.ascontiguousarray(radius),
        mask=mask,
        target_xn=float(tp[n, 0]),
        target_yn=float(tp[n, 1]),
        fov_centre=float(0.5 * (lo + hi)),
        fov_half=float(0.5 * (hi - lo)),
        f_att=f_att.reshape(1, 2),
        f_rep=_repulsion(scd.repulsion, decision.repulsion),
        flagged=scd.flagged,
        obs_xn=np.ascontiguousarray(obs[:, n, 0:1]),
        obs_yn=np.ascontiguousarray(obs[:, n, 1:2]),
        obs_vxn=np.ascontiguousarray(obs_v[:, 0:1]),
        obs_vyn=np.ascontiguousarray(obs_v[:, 1:2]),
        approach_radius=np.ascontiguousarray(scd.radii[:, n : n + 1]),
        approach_horizon=float(cost.approach_horizon),
    )

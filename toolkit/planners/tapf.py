"""The traditional artificial potential field (TAPF), the paper's baseline (Section 3.1).

Eq. (4)-(8), with the signs corrected (``docs/tapf.md``):

* attraction, the negative gradient of Eq. (4) ``U = k rho^2 / 2``::

      F_att = k_att (x_g - x)                       (form "linear", Eq. 4-6)

  or, as named alternatives, its unit-vector form ``k_att (x_g - x) / |x_g - x|`` ("unit")
  and the linear form with its magnitude capped at ``attraction_cap`` ("capped");
* repulsion, the negative gradient of Eq. (5) (Khatib), pointing from the obstacle to the AUV::

      F_rep = k_rep (1/rho - 1/rho_0) (1/rho^2) (x - x_o)/rho     if rho <= rho_0, else 0

  ("gradient"); the paper's Eq. (7) drops the ``1/rho`` that normalises ``x - x_o``
  ("paper" form keeps that, with the direction corrected);
* Eq. (8): ``F = F_att + sum F_rep``. The AUV moves along ``F`` at constant speed
  (``speed_mode = "constant"``: Section 3.1, "the robot moves at a constant speed in the
  direction of the resulting force"), or, as a named reading of Section 4.1's deadlock
  "causing it to stop moving", at the speed of the net force's projection on the attraction
  (``"projection"``)::

      V_c = V_cruise * clip(F . F_att / |F_att|^2, 0, 1)

  which is the cruise speed when no obstacle acts and 0 where the repulsion cancels the
  attraction (the local minimum).

TAPF acts on the tracked estimates it is given (``Observation.target`` / ``.obstacles``).
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from toolkit.planners.base import Command, Observation

#: ``auvoa tune``'s space for TAPF: the Eq. (4)-(7) gains and the repulsion's range.
SEARCH_SPACE: tuple[dict[str, Any], ...] = (
    {"name": "planner.k_att", "low": 0.2, "high": 5.0, "log": True},
    {"name": "planner.k_rep", "low": 0.5, "high": 50.0, "log": True},
    {"name": "planner.rho_0", "low": 1.0, "high": 8.0},
)


class TapfConfig(BaseModel):
    """TAPF parameters; defaults are the paper's Section 4.1 settings."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    k_att: float = Field(default=1.0, gt=0.0)
    k_rep: float = Field(default=5.0, ge=0.0)
    rho_0: float = Field(default=2.0, gt=0.0, description="influence range, m")
    distance: Literal["centre", "surface"] = Field(
        default="centre",
        description="rho measured to the obstacle's centre (Eq. 5 literally) or to its safety circle",
    )
    attraction: Literal["linear", "unit", "capped"] = "linear"
    attraction_cap: float = Field(default=5.0, gt=0.0, description="|F_att| cap of 'capped'")
    repulsion: Literal["gradient", "paper"] = "gradient"
    speed: float | None = Field(default=None, ge=0.0, description="m/s; None = cruise speed")
    speed_mode: Literal["constant", "projection"] = Field(
        default="constant",
        description="constant speed (Section 3.1) or the net force's projection on the "
        "attraction times the speed (Section 4.1's 'stop moving')",
    )
    rho_min: float = Field(default=1e-3, gt=0.0, description="floor on rho, m")


def attraction_force(
    x: np.ndarray, x_g: np.ndarray, *, k_att: float, form: str, cap: float = 5.0
) -> np.ndarray:
    """Attractive force (Eq. 4-6, corrected sign) on the AUV at ``x`` towards ``x_g``.

    Parameters
    ----------
    x, x_g : ndarray, shape (2,)
        AUV and goal (target) positions, m.
    k_att : float
        Attraction coefficient ``k``.
    form : {"linear", "unit", "capped"}
        ``k (x_g - x)``; its unit vector times ``k``; or the linear form with ``|F| <= cap``.
    """
    d = np.asarray(x_g, dtype=float) - np.asarray(x, dtype=float)
    rho = float(np.hypot(d[0], d[1]))
    if form == "linear":
        return k_att * d
    if form == "unit":
        return k_att * d / rho if rho > 0 else np.zeros(2)
    if form == "capped":
        f = k_att * d
        mag = k_att * rho
        return f * (cap / mag) if mag > cap else f
    raise ValueError(f"attraction_force: form must be linear, unit or capped, got {form!r}")


def repulsion_forces(
    x: np.ndarray,
    x_o: np.ndarray,
    *,
    k_rep: float,
    rho_0: float,
    form: str = "gradient",
    rho_min: float = 1e-3,
    radii: np.ndarray | None = None,
) -> np.ndarray:
    """Repulsive forces (Eq. 5, 7; direction from obstacle to AUV) of ``M`` obstacles.

    Parameters
    ----------
    x : ndarray, shape (2,)
        AUV position, m.
    x_o : ndarray, shape (M, 2)
        Obstacle positions (centres), m.
    k_rep, rho_0 : float
        Repulsion coefficient ``m`` and influence range ``rho_0`` (m).
    form : {"gradient", "paper"}
        ``(x - x_o)/rho`` (the true gradient of Eq. 5) or the unnormalised ``x - x_o`` of Eq. 7.
    radii : ndarray, shape (M,), optional
        If given, ``rho`` is the distance to each obstacle's safety circle (centre distance
        minus radius) instead of to its centre.

    Returns
    -------
    ndarray, shape (M, 2)
    """
    diff = np.asarray(x, dtype=float)[None, :] - np.asarray(x_o, dtype=float).reshape(-1, 2)
    centre = np.maximum(np.hypot(diff[:, 0], diff[:, 1]), rho_min)
    rho = centre if radii is None else np.maximum(centre - np.asarray(radii, dtype=float), rho_min)
    mag = np.where(rho <= rho_0, k_rep * (1.0 / rho - 1.0 / rho_0) / rho**2, 0.0)
    if form == "gradient":
        direction = diff / centre[:, None]
    elif form == "paper":
        direction = diff
    else:
        raise ValueError(f"repulsion_forces: form must be gradient or paper, got {form!r}")
    return mag[:, None] * direction


def force_share(f: np.ndarray, f_att: np.ndarray) -> float:
    """``F . F_att / |F_att|^2``: the net force's component along the attraction, as a share of
    it (1 if ``F_att`` is zero, at the goal).

    1 without repulsion (or one perpendicular to the attraction); 0 where the repulsions
    cancel the attraction along its direction, the local minimum of Section 4.1 ("the
    repulsive forces ... are equal in magnitude but opposite in direction to the target
    attraction force"; the remedy makes "the net force at this point ... not zero"); negative
    once they outweigh it. ``info["f_share"]`` of every TAPF step; the episode metric
    ``local_minimum_s`` is the first time it reaches 0 (interpolated between steps).
    """
    a2 = float(f_att[0] ** 2 + f_att[1] ** 2)
    if a2 <= 0.0:
        return 1.0
    return float((f[0] * f_att[0] + f[1] * f_att[1]) / a2)


def projection_speed_factor(f: np.ndarray, f_att: np.ndarray) -> float:
    """``clip(F . F_att / |F_att|^2, 0, 1)``: the share of the attraction the net force keeps.

    Parameters
    ----------
    f, f_att : ndarray, shape (2,)
        Net force (Eq. 8) and attraction (Eq. 6), in the same (force) units.

    Returns
    -------
    float
        1 when no repulsion acts (or it is perpendicular to the attraction), 0 when the
        repulsion cancels or reverses the attraction; 1 if ``F_att`` is zero (at the goal).
    """
    return float(np.clip(force_share(f, f_att), 0.0, 1.0))


class TapfPlanner:
    """TAPF: head along ``F_att + sum F_rep`` (Eq. 8) at constant or projected speed."""

    name = "tapf"

    def __init__(self, config: TapfConfig | None = None) -> None:
        self.config = config or TapfConfig()

    def reset(self, *, rng: np.random.Generator) -> None:  # deterministic: rng unused
        del rng

    def plan(self, obs: Observation) -> Command:
        c = self.config
        x = obs.auv.position
        goal = obs.target.estimate().position[0]
        f_att = attraction_force(x, goal, k_att=c.k_att, form=c.attraction, cap=c.attraction_cap)
        obstacles = obs.obstacles.estimate().position
        f_rep = repulsion_forces(
            x,
            obstacles,
            k_rep=c.k_rep,
            rho_0=c.rho_0,
            form=c.repulsion,
            rho_min=c.rho_min,
            radii=obs.obstacle_radii if c.distance == "surface" else None,
        )
        f = f_att + f_rep.sum(axis=0)
        norm = float(np.hypot(f[0], f[1]))
        # An exactly zero net force (the local minimum) leaves the heading unchanged.
        psi_c = float(np.arctan2(f[1], f[0])) if norm > 1e-12 else obs.auv.psi
        speed = obs.vehicle.cruise_speed if c.speed is None else c.speed
        if c.speed_mode == "projection":
            speed *= projection_speed_factor(f, f_att)
        return Command(
            psi_c=psi_c,
            v_c=speed,
            info={
                "f_att": float(np.hypot(*f_att)),
                "f_rep": float(np.hypot(*f_rep.sum(axis=0))),
                "f_share": force_share(f, f_att),
            },
        )

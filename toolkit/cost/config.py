"""Configuration of the SAPF objective (Eq. 20-21) and of its decision parameterisation.

The objective is a weighted sum of named terms (:mod:`toolkit.cost.terms`); which terms, their
weights and their variants are configuration, never code. Two presets:

* ``"paper"``: the literal Eq. (20): unit weights on ``sum |R_ij - l_ij|``, ``|psi - psi_0|``
  and ``|V - V_0|``, with ``l_ij = d + d1 + d2`` (Eq. 21) and the risk radius ``R_ij``; no other
  term, every obstacle in the sum (no masking).
* ``"eq20-hinge"``: Eq. (20)'s three terms only (risk, heading change, speed change) with the
  hinge correction of the risk term (the default's ``max(0, R - d2)`` on the zone, in place of
  ``|R - l|``); weights chosen once, by rule: Eq. (20)'s unit weights on the two change terms
  and the default's risk weight 10; no goal, FOV or approach term.
* ``"default"`` (= ``CostConfig()``): a hinge on the intrusion of the AUV's predicted position
  into each detection zone, plus heading/speed change, goal progress and a field-of-view term.
  ``docs/scd-sapf.md`` explains why the literal form does not make the AUV avoid obstacles.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

__all__ = ["PRESETS", "CostConfig", "DecisionConfig", "Weights", "cost_preset"]

Phi = Literal["abs", "smooth-abs", "hinge", "smooth-hinge"]
Change = Literal["abs", "smooth-abs"]

_SMOOTH = {"abs": "smooth-abs", "hinge": "smooth-hinge"}


class Weights(BaseModel):
    """Term weights of the objective (>= 0; a zero weight removes the term).

    Units: ``risk`` per metre of ``R - l`` per obstacle-step, ``heading`` per radian, ``speed``
    per m/s, ``goal`` per metre, ``fov`` per radian outside the Eq. (3) window, ``approach``
    per metre of ``R_iN - d_cpa`` per obstacle (not in Eq. 20; ``toolkit.cost.terms``).

    ``speed`` (0.9) exceeds ``1.58 * goal``: a held speed change ``dV`` moves the predicted
    position at step N by at most ``dV (N dt - tau_v (1 - exp(-N dt / tau_v)))``, 1.58 dV for
    the paper's N = 5, dt = 0.5 s, tau_v = 1 s, so a speed change never pays for itself by
    goal progress alone, only by lowering the risk term. With the former 0.5 the optimiser
    sprinted to ``max_speed`` whenever SCD flagged a risk. 0.9 is the middle of the range
    that ``auvoa tune`` found best on the scenario families and that satisfies the bound
    (``docs/scd-sapf.md``, "Speed policy").

    ``heading`` is 0.35 (per radian) and ``approach`` 10 (per metre of intrusion of the closest
    approach past the horizon into the risk radius), chosen together on the scenario families
    (family seed 0, 128 encounters; ``auvoa compare --config studies/configs/approach-term.toml``)
    and checked on held-out family seed 2: 128 of 128 encounters pass (the former 1.0 / 0: 125),
    1.5 s faster. A lower heading weight alone makes turning cheap, and the potential-field turn
    for a crossing obstacle runs along the obstacle's track, so SCD-SAPF raced paper scenario 4's
    accelerating obstacle at its file speed and lost by 1.2 cm; the ``approach`` term sees the end
    of that race, which the N-step horizon cuts off, and the AUV passes behind
    (``docs/scd-sapf.md``, "Beyond the horizon").
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    risk: float = Field(default=10.0, ge=0.0)
    heading: float = Field(default=0.35, ge=0.0)
    speed: float = Field(default=0.9, ge=0.0)
    goal: float = Field(default=0.5, ge=0.0)
    fov: float = Field(default=10.0, ge=0.0)
    approach: float = Field(default=10.0, ge=0.0)


class CostConfig(BaseModel):
    """The objective of Eq. (20) as a composition of named, weighted terms.

    Attributes
    ----------
    weights : Weights
        Term weights.
    phi : {"abs", "smooth-abs", "hinge", "smooth-hinge"}
        Penalty applied to ``x = R_ij - l_ij`` in the risk term: ``|x|`` (the paper),
        ``sqrt(x^2 + eps^2) - eps``, ``max(0, x)`` or the softplus
        ``log(1 + exp(beta x)) / beta``.
    change : {"abs", "smooth-abs"}
        Penalty on the heading and speed changes ``psi - psi_0`` (wrapped) and ``V - V_0``.
    clearance : {"paper", "predicted", "obstacle"}
        The clearance ``l_ij``: ``d + d1 + d2`` (Eq. 21: distances from the detection-zone
        centre to the AUV trajectory line, to the AUV's current position and to its predicted
        position at step j); ``d2`` alone; or the distance from the predicted *obstacle*
        position ``X_obs_ij`` (not the zone centre) to the AUV's predicted position.
    radius : {"risk", "zone"}
        ``R_ij`` in the risk term: the Eq. (17) risk radius, or the detection-zone radius.
        ``"obstacle"`` clearance always uses the risk radius (the zone is not involved).
    mask : {"none", "obstacle", "step"}
        Which obstacle-steps enter the risk sum: all (the paper's "obstacles in the field of
        view"), all steps of obstacles flagged by SCD, or only the flagged steps.
    smooth : bool
        Replace every ``abs`` by ``smooth-abs`` and every ``hinge`` by ``smooth-hinge`` (for
        gradient solvers); the goal distance becomes ``sqrt(|.|^2 + eps^2)``.
    smooth_eps : float
        ``eps`` of the smooth abs and of the smooth goal distance (m, rad or m/s: applied to
        each term in its own unit).
    softplus_beta : float
        ``beta`` of the softplus, 1/unit of its argument.
    approach_horizon : float
        How far past step N the ``approach`` term looks, s: the closest approach of the AUV
        and each obstacle, both carried on from step N at their step-N velocities, within
        this time.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    weights: Weights = Field(default_factory=Weights)
    phi: Phi = "hinge"
    change: Change = "abs"
    clearance: Literal["paper", "predicted", "obstacle"] = "predicted"
    radius: Literal["risk", "zone"] = "zone"
    mask: Literal["none", "obstacle", "step"] = "none"
    smooth: bool = False
    smooth_eps: float = Field(default=1e-2, gt=0.0)
    softplus_beta: float = Field(default=10.0, gt=0.0)
    approach_horizon: float = Field(default=5.0, ge=0.0, le=600.0)

    @property
    def effective_phi(self) -> Phi:
        """``phi`` after the ``smooth`` switch."""
        return _SMOOTH.get(self.phi, self.phi) if self.smooth else self.phi  # type: ignore[return-value]

    @property
    def effective_change(self) -> Change:
        """``change`` after the ``smooth`` switch."""
        return "smooth-abs" if self.smooth else self.change

    def smoothed(self, smooth: bool = True) -> CostConfig:
        """The same configuration with the smooth switch set to ``smooth``."""
        return self.model_copy(update={"smooth": smooth})


PRESETS: dict[str, CostConfig] = {
    "paper": CostConfig(
        weights=Weights(risk=1.0, heading=1.0, speed=1.0, goal=0.0, fov=0.0, approach=0.0),
        phi="abs",
        change="abs",
        clearance="paper",
        radius="risk",
        mask="none",
    ),
    "eq20-hinge": CostConfig(
        weights=Weights(risk=10.0, heading=1.0, speed=1.0, goal=0.0, fov=0.0, approach=0.0)
    ),
    "default": CostConfig(),
}


def cost_preset(name: str) -> CostConfig:
    """A named cost preset: ``"paper"`` (literal Eq. 20), ``"eq20-hinge"`` (Eq. 20's terms with
    the hinge) or ``"default"``."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(
            f"cost_preset: name must be one of {sorted(PRESETS)}, got {name!r}"
        ) from None


class DecisionConfig(BaseModel):
    """The decision vector of the avoidance problem and its bounds.

    Attributes
    ----------
    kind : {"potential-field", "direct", "sequence"}
        ``"potential-field"``: ``x = (k_1..k_M, V_c)``, the paper's SCD-SAPF (Sections 3.3,
        4.3): the commanded heading is the direction of ``F_att + sum_i k_i F_rep_i`` (Eq. 19
        repulsions from the SCD step), the speed is ``V_c``. ``"direct"``: ``x = (psi_c, V_c)``
        (Eq. 22 read literally). ``"sequence"``: ``x = (psi_1, V_1, ..., psi_N, V_N)``, one
        command per prediction step (for MPC).
    attraction : {"unit", "linear"}
        ``F_att`` of the potential-field heading: ``k_att`` times the unit vector toward the
        target estimate, or the linear Eq. (4) gradient ``k_att (x_g - x)``.
    k_att : float
        Attraction coefficient (the paper: 1).
    repulsion : {"eq19", "unit"}
        What ``k_i`` multiplies: the Eq. (19) repulsion vector (the paper; its magnitude spans
        orders of magnitude, ``~1/d^3``, so the useful gains can be a tiny sliver of
        ``[0, k_max]``), or its unit direction (``k_i`` is then the repulsion-to-attraction
        ratio for the unit attraction: better conditioned for a stochastic search).
    k_max : float
        Upper bound of each repulsion gain ``k_i`` (lower bound 0).
    v_min : float
        Lower bound of the commanded speed, m/s (upper bound: ``VehicleParams.max_speed``).
    heading_span : float
        Direct/sequence headings are bounded to ``psi_0 +- heading_span``, rad (``pi``: any
        heading).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    kind: Literal["potential-field", "direct", "sequence"] = "potential-field"
    attraction: Literal["unit", "linear"] = "unit"
    k_att: float = Field(default=1.0, gt=0.0)
    repulsion: Literal["eq19", "unit"] = "eq19"
    k_max: float = Field(default=20.0, gt=0.0)
    v_min: float = Field(default=0.1, ge=0.0)
    heading_span: float = Field(default=math.pi, gt=0.0, le=math.pi)

"""Identification of the paper's Eq. (1) from step responses of the Eq. (2) plant.

The planners predict with the first-order lags of Eq. (1),

.. math::

    \\dot V = (V_c - V) / \\tau_v, \\qquad
    \\dot\\psi = \\mathrm{clip}(\\mathrm{wrap}(\\psi_c - \\psi) / \\tau_\\psi, -r_{max}, r_{max}),

while the simulated vehicle may be the 3-DOF REMUS 100 of :mod:`toolkit.plant` under its
speed and heading controller. As a lab would, we fit ``tau_v``, ``tau_psi`` and ``r_max`` to
that vehicle's step responses, so that the planners' model is the best first-order fit of the
vehicle: from the steady straight run at the cruise speed, speed steps (to 1.5x and 0.5x the
cruise speed) and heading steps (20 and 90 degrees to port; the hull is port-starboard
symmetric, so steps to starboard are their mirror images) are simulated for ``DURATION`` seconds
each and sampled at the controller rate; ``tau_v`` is fitted to the surge speeds, ``tau_psi``
and ``r_max`` jointly to the headings, by :func:`scipy.optimize.least_squares` on the
closed-form Eq. (1) responses (:func:`toolkit.vehicle.heading_error`) in log-parameters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cache

import numpy as np

from toolkit.ops import NUMPY
from toolkit.plant import Eq2Plant, VehicleModelSpec, top_speed
from toolkit.vehicle import VehicleParams, VehicleState, heading_error

#: Sampling (controller) interval of the experiments, s, and their length, s.
SAMPLE_DT = 0.05
DURATION = 30.0
HEADING_STEPS_DEG = (20.0, 90.0)
SPEED_FACTORS = (1.5, 0.5)


@dataclass(frozen=True)
class Response:
    """One step experiment: times (s), the commanded value and the plant's response."""

    kind: str  # "speed" or "heading"
    command: float  # m/s or rad (heading relative to the initial heading)
    initial: float  # m/s or rad
    t: np.ndarray
    y: np.ndarray  # surge speed (m/s) or heading (rad, unwrapped, relative)


@dataclass(frozen=True)
class Eq1Fit:
    """Fitted Eq. (1) parameters and the fit's residuals (RMS per experiment, SI units)."""

    tau_v: float
    tau_psi: float
    max_yaw_rate: float
    cruise_speed: float
    responses: tuple[Response, ...] = field(repr=False)
    rms: tuple[float, ...] = field(repr=False)

    def predict(self, r: Response) -> np.ndarray:
        """The fitted Eq. (1) response to experiment ``r``."""
        if r.kind == "speed":
            return r.command + (r.initial - r.command) * np.exp(-r.t / self.tau_v)
        e = heading_error(NUMPY, r.command - r.initial, r.t, self.tau_psi, self.max_yaw_rate)
        return r.command - e


#: The fastest speed step commands this fraction of the hull's top speed at most: at the top
#: speed itself the thrust saturates and the approach is no longer a first-order lag.
TOP_SPEED_MARGIN = 0.95


def _experiment(spec: VehicleModelSpec, params: VehicleParams, kind: str, value: float) -> Response:
    plant = Eq2Plant(params, spec)
    u0 = params.cruise_speed if params.cruise_speed > 0 else 1.0
    plant.reset(VehicleState(x=0.0, y=0.0, psi=0.0, v=u0))
    # A straight run at u0 with v = r = 0 is already the steady state: the controller's drag
    # feed-forward holds it with zero error and zero integrator.
    n = round(DURATION / SAMPLE_DT)
    t = np.arange(n + 1) * SAMPLE_DT
    y = np.empty(n + 1)
    s = plant.body_state
    y[0] = s[3] if kind == "speed" else s[2]
    psi_c, v_c = (0.0, value) if kind == "speed" else (value, u0)
    t0 = 0.0
    for k in range(n):
        step = plant.advance(psi_c, v_c, t0 + k * SAMPLE_DT, SAMPLE_DT, 1)
        y[k + 1] = step.state.v if kind == "speed" else plant.body_state[2]
    initial = float(y[0])
    return Response(kind=kind, command=value, initial=initial, t=t, y=y)


def reachable_speed(spec: VehicleModelSpec, params: VehicleParams) -> float:
    """The fastest speed the Eq. (2) vehicle can hold: ``max_speed``, or less where the hull's
    thrust limit tops it out first (Prestero's REMUS 100 at 10 N: 2.484 m/s)."""
    plant = Eq2Plant(params, spec)
    return min(params.max_speed, top_speed(plant.hull, plant.max_thrust))


def step_responses(spec: VehicleModelSpec, params: VehicleParams) -> tuple[Response, ...]:
    """The identification experiments (speed steps, then heading steps)."""
    u0 = params.cruise_speed if params.cruise_speed > 0 else 1.0
    reach = reachable_speed(spec, params)
    out = [
        _experiment(spec, params, "speed", min(f * u0, TOP_SPEED_MARGIN * reach))
        for f in SPEED_FACTORS
    ]
    out += [_experiment(spec, params, "heading", math.radians(d)) for d in HEADING_STEPS_DEG]
    return tuple(out)


def fit_eq1(responses: tuple[Response, ...], cruise_speed: float) -> Eq1Fit:
    """Least-squares fit of Eq. (1)'s ``tau_v``, ``tau_psi``, ``r_max`` to step responses."""
    from scipy.optimize import least_squares

    speed = [r for r in responses if r.kind == "speed"]
    head = [r for r in responses if r.kind == "heading"]
    if not speed or not head:
        raise ValueError("fit_eq1: needs at least one speed and one heading step response")

    def res_v(p: np.ndarray) -> np.ndarray:
        tau = math.exp(p[0])
        return np.concatenate(
            [r.command + (r.initial - r.command) * np.exp(-r.t / tau) - r.y for r in speed]
        )

    def res_psi(p: np.ndarray) -> np.ndarray:
        tau, rmax = math.exp(p[0]), math.exp(p[1])
        return np.concatenate(
            [
                r.command - heading_error(NUMPY, r.command - r.initial, r.t, tau, rmax) - r.y
                for r in head
            ]
        )

    fv = least_squares(res_v, x0=[0.0], method="lm")
    fp = least_squares(res_psi, x0=[0.0, math.log(0.2)], method="lm")
    fit = Eq1Fit(
        tau_v=math.exp(fv.x[0]),
        tau_psi=math.exp(fp.x[0]),
        max_yaw_rate=math.exp(fp.x[1]),
        cruise_speed=cruise_speed,
        responses=responses,
        rms=(),
    )
    rms = tuple(float(np.sqrt(np.mean((fit.predict(r) - r.y) ** 2))) for r in responses)
    return Eq1Fit(
        tau_v=fit.tau_v,
        tau_psi=fit.tau_psi,
        max_yaw_rate=fit.max_yaw_rate,
        cruise_speed=cruise_speed,
        responses=responses,
        rms=rms,
    )


@cache
def identify_eq1(spec: VehicleModelSpec, params: VehicleParams) -> Eq1Fit:
    """Eq. (1) fitted to the Eq. (2) plant's step responses (cached per spec and parameters)."""
    return fit_eq1(step_responses(spec, params), params.cruise_speed)


def planner_params(spec: VehicleModelSpec, params: VehicleParams) -> VehicleParams:
    """The Eq. (1) parameters the planners predict with under ``spec`` (see
    ``VehicleModelSpec.planner_model``).

    For the Eq. (2) plant with ``planner_model = "identified"``: the lags and turn rate of
    :func:`identify_eq1` (cached there), and ``max_speed`` (and a ``cruise_speed`` above it)
    lowered to :func:`reachable_speed`, so no planner plans with a speed the thrust cannot make.
    """
    if spec.plant != "eq2" or spec.planner_model == "scenario":
        return params
    fit = identify_eq1(spec, params)
    top = reachable_speed(spec, params)
    return replace(
        params,
        tau_v=fit.tau_v,
        tau_psi=fit.tau_psi,
        max_yaw_rate=fit.max_yaw_rate,
        max_speed=min(params.max_speed, top),
        cruise_speed=min(params.cruise_speed, top),
    )

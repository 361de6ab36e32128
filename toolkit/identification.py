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
#: Further starts ``(log tau_psi, log r_max)`` of the heading fit (after ``(0, log 0.2)``).
HEADING_STARTS = ((math.log(0.3), math.log(0.05)), (math.log(0.3), math.log(0.5)))
#: Their bounds (log s, log rad/s): tau_psi in [0.01, 100] s, r_max in [0.001, 10] rad/s.
HEADING_BOUNDS = ([math.log(0.01), math.log(1e-3)], [math.log(100.0), math.log(10.0)])
#: Relative drop of the heading fit's cost for which another start's answer is taken.
HEADING_BETTER = 0.01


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
    # The heading fit has a second minimum, a slow pure lag with the rate limit never active
    # (Fossen's hull at 0.5 m/s: tau_psi 15.9 s, heading RMS 11 deg, from the default start);
    # further starts from a quicker lag and other turn rates, and the default start's answer
    # is kept unless another lowers the squared residual by more than HEADING_BETTER (so a
    # fit the default start already found is left exactly as it was).
    fp = least_squares(res_psi, x0=[0.0, math.log(0.2)], method="lm")
    for x0 in HEADING_STARTS:
        other = least_squares(res_psi, x0=list(x0), method="trf", bounds=HEADING_BOUNDS)
        if other.cost < fp.cost * (1.0 - HEADING_BETTER):
            fp = other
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


def identify_at(spec: VehicleModelSpec, params: VehicleParams, speed: float) -> Eq1Fit:
    """:func:`identify_eq1` from a straight run at ``speed`` (m/s) instead of the cruise speed
    (the scenario's other parameters, ``max_speed`` among them, as given)."""
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"identify_at: speed must be finite and > 0 m/s, got {speed!r}")
    return identify_eq1(
        spec, replace(params, cruise_speed=speed, max_speed=max(params.max_speed, speed))
    )


@cache
def identify_eq1(spec: VehicleModelSpec, params: VehicleParams) -> Eq1Fit:
    """Eq. (1) fitted to the Eq. (2) plant's step responses (cached per spec and parameters)."""
    return fit_eq1(step_responses(spec, params), params.cruise_speed)


def planner_params(spec: VehicleModelSpec, params: VehicleParams) -> VehicleParams:
    """The Eq. (1) parameters the planners predict with under ``spec`` (see
    ``VehicleModelSpec.planner_model``).

    For the Eq. (2) plant with ``planner_model = "identified"`` (and the parameters a
    ``"scheduled"`` planner starts from): the lags and turn rate of
    :func:`identify_eq1` (cached there), and ``max_speed`` (and a ``cruise_speed`` above it)
    lowered to :func:`reachable_speed`, so no planner plans with a speed the thrust cannot make.
    """
    if spec.plant != "eq2" or spec.planner_model == "scenario":
        return params
    return _node_params(spec, params, identify_eq1(spec, params))


#: Speeds (m/s) of the schedule's grid, below the reachable speed: from the slowest speed the
#: planners hold for long (SCD-SAPF's slow-downs and DWA's dynamic window reach 0.25 m/s; the
#: speed histogram is on docs/generated/identification.md) to the fastest family cruise speed;
#: :func:`speed_grid` adds the scenario's cruise speed and 95 % of the reachable speed.
GRID_SPEEDS = (0.25, 0.5, 0.75, 1.0, 1.5, 2.0)


def speed_grid(spec: VehicleModelSpec, params: VehicleParams) -> tuple[float, ...]:
    """The schedule's node speeds (m/s, ascending): :data:`GRID_SPEEDS` below
    ``TOP_SPEED_MARGIN`` x :func:`reachable_speed`, that speed itself, and the scenario's
    cruise speed (capped there), whose node is exactly :func:`identify_eq1`'s fit."""
    top = TOP_SPEED_MARGIN * reachable_speed(spec, params)
    nodes = {u for u in GRID_SPEEDS if u < top} | {top}
    if params.cruise_speed > 0:
        nodes.add(min(params.cruise_speed, top))
    return tuple(sorted(nodes))


def _node_params(spec: VehicleModelSpec, params: VehicleParams, fit: Eq1Fit) -> VehicleParams:
    top = reachable_speed(spec, params)
    return replace(
        params,
        tau_v=fit.tau_v,
        tau_psi=fit.tau_psi,
        max_yaw_rate=fit.max_yaw_rate,
        max_speed=min(params.max_speed, top),
        cruise_speed=min(params.cruise_speed, top),
    )


@dataclass(frozen=True)
class Schedule:
    """Eq. (1) parameters scheduled on the speed through the water (``planner_model =
    "scheduled"``): one :func:`identify_at` fit per node of :func:`speed_grid`.

    :meth:`at` returns the parameters of the node *nearest* the speed (a tie goes to the slower
    node), not an interpolation between nodes: the compiled Eq. (20) cost is keyed by the
    vehicle parameters (:attr:`toolkit.cost.AvoidanceProblem.structure_key`), so a planner
    sees at most ``len(speeds)`` distinct parameter sets, and builds at most that many
    kernels, per scenario vehicle.
    """

    speeds: tuple[float, ...]
    params: tuple[VehicleParams, ...]

    def at(self, speed: float) -> VehicleParams:
        """The parameters of the node nearest ``speed`` (m/s; non-finite: the cruise node)."""
        sp = self.speeds
        if not math.isfinite(speed):
            return self.params[0] if len(sp) == 1 else self.params[self._cruise]
        i = int(np.searchsorted(sp, speed))
        if i == 0:
            return self.params[0]
        if i == len(sp):
            return self.params[-1]
        return self.params[i - 1 if speed - sp[i - 1] <= sp[i] - speed else i]

    @property
    def _cruise(self) -> int:
        c = self.params[0].cruise_speed
        return int(np.argmin([abs(u - c) for u in self.speeds]))


@cache
def planner_schedule(spec: VehicleModelSpec, params: VehicleParams) -> Schedule | None:
    """The speed schedule the planners predict with under ``spec``, or None when they use one
    parameter set all episode (``planner_model`` other than ``"scheduled"``, or the Eq. 1
    plant). Cached per spec and parameters; the cruise node is :func:`planner_params`'s."""
    if spec.plant != "eq2" or spec.planner_model != "scheduled":
        return None
    speeds = speed_grid(spec, params)
    top = TOP_SPEED_MARGIN * reachable_speed(spec, params)
    cruise = min(params.cruise_speed, top)
    fits = [
        identify_eq1(spec, params) if u == cruise else identify_at(spec, params, u) for u in speeds
    ]
    return Schedule(speeds=speeds, params=tuple(_node_params(spec, params, f) for f in fits))


#: Heading commands (deg, to port; the hull is symmetric) of :func:`horizon_error`.
HORIZON_TURNS_DEG = (15.0, 45.0, 90.0)


@dataclass(frozen=True)
class HorizonError:
    """Worst error of an Eq. (1) prediction against the Eq. (2) plant over a planner horizon,
    over the turns of :data:`HORIZON_TURNS_DEG`: heading RMS over the horizon's steps (rad)
    and position error at the horizon's end (m)."""

    heading_rms: float
    position_end: float


def horizon_error(
    spec: VehicleModelSpec,
    params: VehicleParams,
    model: VehicleParams,
    speed: float,
    *,
    dt: float = 0.5,
    n_steps: int = 5,
) -> HorizonError:
    """How far Eq. (1) with ``model`` mispredicts the Eq. (2) plant over ``n_steps`` planner
    steps of ``dt`` (the planners' horizon, SCD-SAPF's N = 5 and dt = 0.5 s by default).

    From the plant's steady straight run at ``speed`` (m/s), each turn of
    :data:`HORIZON_TURNS_DEG` is commanded at constant ``speed`` and held; the plant is
    sampled at the ends of the steps, and Eq. (1) (:func:`toolkit.vehicle.rollout`, the
    planners' prediction) is rolled out from the same state under the same command.
    """
    from toolkit.vehicle import rollout

    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"horizon_error: speed must be finite and > 0 m/s, got {speed!r}")
    run = replace(params, cruise_speed=speed, max_speed=max(params.max_speed, speed))
    per = max(1, round(dt / SAMPLE_DT))
    h_rms, p_end = 0.0, 0.0
    for deg in HORIZON_TURNS_DEG:
        psi_c = math.radians(deg)
        plant = Eq2Plant(run, spec)
        plant.reset(VehicleState(x=0.0, y=0.0, psi=0.0, v=speed))
        xs, ys, ps = [], [], []
        for k in range(n_steps * per):
            plant.advance(psi_c, speed, k * dt / per, dt / per, 1)
            if (k + 1) % per == 0:
                s = plant.body_state
                xs.append(s[0])
                ys.append(s[1])
                ps.append(s[2])
        px, py, pp, _ = rollout(
            NUMPY, 0.0, 0.0, 0.0, speed, psi_c, speed,
            dt=dt, n_steps=n_steps, params=replace(model, max_speed=max(model.max_speed, speed)),
            substeps=4,
        )  # fmt: skip
        h_rms = max(h_rms, float(np.sqrt(np.mean((np.asarray(pp) - np.asarray(ps)) ** 2))))
        p_end = max(p_end, float(math.hypot(float(px[-1]) - xs[-1], float(py[-1]) - ys[-1])))
    return HorizonError(heading_rms=h_rms, position_end=p_end)

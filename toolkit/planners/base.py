"""The planner protocol: observations at time ``t`` in, commanded heading and speed out.

The simulator (:mod:`toolkit.simulation`) accepts any object satisfying :class:`Planner`; it
never imports :mod:`solvers`. Planners that optimise (SCD-SAPF) are handed a
:class:`toolkit.optim.Minimizer` when they are built, by the studies layer.

**Frame.** A planner commands in the frame of the state it is shown. ``Observation.auv`` is
the vehicle's state *through the water* (heading ``psi`` and surge speed ``v``) when the AUV
knows of no current, and its *course and speed over ground* when it knows one
(``Observation.current`` not None: the estimate ``c``, m/s; then ``auv.psi, auv.v`` are the
direction and length of ``R(psi) [u, v] + c``). The simulator reads ``Command.psi_c, v_c`` in
that same frame: over ground with a known current, which it makes good by steering a crab
angle through the water (:func:`toolkit.plant.crab_command`). So a planner that predicts with
Eq. (1) predicts the path over ground, and its heading window (``max_yaw_rate * dt`` around
``auv.psi``) is a window of courses. A planner that models the current itself predicts with
``Observation.body`` (the plant's water-relative state) and ``Observation.current``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from toolkit.vehicle import VehicleParams, VehicleState


@runtime_checkable
class TrackView(Protocol):
    """Read-only view of a set of tracked objects (a ``toolkit.tracking.TrackerBank``).

    ``estimate()`` returns an object with ``position``, ``velocity``, ``acceleration`` (each
    ``(M, 2)``, SI) and ``position_cov`` ``(M, 2, 2)`` m^2. ``predict(n)`` returns an object
    with ``position`` ``(M, n + 1, 2)`` and ``position_cov`` ``(M, n + 1, 2, 2)``; index 0 is
    the current estimate (Eq. 16).
    """

    def estimate(self) -> Any: ...

    def predict(self, n: int) -> Any: ...


@dataclass(frozen=True, kw_only=True)
class Observation:
    """What a planner sees at one decision time.

    Attributes
    ----------
    t : float
        Time, s.
    dt : float
        Planner step, s.
    auv : VehicleState
        The AUV's own state (known exactly).
    vehicle : VehicleParams
        The AUV's parameters (lags, limits, field of view).
    target : TrackView
        The tracked target (M = 1).
    obstacles : TrackView
        The tracked obstacles (M >= 0).
    obstacle_radii : ndarray, shape (M,)
        Safety radii of the obstacles, m (known: part of the scenario).
    current : ndarray, shape (2,), or None
        The AUV's estimate of the uniform current, m/s (earth frame), when it knows one; then
        ``auv`` is over ground (module docstring). None: no current known.
    body : tuple of 6 floats, or None
        The Eq. (2) plant's state ``(x, y, psi, u, v, r)`` (m, rad, m/s through the water,
        rad/s) when the vehicle is the Eq. (2) plant; None for the Eq. (1) plant.
    plant : toolkit.plant.VehicleModelSpec or None
        The Eq. (2) plant's specification (hull coefficients by name, actuator limits) for a
        planner that predicts with the vehicle's dynamics; None for the Eq. (1) plant.
    """

    t: float
    dt: float
    auv: VehicleState
    vehicle: VehicleParams
    target: TrackView
    obstacles: TrackView
    obstacle_radii: np.ndarray
    current: np.ndarray | None = None
    body: tuple[float, float, float, float, float, float] | None = None
    plant: Any = None


@dataclass(frozen=True, kw_only=True)
class Command:
    """A planner's output: commanded heading (rad, from +x, CCW) and speed (m/s).

    ``actuators``, if given, is ``(thrust N, rudder rad)`` held over the next step: the Eq. (2)
    plant applies them directly instead of its heading and speed controller (a planner whose
    decisions are the actuators, :mod:`toolkit.planners.nmpc_eq2`); ``psi_c, v_c`` are then
    what the planner expects the vehicle to do, used by the Eq. (1) plant.

    ``info`` holds per-step diagnostics (scalars, or short 1-D arrays such as per-obstacle
    risk flags or gains); the runner records them in the trajectory file as ``info.<key>``
    columns (arrays as ``info.<key>.<i>``).
    """

    psi_c: float
    v_c: float
    info: Mapping[str, Any] = field(default_factory=dict)
    actuators: tuple[float, float] | None = None


@runtime_checkable
class Planner(Protocol):
    """A planner. ``reset`` is called once per episode, then ``plan`` once per step."""

    name: str

    def reset(self, *, rng: np.random.Generator) -> None: ...

    def plan(self, obs: Observation) -> Command: ...

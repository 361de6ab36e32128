"""The planner protocol: observations at time ``t`` in, commanded heading and speed out.

The simulator (:mod:`toolkit.simulation`) accepts any object satisfying :class:`Planner`; it
never imports :mod:`solvers`. Planners that optimise (SCD-SAPF) are handed a
:class:`toolkit.optim.Minimizer` when they are built, by the studies layer.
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
    """

    t: float
    dt: float
    auv: VehicleState
    vehicle: VehicleParams
    target: TrackView
    obstacles: TrackView
    obstacle_radii: np.ndarray


@dataclass(frozen=True, kw_only=True)
class Command:
    """A planner's output: commanded heading (rad, from +x, CCW) and speed (m/s).

    ``info`` holds per-step diagnostics (scalars, or short 1-D arrays such as per-obstacle
    risk flags or gains); the runner records them in the trajectory file as ``info.<key>``
    columns (arrays as ``info.<key>.<i>``).
    """

    psi_c: float
    v_c: float
    info: Mapping[str, Any] = field(default_factory=dict)


@runtime_checkable
class Planner(Protocol):
    """A planner. ``reset`` is called once per episode, then ``plan`` once per step."""

    name: str

    def reset(self, *, rng: np.random.Generator) -> None: ...

    def plan(self, obs: Observation) -> Command: ...

"""Fake constant-velocity tracks and observations for the sampling planners' tests."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from toolkit.planners.base import Observation
from toolkit.vehicle import VehicleParams, VehicleState

DT = 0.5
PARAMS = VehicleParams(cruise_speed=1.0, max_speed=2.0, max_yaw_rate=math.radians(120.0))


@dataclass
class Arrays:
    position: np.ndarray
    position_cov: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


class FakeTrack:
    """Objects moving at constant velocity, with a constant position variance (m^2)."""

    def __init__(self, positions, velocities=None, var: float = 0.0) -> None:
        self.p = np.asarray(positions, dtype=float).reshape(-1, 2)
        self.v = (
            np.zeros_like(self.p)
            if velocities is None
            else np.asarray(velocities, dtype=float).reshape(-1, 2)
        )
        self.var = var

    def estimate(self) -> Arrays:
        m = self.p.shape[0]
        return Arrays(
            self.p.copy(), np.tile(self.var * np.eye(2), (m, 1, 1)), self.v.copy(), np.zeros((m, 2))
        )

    def predict(self, n: int) -> Arrays:
        t = np.arange(n + 1) * DT
        pos = self.p[:, None] + self.v[:, None] * t[None, :, None]
        m = self.p.shape[0]
        cov = np.tile(self.var * np.eye(2), (m, n + 1, 1, 1))
        return Arrays(pos, cov, np.repeat(self.v[:, None], n + 1, axis=1), np.zeros_like(pos))


def observation(
    *,
    target=(0.0, 30.0),
    obstacles=(),
    velocities=None,
    radii=None,
    var: float = 0.0,
    auv: VehicleState | None = None,
    params: VehicleParams = PARAMS,
) -> Observation:
    """The AUV at the origin heading +y at 1 m/s (unless ``auv``), a still target, obstacles."""
    obs_xy = np.asarray(obstacles, dtype=float).reshape(-1, 2)
    return Observation(
        t=0.0,
        dt=DT,
        auv=auv or VehicleState(x=0.0, y=0.0, psi=math.pi / 2, v=1.0),
        vehicle=params,
        target=FakeTrack([target]),
        obstacles=FakeTrack(obs_xy, velocities, var),
        obstacle_radii=np.ones(obs_xy.shape[0]) if radii is None else np.asarray(radii, float),
    )

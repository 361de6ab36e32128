"""The scenario file schema (TOML), validated into frozen specs.

This schema is a contract (see ``docs/scenarios.md``): field names, units and meanings hold;
optional fields may be added. Units are SI; angles are degrees *in files only* and are
converted once, by the properties of :class:`AuvSpec`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from toolkit.errors import ConfigError, from_pydantic
from toolkit.limits import MAX_NOISE_STD, MAX_STEPS
from toolkit.motion import MovingPoint, Obstacle, Vec2, infer_kind
from toolkit.plant import CurrentSpec, VehicleModelSpec
from toolkit.vehicle import VehicleParams, VehicleState


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class AuvSpec(_Spec):
    """The AUV: initial state and Eq. (1) parameters. Every field but ``position`` has a default."""

    position: Vec2
    heading_deg: float = 90.0
    speed: float = Field(default=1.0, ge=0.0)
    cruise_speed: float = Field(default=1.0, ge=0.0)
    max_speed: float = Field(default=2.0, gt=0.0)
    tau_v: float = Field(default=1.0, gt=0.0)
    tau_psi: float = Field(default=1.0, gt=0.0)
    max_yaw_rate_deg_s: float = Field(default=30.0, gt=0.0)
    fov_deg: float = Field(default=120.0, gt=0.0, le=360.0)

    @model_validator(mode="after")
    def _speeds(self) -> AuvSpec:
        if self.cruise_speed > self.max_speed:
            raise ValueError(
                f"@cruise_speed={self.cruise_speed!r} exceeds max_speed {self.max_speed}"
            )
        return self

    @property
    def params(self) -> VehicleParams:
        return VehicleParams(
            cruise_speed=self.cruise_speed,
            max_speed=self.max_speed,
            tau_v=self.tau_v,
            tau_psi=self.tau_psi,
            max_yaw_rate=float(np.deg2rad(self.max_yaw_rate_deg_s)),
            fov=float(np.deg2rad(self.fov_deg)),
        )

    @property
    def initial_state(self) -> VehicleState:
        return VehicleState(
            x=self.position[0],
            y=self.position[1],
            psi=float(np.deg2rad(self.heading_deg)),
            v=self.speed,
        )


class SensorSpec(_Spec):
    """Position sensor: independent Gaussian noise on each measured coordinate.

    ``noise_std`` applies to obstacles and, unless ``target_noise_std`` is given, to the
    target too.
    """

    noise_std: float = Field(default=0.0, ge=0.0, le=MAX_NOISE_STD)
    target_noise_std: float | None = Field(default=None, ge=0.0, le=MAX_NOISE_STD)

    @property
    def target_std(self) -> float:
        return self.noise_std if self.target_noise_std is None else self.target_noise_std


class ScenarioSpec(_Spec):
    """A complete scenario: timing, AUV, target, obstacles, sensor, termination rules.

    ``vehicle`` chooses the simulated plant (Eq. 1, the default, or the Eq. 2 dynamics) and
    ``current`` an ocean current (none by default); see :mod:`toolkit.plant`.
    """

    id: str = Field(min_length=1)
    description: str = ""
    dt: float = Field(gt=0.0)
    t_max: float = Field(gt=0.0)
    capture_radius: float = Field(default=1.0, gt=0.0)
    auv: AuvSpec
    target: MovingPoint
    obstacles: tuple[Obstacle, ...] = ()
    sensor: SensorSpec = SensorSpec()
    obstacle_path_noise: float = Field(
        default=0.0,
        ge=0.0,
        description="variance rate q (m^2/s) of a random walk added to every obstacle's true "
        "path, per axis: each step adds N(0, q dt); 0 = the file's motion exactly",
    )
    vehicle: VehicleModelSpec = VehicleModelSpec()
    current: CurrentSpec = CurrentSpec()
    stop_on_collision: bool = False
    deadlock_window_s: float = Field(default=20.0, gt=0.0)
    deadlock_min_progress_m: float = Field(default=0.5, ge=0.0)

    @field_validator("target", mode="before")
    @classmethod
    def _target_kind(cls, v: Any) -> Any:
        return infer_kind(v)

    @model_validator(mode="after")
    def _times(self) -> ScenarioSpec:
        if self.t_max < self.dt:
            raise ValueError(f"@t_max={self.t_max!r} must be >= dt ({self.dt})")
        if self.t_max / self.dt > MAX_STEPS:
            raise ValueError(
                f"@t_max={self.t_max!r} gives {self.t_max / self.dt:.3g} steps of dt {self.dt!r}; "
                f"the limit is {MAX_STEPS} steps (t_max / dt)"
            )
        return self

    def start_gap(self) -> float:
        """Distance (m) between the AUV and the target at ``t = 0``."""
        p0, _, _ = self.target.state(0.0)
        return float(np.hypot(p0[0] - self.auv.position[0], p0[1] - self.auv.position[1]))

    def episode_error(self) -> str | None:
        """Why this scenario cannot be an episode (None if it can).

        The rule for ``run``, ``compare`` and ``tune``: the target starts outside the capture
        radius, or the episode would be "captured" before its first step. Tracking-only
        scenarios (``motion-*``, used by ``auvoa track``) may put the AUV anywhere.
        """
        gap = self.start_gap()
        if gap <= self.capture_radius:
            return (
                f"the target starts {gap:.3g} m from the AUV, inside the capture radius "
                f"{self.capture_radius:g} m (an episode needs it outside)"
            )
        return None

    @property
    def n_steps(self) -> int:
        return int(np.floor(self.t_max / self.dt + 1e-9))


def _check_finite(raw: Any, source: str, path: str = "") -> None:
    # TOML accepts nan and inf; the schema rejects them too, but naming them here is clearer.
    if isinstance(raw, float) and not math.isfinite(raw):
        raise ConfigError(source, path or "<root>", raw, "must be a finite number")
    if isinstance(raw, dict):
        for k, v in raw.items():
            _check_finite(v, source, f"{path}.{k}" if path else str(k))
    elif isinstance(raw, list):
        for i, v in enumerate(raw):
            _check_finite(v, source, f"{path}.{i}")


def validate(raw: Mapping[str, Any], *, source: str) -> ScenarioSpec:
    """Validate a raw dict into a :class:`ScenarioSpec`; errors become :class:`ConfigError`."""
    _check_finite(dict(raw), source)
    try:
        return ScenarioSpec.model_validate(dict(raw))
    except ValidationError as exc:
        raise from_pydantic(exc, source) from None

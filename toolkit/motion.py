"""Moving points (targets and obstacles): constant-acceleration, piecewise and circular.

Each model is a frozen pydantic model (so it validates straight from a scenario file) with a
vectorised :meth:`state` giving true position, velocity and acceleration at times ``t``.
Positions in m, velocities in m/s, accelerations in m/s^2; in files, angles in degrees.

The piecewise form covers the paper's Tables 6-7. Their rows are not continuous (Table 6 at
200 s: the first row integrates to y = 200000 m, vy = 2000 m/s, the second row states 20000 m,
200 m/s; Table 7 at 220 s and 240 s), so :class:`Piecewise` offers both readings as
``continuity``: ``"restart"`` (default; each segment starts from its own stated position and
velocity, so the point may jump at a segment start) or ``"continuous"`` (only the first
segment's position and velocity are used; every later segment integrates its acceleration
from the previous segment's end state). The circular form covers Table 8.
"""

from __future__ import annotations

import itertools
from functools import lru_cache
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

Vec2 = tuple[float, float]


class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


@lru_cache(maxsize=4096)
def _vectors(p0: Vec2, v0: Vec2, a: Vec2) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Read-only float arrays ``p0, v0, a, 0.5 a`` (an episode asks for the same ones at every
    step; the arrays, not the model, are cached: a frozen model's fields never change).
    ``0.5 * a * t**2`` is ``(0.5 * a) * t**2``, so the cached half is the same product."""
    p, v, acc = (np.array(x, dtype=float) for x in (p0, v0, a))
    half = 0.5 * acc
    for arr in (p, v, acc, half):
        arr.setflags(write=False)
    return p, v, acc, half


class ConstantAcceleration(_Frozen):
    """``p(t) = p0 + v0 t + a t^2 / 2`` from ``t = 0``."""

    kind: Literal["constant-acceleration"] = "constant-acceleration"
    position: Vec2
    velocity: Vec2 = (0.0, 0.0)
    acceleration: Vec2 = (0.0, 0.0)

    def state(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """True state at times ``t`` (s): arrays of shape ``t.shape + (2,)``."""
        t = np.asarray(t, dtype=float)[..., None]
        p0, v0, a, half_a = _vectors(self.position, self.velocity, self.acceleration)
        acc = np.empty((*t.shape[:-1], 2))
        acc[...] = a
        return p0 + v0 * t + half_a * t**2, v0 + a * t, acc

    def position_at(self, t: Any) -> np.ndarray:
        """True position at times ``t`` (s), shape ``t.shape + (2,)``: ``state(t)[0]``."""
        t = np.asarray(t, dtype=float)[..., None]
        p0, v0, _, half_a = _vectors(self.position, self.velocity, self.acceleration)
        return p0 + v0 * t + half_a * t**2


class Segment(_Frozen):
    """One piece of a piecewise motion: constant acceleration from ``t_start``."""

    t_start: float = Field(ge=0.0)
    position: Vec2
    velocity: Vec2 = (0.0, 0.0)
    acceleration: Vec2 = (0.0, 0.0)


class Piecewise(_Frozen):
    """Piecewise constant-acceleration motion; segment ``i`` holds on ``[t_i, t_{i+1})``.

    Attributes
    ----------
    segments : tuple of Segment
        Start times strictly increasing from 0.
    continuity : ``"restart"`` or ``"continuous"``
        ``"restart"`` (default): segment ``i`` starts from its own ``position`` and
        ``velocity``. ``"continuous"``: only segment 0's position and velocity are used;
        segment ``i > 0`` starts from segment ``i - 1``'s state at ``t_i``, so position and
        velocity are continuous and only the acceleration steps.
    """

    kind: Literal["piecewise"] = "piecewise"
    segments: tuple[Segment, ...] = Field(min_length=1)
    continuity: Literal["restart", "continuous"] = "restart"

    @field_validator("segments")
    @classmethod
    def _ordered(cls, segs: tuple[Segment, ...]) -> tuple[Segment, ...]:
        if segs[0].t_start != 0.0:
            raise ValueError(f"the first segment must start at t_start = 0, got {segs[0].t_start}")
        for a, b in itertools.pairwise(segs):
            if not b.t_start > a.t_start:
                raise ValueError(
                    f"segment start times must increase, got {a.t_start} then {b.t_start}"
                )
        return segs

    def start_states(self) -> tuple[np.ndarray, np.ndarray]:
        """Position and velocity at each segment's start, shapes ``(n_segments, 2)`` (m, m/s).

        The stated ones for ``"restart"``; for ``"continuous"``, segment 0's stated state
        carried forward through every segment's acceleration.
        """
        P = np.array([s.position for s in self.segments], dtype=float)
        V = np.array([s.velocity for s in self.segments], dtype=float)
        if self.continuity == "continuous":
            A = np.array([s.acceleration for s in self.segments], dtype=float)
            tau = np.diff([s.t_start for s in self.segments])[:, None]
            for i in range(1, len(self.segments)):  # a recurrence over a handful of segments
                P[i] = P[i - 1] + V[i - 1] * tau[i - 1] + 0.5 * A[i - 1] * tau[i - 1] ** 2
                V[i] = V[i - 1] + A[i - 1] * tau[i - 1]
        return P, V

    def state(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """True state at times ``t`` (s): arrays of shape ``t.shape + (2,)``."""
        t = np.asarray(t, dtype=float)
        starts = np.array([s.t_start for s in self.segments])
        idx = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(starts) - 1)
        P0, V0 = self.start_states()
        P, V = P0[idx], V0[idx]
        A = np.array([s.acceleration for s in self.segments])[idx]
        tau = (t - starts[idx])[..., None]
        return P + V * tau + 0.5 * A * tau**2, V + A * tau, A

    def position_at(self, t: Any) -> np.ndarray:
        """True position at times ``t`` (s), shape ``t.shape + (2,)``: ``state(t)[0]``."""
        return self.state(t)[0]


class Circular(_Frozen):
    """Uniform circular motion ``p = c + r [cos th, sin th]``, ``th = th0 + omega t``.

    Table 8 of the paper (``x = 50 sin(t/10)``, ``y = 50 cos(t/10)``) is ``centre = (0, 0)``,
    ``radius = 50``, ``phase_deg = 90``, ``angular_rate_deg_s = -5.7296`` (-0.1 rad/s).
    """

    kind: Literal["circular"] = "circular"
    centre: Vec2 = (0.0, 0.0)
    radius: float = Field(gt=0.0)
    phase_deg: float = 0.0
    angular_rate_deg_s: float

    def state(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        w = np.deg2rad(self.angular_rate_deg_s)
        th = np.deg2rad(self.phase_deg) + w * t
        c, s = np.cos(th)[..., None], np.sin(th)[..., None]
        u = np.concatenate([c, s], axis=-1)
        n = np.concatenate([-s, c], axis=-1)
        p = np.asarray(self.centre, dtype=float) + self.radius * u
        return p, self.radius * w * n, -self.radius * w**2 * u

    def position_at(self, t: Any) -> np.ndarray:
        """True position at times ``t`` (s), shape ``t.shape + (2,)``: ``state(t)[0]``."""
        return self.state(t)[0]


MovingPoint = Annotated[ConstantAcceleration | Piecewise | Circular, Field(discriminator="kind")]


def infer_kind(data: Any) -> Any:
    """Fill in ``kind`` from the fields present, so that files need not state it."""
    if isinstance(data, dict) and "kind" not in data:
        data = dict(data)
        if "segments" in data:
            data["kind"] = "piecewise"
        elif "radius" in data and "angular_rate_deg_s" in data:
            data["kind"] = "circular"
        else:
            data["kind"] = "constant-acceleration"
    return data


class Obstacle(_Frozen):
    """A moving obstacle: a moving point with a safety radius (m, > 0)."""

    motion: MovingPoint
    radius: float = Field(default=1.0, gt=0.0)

    @model_validator(mode="before")
    @classmethod
    def _flatten(cls, data: Any) -> Any:
        # Files write the motion fields beside `radius`; gather them into `motion`.
        if isinstance(data, dict) and "motion" not in data:
            data = dict(data)
            radius = data.pop("radius", 1.0)
            return {"motion": infer_kind(data), "radius": radius}
        return data

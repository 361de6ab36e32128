"""A field of static discs between the AUV and a fixed target: the ``static-field`` family.

Three discs form a cup across the straight path (one on the path, two flanking it further on),
the local-minimum trap of potential fields and of short-horizon samplers: the AUV has to leave
the straight line well before the first disc and pass the cup on one side. Sizes are those of
the scenario families (AUV cruise 1 m/s, lags 1 s, yaw-rate limit 120 deg/s).

``family:static-field/seed=S/index=I`` draws, from
:func:`toolkit.scenarios.families.family_rng`: the target 35-60 m ahead (bearing within 10 deg
of the AUV's heading), the first disc on the path (lateral offset within 0.3 radius) at 40-55 %
of the way, the flanking discs 2-4 m further along and ``(r_0 + r_k)`` times 1.0-1.4 to each
side, every radius 1.5-2.5 m. The fixed scenario ``static-three-discs`` (a TOML file of the
built-in scenarios) is one such field: target at ``(0, 40)``, discs of radius 2 m at ``(0, 18)``,
``(-4.5, 21)`` and ``(4.5, 21)``.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["field_raw"]

_AUV = {
    "position": [0.0, 0.0],
    "heading_deg": 90.0,
    "speed": 1.0,
    "cruise_speed": 1.0,
    "max_speed": 2.0,
    "tau_v": 1.0,
    "tau_psi": 1.0,
    "max_yaw_rate_deg_s": 120.0,
    "fov_deg": 120.0,
}


def _r(x: float) -> float:
    return round(float(x), 3)


def _disc(x: float, y: float, radius: float) -> dict[str, Any]:
    return {
        "position": [_r(x), _r(y)],
        "velocity": [0.0, 0.0],
        "acceleration": [0.0, 0.0],
        "radius": _r(radius),
    }


def field_raw(seed: int, index: int) -> dict[str, Any]:
    """The raw scenario dict (no ``id``) of case ``index`` of ``static-field`` under ``seed``."""
    from toolkit.scenarios.families import family_rng

    rng = family_rng("static-field", seed, index)
    dist = rng.uniform(35.0, 60.0)
    bearing = math.radians(90.0 + rng.uniform(-10.0, 10.0))
    ux, uy = math.cos(bearing), math.sin(bearing)  # along the path
    nx, ny = -uy, ux  # to its left
    r0 = rng.uniform(1.5, 2.5)
    s0 = rng.uniform(0.4, 0.55) * dist
    lat0 = rng.uniform(-0.3, 0.3) * r0
    discs = [_disc(s0 * ux + lat0 * nx, s0 * uy + lat0 * ny, r0)]
    for side in (-1.0, 1.0):
        rk = rng.uniform(1.5, 2.5)
        sk = s0 + rng.uniform(2.0, 4.0)
        lk = side * (r0 + rk) * rng.uniform(1.0, 1.4)
        discs.append(_disc(sk * ux + lk * nx, sk * uy + lk * ny, rk))
    return {
        "description": "Family static-field: three static discs in a cup across the path.",
        "dt": 0.5,
        "t_max": float(math.ceil((2.5 * dist + 30.0) / 0.5) * 0.5),
        "capture_radius": 1.0,
        "auv": dict(_AUV),
        "target": {
            "position": [_r(dist * ux), _r(dist * uy)],
            "velocity": [0.0, 0.0],
            "acceleration": [0.0, 0.0],
        },
        "obstacles": discs,
        "sensor": {"noise_std": 0.0},
    }

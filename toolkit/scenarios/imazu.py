"""The 22 Imazu encounter situations (Imazu 1987), scaled to AUV speeds and sizes.

Imazu's problems are the standard test set of ship collision avoidance: one to three target
ships meet the own ship, in situations chosen so that the COLREG rules alone do not settle them.
The headings here are those of Sawada et al. (2021, J. Mar. Sci. Technol.), in which every
target ship reaches the own ship's nominal closest point of approach (CPA) at the same time
``t_cpa`` (an exact collision course if nobody manoeuvres); ``(rel)`` is the target ship's
heading relative to the own ship's, in the nautical sense (clockwise, degrees), ``slow`` the
overtaken ship of an overtaking situation:

==== ===================================  ==== ===================================
no.  target ships (rel, deg)              no.  target ships (rel, deg)
==== ===================================  ==== ===================================
1    180                                  12   180, -45, -10
2    -90                                  13   180, 10, 45
3    0 slow                               14   -10, -45, -90
4    45                                   15   0 slow, -45, -90
5    180, -90                             16   45, 90, -90
6    -10, -45                             17   0 slow, 10, -45
7    0 slow, -45                          18   -135, -15, -30
8    180, -90                             19   15, -15, -135
9    -30, -90                             20   0 slow, -15, -90
10   -90, 15                              21   -15, 15, -90
11   90, -30                              22   0 slow, -45, -90
==== ===================================  ==== ===================================

(In that geometry situations 5 and 8 coincide; Imazu's originals differ only in the timing.)

Scaling to the AUV (seed 0, the standard suite)
-----------------------------------------------
Ship scale: 3-4 minutes to the CPA at 8-15 kn, ship lengths of 100-300 m. AUV scale here: the
AUV of the scenario families (cruise 1 m/s, lags 1 s, yaw-rate limit 120 deg/s) starts at the
origin heading +y; every target ship crosses the CPA ``(0, 25)`` m at ``t_cpa = 25`` s (the
conflict times of the families are 8-60 s); target ships move at the AUV's speed, 1 m/s (as in
Imazu's problems: equal speeds), the overtaken ones at 0.35 m/s (Sawada et al.'s slow ship runs
at about a third of the speed); every safety radius is 1.5 m (the families draw 1-2 m). The
goal is a fixed target 30 m beyond the CPA, ``(0, 55)`` m; ``t_max = 140`` s (2.5 times the
obstacle-free 55 s).

Seeds above 0 perturb a situation, for tuning and held-out checks away from the standard
suite: the AUV's speed (0.7-1.5 m/s), each target ship's speed ratio (0.8-1.2; slow 0.25-0.45),
heading (+-5 deg), miss distance at the CPA (+-0.5 radius) and radius (1-2 m), and the time to
the CPA (20-35 s); drawn from :func:`toolkit.scenarios.families.family_rng`.

The situations are the family ``imazu``: ``family:imazu/seed=S/index=I`` is situation
``I + 1`` (``I = 0 .. 21``), so ``family:imazu/count=22`` is the standard suite.
"""

from __future__ import annotations

import math
from typing import Any

from toolkit.errors import ConfigError

__all__ = ["IMAZU", "N_SITUATIONS", "situation_raw"]

#: Relative headings (nautical, degrees clockwise from the own ship's) of the target ships of
#: situations 1-22; ``True`` marks the slow (overtaken) ship.
IMAZU: tuple[tuple[tuple[float, bool], ...], ...] = (
    ((180.0, False),),
    ((-90.0, False),),
    ((0.0, True),),
    ((45.0, False),),
    ((180.0, False), (-90.0, False)),
    ((-10.0, False), (-45.0, False)),
    ((0.0, True), (-45.0, False)),
    ((180.0, False), (-90.0, False)),
    ((-30.0, False), (-90.0, False)),
    ((-90.0, False), (15.0, False)),
    ((90.0, False), (-30.0, False)),
    ((180.0, False), (-45.0, False), (-10.0, False)),
    ((180.0, False), (10.0, False), (45.0, False)),
    ((-10.0, False), (-45.0, False), (-90.0, False)),
    ((0.0, True), (-45.0, False), (-90.0, False)),
    ((45.0, False), (90.0, False), (-90.0, False)),
    ((0.0, True), (10.0, False), (-45.0, False)),
    ((-135.0, False), (-15.0, False), (-30.0, False)),
    ((15.0, False), (-15.0, False), (-135.0, False)),
    ((0.0, True), (-15.0, False), (-90.0, False)),
    ((-15.0, False), (15.0, False), (-90.0, False)),
    ((0.0, True), (-45.0, False), (-90.0, False)),
)
N_SITUATIONS = len(IMAZU)

#: Standard-suite scaling (seed 0); see the module docstring.
T_CPA_S = 25.0
AUV_SPEED = 1.0
SPEED_RATIO = 1.0
SLOW_RATIO = 0.35
RADIUS_M = 1.5
GOAL_BEYOND_CPA_M = 30.0
T_MAX_FACTOR = 2.5

_AUV = {
    "position": [0.0, 0.0],
    "heading_deg": 90.0,
    "tau_v": 1.0,
    "tau_psi": 1.0,
    "max_yaw_rate_deg_s": 120.0,
    "fov_deg": 120.0,
}


def _r(x: float) -> float:
    return round(float(x), 3)


def situation_raw(seed: int, index: int) -> dict[str, Any]:
    """The raw scenario dict (no ``id``) of situation ``index + 1`` under ``seed``.

    Seed 0 is the standard scaling; other seeds perturb it (module docstring).

    Raises
    ------
    ConfigError
        ``index`` outside ``0 .. 21``.
    """
    if not 0 <= index < N_SITUATIONS:
        raise ConfigError(
            "scenario",
            "index",
            index,
            f"the imazu family has {N_SITUATIONS} situations (index 0-{N_SITUATIONS - 1})",
        )
    ships = IMAZU[index]
    if seed == 0:
        u, t_cpa = AUV_SPEED, T_CPA_S
        draws = [(SLOW_RATIO if slow else SPEED_RATIO, 0.0, 0.0, RADIUS_M) for _, slow in ships]
    else:
        from toolkit.scenarios.families import family_rng

        rng = family_rng("imazu", seed, index)
        u = rng.uniform(0.7, 1.5)
        t_cpa = rng.uniform(20.0, 35.0)
        draws = []
        for _, slow in ships:
            ratio = rng.uniform(0.25, 0.45) if slow else rng.uniform(0.8, 1.2)
            dh = rng.uniform(-5.0, 5.0)
            radius = rng.uniform(1.0, 2.0)
            miss = rng.uniform(-0.5, 0.5) * radius
            draws.append((ratio, dh, miss, radius))
    cpa = (0.0, u * t_cpa)
    obstacles = []
    for (rel, _), (ratio, dh, miss, radius) in zip(ships, draws, strict=True):
        # Nautical relative heading (clockwise from the AUV's +y) -> mathematical (CCW from +x).
        heading = math.radians(90.0 - (rel + dh))
        speed = ratio * u
        vx, vy = speed * math.cos(heading), speed * math.sin(heading)
        nx, ny = -math.sin(heading), math.cos(heading)  # miss offset, normal to the track
        px = cpa[0] + miss * nx - vx * t_cpa
        py = cpa[1] + miss * ny - vy * t_cpa
        obstacles.append(
            {
                "position": [_r(px), _r(py)],
                "velocity": [_r(vx), _r(vy)],
                "acceleration": [0.0, 0.0],
                "radius": _r(radius),
            }
        )
    goal = cpa[1] + GOAL_BEYOND_CPA_M
    t_nominal = goal / u
    auv = dict(_AUV)
    auv.update(speed=_r(u), cruise_speed=_r(u), max_speed=_r(max(2.0, 1.3 * u)))
    kind = ", ".join(f"{rel:g}{' slow' if slow else ''}" for rel, slow in ships)
    return {
        "description": (
            f"Imazu situation {index + 1} (target ships at relative headings {kind} deg), "
            f"scaled to AUV speeds{'' if seed == 0 else f', perturbed by seed {seed}'}."
        ),
        "dt": 0.5,
        "t_max": float(math.ceil(T_MAX_FACTOR * t_nominal / 0.5) * 0.5),
        "capture_radius": 1.0,
        "auv": auv,
        "target": {"position": [0.0, _r(goal)], "velocity": [0.0, 0.0], "acceleration": [0.0, 0.0]},
        "obstacles": obstacles,
        "sensor": {"noise_std": 0.0},
    }

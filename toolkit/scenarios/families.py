"""Randomised scenario families: seeded generators of encounters at AUV scale.

A *family* is a generator function ``f(rng) -> raw scenario dict`` for one kind of encounter:

=====================  ===============================================================
``head-on``            one obstacle on a reciprocal course (heading difference 180 +- 10 deg)
``crossing-port``      one obstacle crossing from the AUV's port (left) side
``crossing-starboard`` one obstacle crossing from the AUV's starboard (right) side
``overtaking``         the AUV overtakes a slower obstacle ahead on its path
``overtaken``          a faster obstacle comes up from behind along the AUV's path
``multi``              2-5 obstacles, each a head-on or crossing encounter, at staggered times
``maneuvering``        one obstacle that turns (piecewise), accelerates, or moves on a circle
``noisy``              a head-on or crossing encounter seen through a noisy position sensor
``accelerating-        paper scenario 4's kind: an obstacle from (nearly) rest on either side
crossing``             accelerating across the AUV's path, 2.5-4 m/s at the conflict point
=====================  ===============================================================

Scale (AUV): AUV cruise speed 0.5-2 m/s, obstacle speeds 0.5-2 m/s (``accelerating-crossing``:
0-0.3 m/s at the start, 2.5-4 m/s at the conflict), target 20-100 m ahead,
planner step ``dt = 0.5`` s, obstacle safety radii 1-2 m. The AUV starts at the origin
heading +y (90 deg), like the paper's scenarios, with the paper scenarios' vehicle (lags 1 s,
yaw-rate limit 120 deg/s, field of view 120 deg).

Each encounter is placed on the AUV's *nominal path*: the obstacle-free pure-pursuit path
towards the moving target (simulated kinematically, without lags). A conflict time ``t_c`` is
drawn, the conflict point ``C`` is the nominal AUV position at ``t_c``, and the obstacle's
motion is chosen so that it reaches ``C`` (within a small miss offset) at ``t_c``: without
avoidance the AUV would (nearly) collide.

Naming and seeding
------------------
One concrete case is named ``family:NAME/seed=S/index=I`` (``S``, ``I`` non-negative
integers). It is drawn from the generator
``numpy.random.default_rng(numpy.random.SeedSequence([S, crc32(NAME), I]))``: the family name
enters the entropy so that two families with the same seed and index are independent draws.
``family:NAME`` alone means ``seed=0/index=0``. These ids work everywhere a scenario id does
(:func:`toolkit.scenarios.make`, ``auvoa run``, study configs); the registry resolves them
through :func:`load_family_raw`.

Solvability
-----------
Every case returned is checked by :func:`check_solvable`: the target is slower than the AUV's
cruise speed (by a margin), the obstacle-free pursuit captures it well within ``t_max``, no
obstacle starts within its safety radius plus :data:`START_MARGIN_M` of the AUV, and none is
within its radius plus :data:`TARGET_MARGIN_M` of the target at the start or at the nominal
capture time. A draw that fails is redrawn from the same generator (deterministic), at most
:data:`MAX_DRAWS` times.
"""

from __future__ import annotations

import copy
import functools
import math
import re
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.errors import ConfigError

FAMILY_PREFIX = "family:"

#: Planner / measurement step of every family case, s.
DT = 0.5
#: A draw is rejected if an obstacle starts closer than its radius plus this to the AUV, m.
START_MARGIN_M = 5.0
#: ... or closer than its radius plus this to the target (at t = 0 and at nominal capture), m.
TARGET_MARGIN_M = 3.0
#: Target speed must stay below this fraction of the AUV's cruise speed.
TARGET_SPEED_FRACTION_MAX = 0.9
#: ``t_max = T_MAX_FACTOR * t_capture + T_MAX_SLACK_S`` (nominal obstacle-free capture time).
T_MAX_FACTOR = 2.0
T_MAX_SLACK_S = 30.0
#: Redraws allowed before a family gives up (never reached by the shipped families).
MAX_DRAWS = 200

_AUV_FIXED = {
    "position": [0.0, 0.0],
    "heading_deg": 90.0,
    "tau_v": 1.0,
    "tau_psi": 1.0,
    "max_yaw_rate_deg_s": 120.0,
    "fov_deg": 120.0,
}
_CAPTURE_RADIUS = 1.0


def _r(x: float) -> float:
    """Round to mm (files stay readable; the solvability check sees the rounded values)."""
    return round(float(x), 3)


def _unit(angle: float) -> np.ndarray:
    return np.array([math.cos(angle), math.sin(angle)])


def _vec(v: np.ndarray) -> list[float]:
    return [_r(v[0]), _r(v[1])]


# --------------------------------------------------------------------------- nominal path
@dataclass(frozen=True)
class NominalPath:
    """Obstacle-free pure pursuit of the target at constant speed (kinematic, no lags).

    Attributes
    ----------
    t : ndarray, shape (n,)
        Times, s (multiples of ``dt``).
    xy : ndarray, shape (n, 2)
        AUV positions, m.
    heading : ndarray, shape (n,)
        Heading of the AUV at each time (towards the target), rad.
    t_capture : float
        First time within the capture radius, s (``inf`` if not within ``t_limit``).
    """

    t: np.ndarray
    xy: np.ndarray
    heading: np.ndarray
    t_capture: float

    def at(self, t: float) -> tuple[np.ndarray, float]:
        """Position (m, shape (2,)) and heading (rad) at the grid time nearest ``t``."""
        k = int(np.clip(round(t / (self.t[1] - self.t[0])), 0, len(self.t) - 1))
        return self.xy[k], float(self.heading[k])


def nominal_path(
    target_position: np.ndarray,
    target_velocity: np.ndarray,
    speed: float,
    *,
    dt: float = DT,
    t_limit: float = 2000.0,
    capture_radius: float = _CAPTURE_RADIUS,
) -> NominalPath:
    """Pure pursuit from the origin at ``speed`` (m/s) of a constant-velocity target.

    ``target_position`` (m) and ``target_velocity`` (m/s) have shape (2,). Pure pursuit closes
    the range at ``speed - |v_target| cos(angle)`` >= ``speed - |v_target|``, so a target slower
    than the AUV is always captured.
    """
    n_max = int(t_limit / dt) + 1
    p = np.zeros(2)
    ts, xs, hs = [], [], []
    t_cap = math.inf
    for k in range(n_max):
        t = k * dt
        g = target_position + target_velocity * t
        d = g - p
        dist = float(np.hypot(*d))
        h = math.atan2(d[1], d[0])
        ts.append(t)
        xs.append(p.copy())
        hs.append(h)
        if dist <= capture_radius:
            t_cap = t
            break
        p = p + min(speed * dt, dist) * _unit(h)
    return NominalPath(np.asarray(ts), np.asarray(xs), np.asarray(hs), t_cap)


# --------------------------------------------------------------------------- pieces
def _draw_auv(rng: np.random.Generator, lo: float, hi: float) -> tuple[dict[str, Any], float]:
    u = _r(rng.uniform(lo, hi))
    auv = dict(_AUV_FIXED)
    auv.update(speed=u, cruise_speed=u, max_speed=_r(max(2.0, min(2.6, 1.3 * u))))
    return auv, u


def _draw_target(rng: np.random.Generator, u: float) -> tuple[dict[str, Any], NominalPath]:
    """Target 20-100 m ahead, moving at 20-60 % of the AUV's speed in a random direction."""
    dist = rng.uniform(20.0, 100.0)
    speed = rng.uniform(0.2, 0.6) * u
    direction = rng.uniform(0.0, 2 * math.pi)
    p = np.array([0.0, _r(dist)])
    v = np.array([_r(speed * math.cos(direction)), _r(speed * math.sin(direction))])
    path = nominal_path(p, v, u)
    return {"position": _vec(p), "velocity": _vec(v), "acceleration": [0.0, 0.0]}, path


def _conflict(
    rng: np.random.Generator, path: NominalPath, lo: float = 0.3, hi: float = 0.65
) -> tuple[float, np.ndarray, float]:
    """Conflict time (s, at least 8 s), point C (m) and the AUV's nominal heading there (rad)."""
    # On the path's time grid, so that the obstacle meets the nominal AUV exactly at t_c.
    t_c = max(8.0, round(rng.uniform(lo, hi) * path.t_capture / DT) * DT)
    c, h = path.at(t_c)
    return t_c, c, h


def _linear_obstacle(
    rng: np.random.Generator,
    c: np.ndarray,
    t_c: float,
    heading: float,
    speed: float,
) -> dict[str, Any]:
    """A constant-velocity obstacle at ``c`` (m) at ``t_c`` (s), plus a small miss offset."""
    radius = rng.uniform(1.0, 2.0)
    v = speed * _unit(heading)
    miss = rng.uniform(-0.5, 0.5) * radius * _unit(heading + math.pi / 2)
    p0 = c + miss - v * t_c
    return {
        "position": _vec(p0),
        "velocity": _vec(v),
        "acceleration": [0.0, 0.0],
        "radius": _r(radius),
    }


def _accelerating_obstacle(
    point: np.ndarray, t_c: float, heading: float, v0: float, v1: float, radius: float
) -> dict[str, Any]:
    """A uniformly accelerating obstacle along ``heading`` that passes ``point`` (m) at ``t_c``
    (s), from ``v0`` at the start to ``v1`` there (m/s)."""
    a = (v1 - v0) / t_c
    p0 = point - (v0 * t_c + 0.5 * a * t_c**2) * _unit(heading)
    return {
        "position": _vec(p0),
        "velocity": _vec(v0 * _unit(heading)),
        "acceleration": _vec(a * _unit(heading)),
        "radius": radius,
    }


_ENCOUNTER_HEADING = {
    # Obstacle heading relative to the AUV's nominal heading at the conflict point, and the
    # half-width of its uniform spread (rad). Port is the AUV's left: an obstacle crossing from
    # port moves to the AUV's right (heading - 90 deg).
    "head-on": (math.pi, math.radians(10.0)),
    "crossing-port": (-math.pi / 2, math.radians(40.0)),
    "crossing-starboard": (math.pi / 2, math.radians(40.0)),
}


def _encounter_obstacle(
    rng: np.random.Generator, kind: str, path: NominalPath, lo: float = 0.3, hi: float = 0.65
) -> dict[str, Any]:
    t_c, c, h = _conflict(rng, path, lo, hi)
    rel, spread = _ENCOUNTER_HEADING[kind]
    heading = h + rel + rng.uniform(-spread, spread)
    return _linear_obstacle(rng, c, t_c, heading, rng.uniform(0.5, 2.0))


def _case(
    auv: dict[str, Any],
    target: dict[str, Any],
    path: NominalPath,
    obstacles: list[dict[str, Any]],
    description: str,
    sensor: dict[str, float] | None = None,
) -> dict[str, Any]:
    t_max = math.ceil((T_MAX_FACTOR * path.t_capture + T_MAX_SLACK_S) / DT) * DT
    raw: dict[str, Any] = {
        "description": description,
        "dt": DT,
        "t_max": float(t_max),
        "capture_radius": _CAPTURE_RADIUS,
        "auv": auv,
        "target": target,
        "obstacles": obstacles,
        "sensor": sensor or {"noise_std": 0.0},
    }
    return raw


# --------------------------------------------------------------------------- families
def _draw_encounter(kind: str) -> Callable[[np.random.Generator], dict[str, Any]]:
    def draw(rng: np.random.Generator) -> dict[str, Any]:
        auv, u = _draw_auv(rng, 0.5, 2.0)
        target, path = _draw_target(rng, u)
        obstacle = _encounter_obstacle(rng, kind, path)
        return _case(auv, target, path, [obstacle], f"Family {kind}: one {kind} encounter.")

    return draw


def _draw_overtaking(rng: np.random.Generator) -> dict[str, Any]:
    # The AUV must be faster than an obstacle of at least 0.5 m/s: cruise 1.2-2 m/s.
    auv, u = _draw_auv(rng, 1.2, 2.0)
    target, path = _draw_target(rng, u)
    t_c, c, h = _conflict(rng, path, 0.35, 0.7)
    speed = rng.uniform(0.5, 0.6 * u)
    obstacle = _linear_obstacle(rng, c, t_c, h + rng.uniform(-0.1, 0.1), speed)
    return _case(auv, target, path, [obstacle], "Family overtaking: the AUV overtakes an obstacle.")


def _draw_overtaken(rng: np.random.Generator) -> dict[str, Any]:
    # The obstacle (<= 2 m/s) must be faster than the AUV by >= 0.5 m/s: cruise 0.5-1.2 m/s.
    auv, u = _draw_auv(rng, 0.5, 1.2)
    target, path = _draw_target(rng, u)
    t_c, c, h = _conflict(rng, path, 0.35, 0.7)
    speed = rng.uniform(u + 0.5, 2.0)
    obstacle = _linear_obstacle(rng, c, t_c, h + rng.uniform(-0.1, 0.1), speed)
    return _case(
        auv, target, path, [obstacle], "Family overtaken: a faster obstacle comes from behind."
    )


def _draw_multi(rng: np.random.Generator) -> dict[str, Any]:
    auv, u = _draw_auv(rng, 0.5, 2.0)
    target, path = _draw_target(rng, u)
    n = int(rng.integers(2, 6))
    kinds = list(_ENCOUNTER_HEADING)
    # Staggered conflict times: one slot of the [0.2, 0.8] t_capture window per obstacle.
    edges = np.linspace(0.2, 0.8, n + 1)
    obstacles = [
        _encounter_obstacle(rng, kinds[int(rng.integers(len(kinds)))], path, edges[i], edges[i + 1])
        for i in range(n)
    ]
    return _case(auv, target, path, obstacles, f"Family multi: {n} obstacles.")


def _draw_maneuvering(rng: np.random.Generator) -> dict[str, Any]:
    auv, u = _draw_auv(rng, 0.5, 2.0)
    target, path = _draw_target(rng, u)
    t_c, c, h = _conflict(rng, path)
    side = 1.0 if rng.uniform() < 0.5 else -1.0
    radius = _r(rng.uniform(1.0, 2.0))
    kind = ("turn", "accelerating", "circular")[int(rng.integers(3))]
    obstacle: dict[str, Any]
    if kind == "turn":
        # Two constant-velocity legs; the second one (a crossing) reaches C at t_c.
        speed = rng.uniform(0.5, 2.0)
        h2 = h + side * math.pi / 2 + rng.uniform(-0.5, 0.5)
        h1 = h2 + side * rng.uniform(math.radians(30.0), math.radians(90.0))
        t_s = _r(rng.uniform(0.4, 0.8) * t_c)
        p_s = c - speed * (t_c - t_s) * _unit(h2)
        p0 = p_s - speed * t_s * _unit(h1)
        obstacle = {
            "kind": "piecewise",
            "segments": [
                {"t_start": 0.0, "position": _vec(p0), "velocity": _vec(speed * _unit(h1))},
                {"t_start": t_s, "position": _vec(p_s), "velocity": _vec(speed * _unit(h2))},
            ],
            "radius": radius,
        }
    elif kind == "accelerating":
        # From 0-0.5 m/s, uniformly accelerating to 1-2 m/s at the conflict point.
        h2 = h + side * math.pi / 2 + rng.uniform(-0.5, 0.5)
        v0, v1 = rng.uniform(0.0, 0.5), rng.uniform(1.0, 2.0)
        obstacle = _accelerating_obstacle(c, t_c, h2, v0, v1, radius)
    else:
        # A circle of 10-30 m through C, traversed at 0.5-2 m/s, passing C at t_c.
        r_c = rng.uniform(10.0, 30.0)
        speed = rng.uniform(0.5, 2.0)
        centre = c + r_c * _unit(h + side * math.pi / 2 + rng.uniform(-0.6, 0.6))
        omega = side * speed / r_c
        theta_c = math.atan2(c[1] - centre[1], c[0] - centre[0])
        obstacle = {
            "kind": "circular",
            "centre": _vec(centre),
            "radius": _r(r_c),
            "phase_deg": _r(math.degrees(theta_c - omega * t_c)),
            "angular_rate_deg_s": _r(math.degrees(omega)),
        }
        # Obstacle.radius and Circular.radius share a name; the file form needs `motion`.
        obstacle = {"motion": obstacle, "radius": radius}
    what = {
        "turn": "an obstacle that turns onto a crossing leg",
        "accelerating": "an accelerating obstacle",
        "circular": "an obstacle on a circle",
    }[kind]
    return _case(auv, target, path, [obstacle], f"Family maneuvering: {what}.")


def _draw_noisy(rng: np.random.Generator) -> dict[str, Any]:
    auv, u = _draw_auv(rng, 0.5, 2.0)
    target, path = _draw_target(rng, u)
    kinds = list(_ENCOUNTER_HEADING)
    kind = kinds[int(rng.integers(len(kinds)))]
    obstacle = _encounter_obstacle(rng, kind, path)
    std = _r(rng.uniform(0.1, 0.5))
    sensor = {"noise_std": std, "target_noise_std": _r(std * rng.uniform(0.0, 1.0))}
    return _case(
        auv,
        target,
        path,
        [obstacle],
        f"Family noisy: a {kind} encounter, position noise std {std} m.",
        sensor,
    )


def _draw_accelerating_crossing(rng: np.random.Generator) -> dict[str, Any]:
    # Paper scenario 4's encounter (Table 11: from rest at 0.5 m/s^2 across the AUV's path,
    # about 3.2 m/s where it crosses): a race the AUV's horizon sees late. The conflict comes
    # early (10-30 % of the capture time, at least 8 s), so the acceleration is 0.05-0.5 m/s^2.
    auv, u = _draw_auv(rng, 0.5, 2.0)
    target, path = _draw_target(rng, u)
    t_c, c, h = _conflict(rng, path, 0.1, 0.3)
    side = 1.0 if rng.uniform() < 0.5 else -1.0
    h2 = h + side * math.pi / 2 + rng.uniform(-0.3, 0.3)
    v0, v1 = rng.uniform(0.0, 0.3), rng.uniform(2.5, 4.0)
    radius = rng.uniform(1.0, 2.0)
    miss = rng.uniform(-0.5, 0.5) * radius * _unit(h2 + math.pi / 2)
    obstacle = _accelerating_obstacle(c + miss, t_c, h2, v0, v1, _r(radius))
    where = "port" if side < 0 else "starboard"
    return _case(
        auv, target, path, [obstacle],
        f"Family accelerating-crossing: an obstacle accelerating across from {where}.",
    )  # fmt: skip


_DRAWS: dict[str, Callable[[np.random.Generator], dict[str, Any]]] = {
    "head-on": _draw_encounter("head-on"),
    "crossing-port": _draw_encounter("crossing-port"),
    "crossing-starboard": _draw_encounter("crossing-starboard"),
    "overtaking": _draw_overtaking,
    "overtaken": _draw_overtaken,
    "multi": _draw_multi,
    "maneuvering": _draw_maneuvering,
    "noisy": _draw_noisy,
    "accelerating-crossing": _draw_accelerating_crossing,
}


def _indexed_families() -> dict[str, Callable[[int, int], dict[str, Any]]]:
    """Families whose cases are chosen by ``(seed, index)`` rather than drawn from one
    generator: ``imazu`` (index = situation, :mod:`toolkit.scenarios.imazu`) and
    ``static-field`` (:mod:`toolkit.scenarios.static_field`)."""
    from toolkit.scenarios.imazu import situation_raw
    from toolkit.scenarios.static_field import field_raw

    return {"imazu": situation_raw, "static-field": field_raw}


def family_names() -> list[str]:
    """The family names (without the ``family:`` prefix), in documentation order."""
    return [*_DRAWS, *_indexed_families()]


# --------------------------------------------------------------------------- solvability
def _obstacle_positions(raw: dict[str, Any], t: np.ndarray) -> list[tuple[np.ndarray, float]]:
    from toolkit.motion import Obstacle

    out = []
    for o in raw.get("obstacles", []):
        ob = Obstacle.model_validate(o)
        out.append((ob.motion.state(t)[0], ob.radius))
    return out


def check_solvable(raw: dict[str, Any]) -> str | None:
    """Why the case is not solvable, or ``None`` if it is (see the module docstring)."""
    from toolkit.motion import ConstantAcceleration

    u = float(raw["auv"]["cruise_speed"])
    tgt = ConstantAcceleration.model_validate(raw["target"])
    t_max = float(raw["t_max"])
    grid = np.arange(0.0, t_max + DT / 2, DT)
    _, v, _ = tgt.state(grid)
    vmax = float(np.max(np.hypot(v[:, 0], v[:, 1])))
    if vmax >= TARGET_SPEED_FRACTION_MAX * u:
        return f"target speed {vmax:.3f} m/s not below {TARGET_SPEED_FRACTION_MAX} x cruise {u}"
    path = nominal_path(np.asarray(tgt.position), np.asarray(tgt.velocity), u, t_limit=t_max)
    if not path.t_capture <= t_max / T_MAX_FACTOR:
        return f"nominal capture time {path.t_capture} s exceeds t_max / {T_MAX_FACTOR}"
    auv0 = np.asarray(raw["auv"]["position"], dtype=float)
    times = np.array([0.0, path.t_capture])
    tgt_p = tgt.state(times)[0]
    for i, (p, radius) in enumerate(_obstacle_positions(raw, times)):
        d0 = float(np.hypot(*(p[0] - auv0)))
        if d0 < radius + START_MARGIN_M:
            return f"obstacle {i} starts {d0:.2f} m from the AUV (radius {radius})"
        dt_ = np.hypot(*(p - tgt_p).T)
        if np.any(dt_ < radius + TARGET_MARGIN_M):
            return f"obstacle {i} is {float(dt_.min()):.2f} m from the target"
    return None


# --------------------------------------------------------------------------- public API
def _check_family(name: str, source: str = "family") -> None:
    if name not in _DRAWS and name not in _indexed_families():
        raise ConfigError(
            source, "family", name, f"unknown family (known: {', '.join(family_names())})"
        )


def _check_index(what: str, value: Any, source: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        raise ConfigError(source, what, value, "must be a non-negative integer")
    return int(value)


def family_rng(name: str, seed: int, index: int) -> np.random.Generator:
    """The generator of case ``index`` of family ``name`` under ``seed`` (see module doc)."""
    key = zlib.crc32(name.encode("utf-8"))
    return np.random.default_rng(np.random.SeedSequence([int(seed), key, int(index)]))


def generate(name: str, rng: np.random.Generator) -> dict[str, Any]:
    """Draw one solvable case of family ``name`` from ``rng`` (raw dict, no ``id``).

    Draws that fail :func:`check_solvable` are redrawn from the same ``rng``.
    """
    _check_family(name)
    reasons = []
    for _ in range(MAX_DRAWS):
        raw = _DRAWS[name](rng)
        why = check_solvable(raw)
        if why is None:
            return raw
        reasons.append(why)
    raise RuntimeError(
        f"family {name!r}: no solvable case in {MAX_DRAWS} draws (last: {reasons[-1]})"
    )


def case_id(name: str, seed: int, index: int) -> str:
    """The canonical id ``family:NAME/seed=S/index=I``."""
    _check_family(name)
    s = _check_index("seed", seed, "family")
    i = _check_index("index", index, "family")
    return f"{FAMILY_PREFIX}{name}/seed={s}/index={i}"


_ID_RE = re.compile(r"^family:([a-z0-9-]+)((?:/(?:seed|index)=[^/]*)*)$")


def parse_case_id(text: str) -> tuple[str, int, int]:
    """``family:NAME[/seed=S][/index=I]`` -> ``(NAME, S, I)``; missing parts are 0."""
    m = _ID_RE.match(text)
    if not m:
        raise ConfigError(
            "scenario", "id", text, "expected family:NAME[/seed=S][/index=I] (S, I integers >= 0)"
        )
    name = m.group(1)
    _check_family(name, "scenario")
    values = {"seed": 0, "index": 0}
    seen: set[str] = set()
    for part in filter(None, m.group(2).split("/")):
        key, _, value = part.partition("=")
        if key in seen:
            raise ConfigError("scenario", key, text, "given twice")
        seen.add(key)
        if not value.isdigit():
            raise ConfigError("scenario", key, value, "must be a non-negative integer")
        values[key] = int(value)
    return name, values["seed"], values["index"]


def family_case(name: str, *, seed: int, index: int) -> dict[str, Any]:
    """The raw dict (with ``id``) of case ``index`` of family ``name`` under ``seed``."""
    cid = case_id(name, seed, index)
    return copy.deepcopy(_cached_case(name, int(seed), int(index), cid))


@functools.lru_cache(maxsize=4096)
def _cached_case(name: str, seed: int, index: int, cid: str) -> dict[str, Any]:
    # A study resolves each case several times (validation, task keys, runs): draw it once.
    indexed = _indexed_families()
    if name in indexed:
        return {"id": cid, **indexed[name](seed, index)}
    return {"id": cid, **generate(name, family_rng(name, seed, index))}


def load_family_raw(text: str) -> tuple[dict[str, Any], str]:
    """Registry hook: raw dict and source label for a ``family:...`` id."""
    name, seed, index = parse_case_id(text)
    raw = family_case(name, seed=seed, index=index)
    return raw, raw["id"]


def make_case(name: str, *, seed: int, index: int) -> Any:
    """The validated :class:`~toolkit.scenarios.ScenarioSpec` of one family case."""
    from toolkit.scenarios.spec import validate

    raw = family_case(name, seed=seed, index=index)
    return validate(raw, source=raw["id"])


def register_families(register: Callable[..., None]) -> None:
    """Register ``family:NAME`` (= ``seed=0/index=0``) for every family with ``register``."""
    for name in family_names():

        def loader(name: str = name) -> dict[str, Any]:
            return family_case(name, seed=0, index=0)

        register(f"{FAMILY_PREFIX}{name}", loader, source=f"<family>/{name}")


def expand(name: str, *, seed: int, count: int) -> list[str]:
    """Case ids ``index = 0 .. count - 1`` of family ``name`` under ``seed``."""
    n = _check_index("count", count, "family")
    return [case_id(name, seed, i) for i in range(n)]


def write_family(name: str, *, seed: int, count: int, out_dir: str | Path) -> list[Path]:
    """Write ``count`` cases of family ``name`` as TOML scenario files (atomically).

    Files are named ``NAME-seed{S}-{I:04d}.toml``; each keeps its canonical ``id``, so a file
    and the id ``family:NAME/seed=S/index=I`` build the same scenario. Returns the paths.
    """
    import tomli_w

    from toolkit.fileio import write_bytes_atomic

    ids = expand(name, seed=seed, count=count)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, cid in enumerate(ids):
        raw = family_case(name, seed=seed, index=i)
        assert raw["id"] == cid
        header = f"# Generated by toolkit.scenarios.families: {cid}\n"
        p = out / f"{name}-seed{seed}-{i:04d}.toml"
        write_bytes_atomic(p, (header + tomli_w.dumps(raw)).encode("utf-8"))
        paths.append(p)
    return paths

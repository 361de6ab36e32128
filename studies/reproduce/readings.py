"""Readings of the paper: every ambiguity the reproduction depends on, as a named axis.

A *reading set* picks one alternative on every axis (:data:`AXES`) and is applied to every
scenario alike; it is a TOML file of ``axis = alternative`` lines (``studies/configs/
readings/primary.toml`` is the reproduction's primary set). Each alternative becomes ordinary
parameters of a planner (``planner.attraction``, ``planner.speed_mode``), a scenario
(``auv.cruise_speed``, ``obstacles.N.radius``, ``sensor.noise_std``, ``obstacle_path_noise``,
``target.segments.N.*``) or a tracker (``agauss_b``, ``sigma2_floor``), so ``auvoa run`` /
``compare`` / ``tune --set`` reach the same settings one at a time.

A reading file may omit axes: they keep the primary set's alternative. Unknown axes or
alternatives are a one-line :class:`toolkit.errors.ConfigError` naming the file, key and value.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from toolkit.errors import ConfigError, from_pydantic

#: The paper scenarios of Sections 4.1 and 4.3.
PAPER_SCENARIOS = ("paper-s1", "paper-s2", "paper-s3", "paper-s4", "paper-s5", "paper-s5-noisy")
#: The paper's TAPF times (s) that fix the AUV speed under ``auv_speed = "derived"``: Table 10
#: (the smaller of k_rep = 1 and 10, the run with the least detour), Table 12, Table 14
#: (noiseless); scenario 5 with noise shares scenario 5's AUV.
PAPER_TAPF_TIMES = {"paper-s3": 100.841, "paper-s4": 50.154, "paper-s5": 25.183}
#: SCD-SAPF's cost under each ``scd_cost`` alternative: a :func:`toolkit.cost.cost_preset`.
SCD_COSTS = {"literal": "paper", "eq20-hinge": "eq20-hinge", "toolkit": "default"}
#: The terms and settings of each cost alternative that are not in the paper's Eq. 20.
SCD_COST_NOT_IN_PAPER = {
    "literal": "none (Eq. 20 as printed: unit weights on sum |R - l|, |psi - psi_0|, "
    "|V - V_0|, l = d + d1 + d2 of Eq. 21, the Eq. 17 risk radius)",
    "eq20-hinge": "the hinge max(0, R_zone - d2) on the predicted position's intrusion into "
    "the detection zone in place of |R - l|; weights chosen once (risk 10, the toolkit's; "
    "heading 1 and speed 1, Eq. 20's)",
    "toolkit": "the same hinge; an approach term (weight 10: the closest approach within 5 s "
    "past the horizon); a goal-progress term (0.5); a field-of-view term (10); tuned weights "
    "(heading 0.35, speed 0.9)",
}
#: Scenario 5's noise: "a variance of 0.1" (Section 4.3), as measurement std or walk rate.
S5_VARIANCE = 0.1
#: Table 6 (motion-2) first row's y acceleration: as printed, and as its second row implies
#: (y = 20000 m and vy = 200 m/s at 200 s both give 2 * 20000 / 200^2 = 1 m/s^2).
TABLE6_AY = {"printed": 10.0, "implied": 1.0}
#: Table 7 (motion-3) y at 220 s: as printed, and as the 200 s row carried on gives.
TABLE7_Y220 = {"printed": 2100.0, "corrected": 2180.0}


@dataclass(frozen=True)
class Axis:
    """One ambiguity: its alternatives (in search order), the text it reads, what it sets."""

    name: str
    alternatives: tuple[Any, ...]
    paper: str
    sets: str
    section: Literal["4.1/4.3", "4.2"]


AXES: dict[str, Axis] = {
    a.name: a
    for a in (
        Axis(
            "tapf_attraction",
            ("linear", "unit"),
            "Eq. 4-6 (a linear attraction k rho); Section 4.1: TAPF and SCD-SAPF are run "
            '"under the same conditions" (SCD-SAPF attracts with a unit vector)',
            "TAPF `planner.attraction`",
            "4.1/4.3",
        ),
        Axis(
            "tapf_speed",
            ("constant", "projection"),
            'Section 3.1: "the robot moves at a constant speed in the direction of the '
            'resulting force"; Section 4.3 (scenario 4): TAPF avoids "at a constant speed"; '
            'Table 12: TAPF max acceleration 0; against Section 4.1: the deadlock "causing it '
            'to stop moving"',
            "TAPF `planner.speed_mode` (projection: cruise * clip(F.F_att/|F_att|^2, 0, 1))",
            "4.1/4.3",
        ),
        Axis(
            "auv_speed",
            ("files", "derived"),
            "no AUV speed is given; AUVs cruise at 0-5 kn (Section 1); the TAPF times of "
            "Tables 10, 12 and 14 are those of a constant-speed AUV",
            "`auv.cruise_speed`, `auv.speed` (derived: the constant speed at which "
            "attraction-only TAPF captures the target at the paper's TAPF time)",
            "4.1/4.3",
        ),
        Axis(
            "s5_noise",
            ("measurement", "path", "both"),
            'Section 4.3: "Gaussian noise with a mean of 0 and a variance of 0.1 is introduced '
            'along the obstacle\'s path"; "the estimation value lagging behind the true value"',
            "`paper-s5-noisy`: `sensor.noise_std` = sqrt(0.1) m and/or `obstacle_path_noise` "
            "= 0.1 m²/s (a random walk on the true path)",
            "4.1/4.3",
        ),
        Axis(
            "obstacle_radius",
            (0.5, 1.0, 1.5),
            "not stated (Tables 3, 4, 9, 11, 13 give positions and velocities only)",
            "`obstacles.N.radius` (m) of every paper scenario",
            "4.1/4.3",
        ),
        Axis(
            "scd_cost",
            ("literal", "eq20-hinge", "toolkit"),
            "Eq. 20: min sum |R_ij - l_ij| + |psi - psi_0| + |V - V_0| with l = d + d1 + d2 "
            "(Eq. 21), no weights; the literal form pulls the AUV toward the detection zone "
            "(docs/scd-sapf.md)",
            "SCD-SAPF `planner.cost` (`cost_preset`: `paper`, `eq20-hinge`, `default`)",
            "4.1/4.3",
        ),
        Axis(
            "agauss_b",
            ("matched", 0.5, 1.0, 2.0),
            'Eq. 13-14: "b is the adaptive coefficient ... which takes a constant value" (no '
            "value); Eq. 15 is Eq. 14 with the fuzzy lambda/2 in place of 1/b^2, plus a "
            "velocity term",
            "Section 4.2 tracker `agauss_b` (matched: 1/b^2 = lambda_M/2, Eq. 15's gain on the "
            "shared (Delta a / T)^2 term at the fuzzy output M)",
            "4.2",
        ),
        Axis(
            "sigma2_floor",
            ("envelope", 0.01),
            "Eq. 14-15 can give a zero variance (no floor is stated)",
            "Section 4.2 tracker `sigma2_floor` (envelope: the variance of one sample's "
            "acceleration change at the motion class's jerk, (a_max/tau_m T)^2)",
            "4.2",
        ),
        Axis(
            "table6_ay",
            ("printed", "implied"),
            "Table 6: a_y = 10 m/s^2 for 0-200 s, while its 200 s row (y = 20000 m, "
            "vy = 200 m/s) implies 1 m/s^2",
            "`motion-2` `target.segments.0.acceleration`",
            "4.2",
        ),
        Axis(
            "table7_y220",
            ("printed", "corrected"),
            "Table 7: y = 2100 m at 220 s, where the 200 s row carried on gives 2180 m "
            "(and 2420 m at 240 s follows from 2180); acts only with continuity = restart",
            "`motion-3` `target.segments.7.position`",
            "4.2",
        ),
    )
}


class ReadingSet(BaseModel):
    """One alternative per axis (:data:`AXES`); every field is required (files may omit axes:
    :func:`load_reading` fills them from the primary set)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    name: str = Field(min_length=1)
    description: str = ""
    tapf_attraction: Literal["linear", "unit"]
    tapf_speed: Literal["constant", "projection"]
    auv_speed: Literal["files", "derived"]
    s5_noise: Literal["measurement", "path", "both"]
    obstacle_radius: float = Field(gt=0.0)
    scd_cost: Literal["literal", "eq20-hinge", "toolkit"]
    agauss_b: Literal["matched"] | float
    sigma2_floor: Literal["envelope"] | float
    table6_ay: Literal["printed", "implied"]
    table7_y220: Literal["printed", "corrected"]

    def choices(self) -> dict[str, Any]:
        """``axis -> alternative`` for every axis."""
        return {a: getattr(self, a) for a in AXES}

    def label(self) -> str:
        return ", ".join(f"{a}={v}" for a, v in self.choices().items())

    # ----------------------------------------------------------------- what each axis sets
    def planner_params(self, planner: str) -> dict[str, Any]:
        """Planner parameters this reading sets (TAPF: attraction and speed mode; SCD-SAPF: the
        cost)."""
        if planner == "tapf":
            return {"attraction": self.tapf_attraction, "speed_mode": self.tapf_speed}
        if planner == "scd-sapf" and self.scd_cost != "toolkit":  # toolkit: the default cost
            from toolkit.cost import cost_preset

            return {"cost": cost_preset(SCD_COSTS[self.scd_cost]).model_dump(mode="json")}
        return {}

    def scenario_overrides(self, scenario: str) -> dict[str, Any]:
        """Dotted scenario overrides (``toolkit.scenarios.make``) for a paper or motion scenario."""
        from toolkit.scenarios import make

        out: dict[str, Any] = {}
        if scenario in PAPER_SCENARIOS:
            n = len(make(scenario).obstacles)
            out.update({f"obstacles.{i}.radius": self.obstacle_radius for i in range(n)})
            if self.auv_speed == "derived":
                base = "paper-s5" if scenario == "paper-s5-noisy" else scenario
                if base in PAPER_TAPF_TIMES:
                    v = derived_speed(base, PAPER_TAPF_TIMES[base])
                    out.update({"auv.cruise_speed": v, "auv.speed": v})
            if scenario == "paper-s5-noisy":
                std = math.sqrt(S5_VARIANCE)
                out["sensor.noise_std"] = std if self.s5_noise in ("measurement", "both") else 0.0
                out["obstacle_path_noise"] = (
                    S5_VARIANCE if self.s5_noise in ("path", "both") else 0.0
                )
        elif scenario == "motion-2":
            from toolkit.scenarios import load_raw

            a = list(load_raw("motion-2")[0]["target"]["segments"][0]["acceleration"])
            out["target.segments.0.acceleration"] = [a[0], TABLE6_AY[self.table6_ay]]
        elif scenario == "motion-3":
            from toolkit.scenarios import load_raw

            p = list(load_raw("motion-3")[0]["target"]["segments"][7]["position"])
            out["target.segments.7.position"] = [p[0], TABLE7_Y220[self.table7_y220]]
        return out

    def section42_tracker(self, base: Mapping[str, Any]) -> dict[str, Any]:
        """The Section 4.2 tracker overrides: ``base`` with this reading's b and floor."""
        from toolkit.tracking.fuzzy import FuzzyConfig

        out = dict(base)
        if self.agauss_b == "matched":
            fuzzy = FuzzyConfig.model_validate(dict(out.get("fuzzy", {})))
            out["agauss_b"] = math.sqrt(2.0 / fuzzy.output_levels[2])
        else:
            out["agauss_b"] = float(self.agauss_b)
        if self.sigma2_floor != "envelope":
            out["sigma2_floor"] = float(self.sigma2_floor)
        return out


# --------------------------------------------------------------------------- derived speed
#: ``(scenario, paper_time) -> speed`` found in this process (or handed to it by a parent,
#: :func:`seed_derived_speeds`): each search runs about ten TAPF episodes.
_DERIVED: dict[tuple[str, float], float] = {}


def derived_speeds() -> dict[tuple[str, float], float]:
    """The derived speeds this process knows (a copy), for :func:`seed_derived_speeds`."""
    return dict(_DERIVED)


def seed_derived_speeds(known: Mapping[tuple[str, float], float]) -> None:
    """Take speeds another process derived (a sweep's worker from its parent) instead of
    searching again: the search is deterministic, so the values are the ones it would find."""
    _DERIVED.update({(str(s), float(t)): float(v) for (s, t), v in known.items()})


def derived_speed(scenario: str, paper_time: float) -> float:
    """The AUV speed (m/s) the paper's TAPF time implies (:func:`_derived_speed`), searched once
    per process."""
    key = (scenario, float(paper_time))
    v = _DERIVED.get(key)
    if v is None:
        v = _DERIVED[key] = _derived_speed(scenario, paper_time)
    return v


def _derived_speed(scenario: str, paper_time: float) -> float:
    """The AUV speed (m/s) the paper's TAPF time implies, by one rule for every scenario.

    The constant speed ``V`` at which TAPF with attraction only (``k_rep = 0``: pure
    pursuit of the true target, the scenario's own vehicle lags) captures the target at
    ``paper_time``; found by Brent's method on the capture time, which falls as ``V`` grows.

    Raises
    ------
    ValueError
        If no speed captures the target in time.
    """
    from dataclasses import replace

    from scipy.optimize import brentq

    from studies.spec import Where, complete, for_scenario, run
    from toolkit.scenarios import make

    spec = make(scenario)
    # Runs stop soon after the paper's time: a slower AUV only needs to be "too late".
    t_cap = paper_time + 4 * spec.dt
    # One run spec: attraction-only TAPF on true positions, the scenario file as written.
    settings = complete(
        planner="tapf",
        planner_params={"k_rep": 0.0, "attraction": "unit"},
        tracker={"model": "raw"},
        sim={"stop_on_collision": False, "substeps": 5},
        reading="none",
        where=Where.under("derived_speed", ""),
    )

    def late(v: float) -> float:
        over = {
            "auv.cruise_speed": v,
            "auv.speed": v,
            "auv.max_speed": max(v, spec.auv.max_speed),
            "t_max": t_cap,
        }
        st = replace(settings, scenario_overrides=over)
        _, m = run(for_scenario(st, scenario, 0, source="derived_speed"))
        t = m["tracking_time_s"]
        return (t if t is not None else t_cap + spec.dt) - paper_time

    # Bracket around the straight-line estimate (start-target gap closed at V - |v_target|).
    tgt0, vt, _ = spec.target.state(0.0)
    gap = float(np.hypot(*(tgt0 - np.asarray(spec.auv.position)))) - spec.capture_radius
    v0 = gap / paper_time + float(np.hypot(*vt))
    lo, hi = 0.8 * v0, 1.25 * v0
    for _ in range(8):
        if late(hi) < 0:
            break
        hi *= 1.25
    else:
        raise ValueError(f"derived_speed: no speed captures {scenario} in {paper_time} s")
    while late(lo) <= 0:
        lo *= 0.8
    v = brentq(late, lo, hi, xtol=5e-4)
    return round(float(v), 3)


# --------------------------------------------------------------------------- files
_PRIMARY = "primary.toml"


def _read(path: Path | str, text: str | None = None) -> dict[str, Any]:
    import tomllib

    from toolkit.scenarios import read_toml

    if text is not None:
        return tomllib.loads(text)
    return read_toml(path)


def _validate(raw: Mapping[str, Any], source: str) -> ReadingSet:
    unknown = [k for k in raw if k not in ReadingSet.model_fields]
    if unknown:
        raise ConfigError(
            source, unknown[0], raw[unknown[0]], f"unknown reading axis (known: {', '.join(AXES)})"
        )
    try:
        return ReadingSet.model_validate(dict(raw))
    except ValidationError as exc:
        raise from_pydantic(exc, source) from None


@functools.lru_cache(maxsize=1)
def primary_reading() -> ReadingSet:
    """The reproduction's primary reading set (``studies/configs/readings/primary.toml``)."""
    text = (resources.files("studies") / "configs" / "readings" / _PRIMARY).read_text("utf-8")
    return _validate(_read("", text), f"<builtin>/studies/configs/readings/{_PRIMARY}")


def load_reading(path: str | Path) -> ReadingSet:
    """A reading set from a TOML file; omitted axes keep the primary set's alternative."""
    raw = _read(path)
    base = primary_reading().model_dump()
    base["name"] = Path(path).stem
    base["description"] = ""
    return _validate({**base, **raw}, str(path))


def with_choices(base: ReadingSet, choices: Mapping[str, Any], name: str) -> ReadingSet:
    """``base`` with some axes changed (validated)."""
    return _validate({**base.model_dump(), **dict(choices), "name": name}, "reading")

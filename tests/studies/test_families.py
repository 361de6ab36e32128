"""Scenario families: valid, solvable, on a collision course, deterministic per seed."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from toolkit.errors import ConfigError
from toolkit.motion import ConstantAcceleration
from toolkit.scenarios import ids, make
from toolkit.scenarios.families import (
    START_MARGIN_M,
    case_id,
    check_solvable,
    expand,
    family_case,
    family_names,
    nominal_path,
    parse_case_id,
    write_family,
)

#: Families chosen by (seed, index) rather than drawn: the Imazu situations and the static
#: fields (tests/test_scenarios_imazu.py); the properties below are those of the drawn ones.
INDEXED = ("imazu", "static-field")
FAMILIES = [n for n in family_names() if n not in INDEXED]


def test_every_family_is_registered_by_id():
    known = ids()
    assert family_names() == [*FAMILIES, *INDEXED]
    assert all(f"family:{name}" in known for name in INDEXED)
    assert set(FAMILIES) == {
        "head-on",
        "crossing-port",
        "crossing-starboard",
        "overtaking",
        "overtaken",
        "multi",
        "maneuvering",
        "noisy",
        "accelerating-crossing",
    }
    for name in FAMILIES:
        assert f"family:{name}" in known
        # The bare id is seed 0, index 0.
        assert make(f"family:{name}") == make(f"family:{name}/seed=0/index=0")


@pytest.mark.parametrize("name", FAMILIES)
def test_cases_validate_and_are_solvable_at_auv_scale(name: str):
    for seed in (0, 1):
        for index in range(8):
            cid = case_id(name, seed, index)
            spec = make(cid)
            assert spec.id == cid and spec.dt == 0.5
            assert check_solvable(family_case(name, seed=seed, index=index)) is None
            u = spec.auv.cruise_speed
            assert 0.5 <= u <= 2.0
            target = spec.target
            assert isinstance(target, ConstantAcceleration)
            assert 20.0 <= math.hypot(*target.position) <= 100.0
            assert math.hypot(*target.velocity) < u
            n = len(spec.obstacles)
            assert (2 <= n <= 5) if name == "multi" else n == 1
            for ob in spec.obstacles:
                p0, v0, _ = ob.motion.state(np.array([0.0]))
                assert math.hypot(*p0[0]) >= ob.radius + START_MARGIN_M
                if name == "accelerating-crossing":
                    assert math.hypot(*v0[0]) <= 0.3 + 1e-6
                elif name not in ("maneuvering",):
                    assert 0.5 - 1e-6 <= math.hypot(*v0[0]) <= 2.0 + 1e-6
            if name == "noisy":
                assert spec.sensor.noise_std > 0
            else:
                assert spec.sensor.noise_std == 0


def _nominal_encounter(spec) -> tuple[float, float, float]:
    """(closest nominal distance, AUV heading there, obstacle heading there) for obstacle 0."""
    path = nominal_path(
        np.asarray(spec.target.position), np.asarray(spec.target.velocity), spec.auv.cruise_speed
    )
    p, v, _ = spec.obstacles[0].motion.state(path.t)
    d = np.hypot(*(p - path.xy).T)
    k = int(np.argmin(d))
    return float(d[k]), float(path.heading[k]), float(math.atan2(v[k, 1], v[k, 0]))


def _rel_deg(a: float, b: float) -> float:
    return math.degrees((a - b + math.pi) % (2 * math.pi) - math.pi)


@pytest.mark.parametrize(
    ("name", "lo", "hi"),
    [
        ("head-on", 170.0, 190.0),
        ("crossing-port", -130.0, -50.0),
        ("crossing-starboard", 50.0, 130.0),
        ("overtaking", -6.0, 6.0),
        ("overtaken", -6.0, 6.0),
    ],
)
def test_encounters_are_on_a_collision_course_with_the_named_geometry(name, lo, hi):
    for index in range(10):
        spec = make(case_id(name, 4, index))
        miss, h_auv, h_obs = _nominal_encounter(spec)
        # Without avoidance the nominal AUV passes within the obstacle's safety radius.
        assert miss < spec.obstacles[0].radius
        rel = _rel_deg(h_obs, h_auv) % 360.0 if name == "head-on" else _rel_deg(h_obs, h_auv)
        assert lo <= rel <= hi, (index, rel)


def test_accelerating_crossers_cross_the_path_fast_and_on_a_collision_course():
    sides = set()
    for index in range(10):
        spec = make(case_id("accelerating-crossing", 4, index))
        miss, h_auv, h_obs = _nominal_encounter(spec)
        assert miss < spec.obstacles[0].radius
        rel = _rel_deg(h_obs, h_auv)
        assert 90.0 - 18.0 <= abs(rel) <= 90.0 + 18.0, (index, rel)
        sides.add(rel > 0)
        ob = spec.obstacles[0]
        _, _, a0 = ob.motion.state(np.array([0.0]))
        assert 0.0 < math.hypot(*a0[0]) <= 0.5
        # 2.5-4 m/s where it crosses the nominal path (its closest approach to it)
        path = nominal_path(
            np.asarray(spec.target.position),
            np.asarray(spec.target.velocity),
            spec.auv.cruise_speed,
        )
        p, v, _ = ob.motion.state(path.t)
        k = int(np.argmin(np.hypot(*(p - path.xy).T)))
        assert 2.5 - 0.1 <= math.hypot(*v[k]) <= 4.0 + 0.1, (index, math.hypot(*v[k]))
    assert sides == {True, False}


def test_maneuvering_draws_all_three_motion_forms_and_they_conflict():
    kinds = set()
    for index in range(20):
        spec = make(case_id("maneuvering", 0, index))
        ob = spec.obstacles[0]
        kind = ob.motion.kind
        if kind == "constant-acceleration":
            assert ob.motion.acceleration != (0.0, 0.0)
        kinds.add(kind)
        assert _nominal_encounter(spec)[0] < ob.radius
    assert kinds == {"piecewise", "constant-acceleration", "circular"}


def test_cases_are_deterministic_and_distinct():
    a = make("family:crossing-port/seed=3/index=7")
    assert a == make("family:crossing-port/index=7/seed=3")
    assert a != make("family:crossing-port/seed=3/index=8")
    assert a != make("family:crossing-port/seed=4/index=7")
    # The family enters the entropy: same seed and index, different geometry.
    b = make("family:crossing-starboard/seed=3/index=7")
    assert a.target.position != b.target.position
    assert expand("head-on", seed=2, count=3) == [
        "family:head-on/seed=2/index=0",
        "family:head-on/seed=2/index=1",
        "family:head-on/seed=2/index=2",
    ]


def test_check_solvable_rejects_blocked_and_unreachable_cases():
    raw = family_case("head-on", seed=0, index=0)
    assert check_solvable(raw) is None
    blocked = {**raw, "obstacles": [{"position": [1.0, 1.0], "radius": 1.0}]}
    assert "starts" in (check_solvable(blocked) or "")
    fast = {**raw, "target": {**raw["target"], "velocity": [0.0, raw["auv"]["cruise_speed"]]}}
    assert "target speed" in (check_solvable(fast) or "")
    on_target = {**raw, "obstacles": [{"position": raw["target"]["position"], "radius": 1.0}]}
    assert "from the target" in (check_solvable(on_target) or "")


@pytest.mark.parametrize(
    "bad",
    [
        "family:nope",
        "family:head-on/seed=x",
        "family:head-on/seed=-1",
        "family:head-on/seed=1/seed=2",
        "family:head-on/colour=1",
    ],
)
def test_bad_family_ids_are_config_errors(bad: str):
    with pytest.raises(ConfigError):
        make(bad)


def test_parse_case_id_round_trips():
    assert parse_case_id(case_id("multi", 12, 34)) == ("multi", 12, 34)


def test_write_family_writes_files_equal_to_the_ids(tmp_path: Path):
    paths = write_family("multi", seed=5, count=3, out_dir=tmp_path / "out")
    assert [p.name for p in paths] == [f"multi-seed5-{i:04d}.toml" for i in range(3)]
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [p.name for p in paths]
    for i, p in enumerate(paths):
        assert make(str(p)) == make(case_id("multi", 5, i))
    with pytest.raises(ConfigError):
        write_family("multi", seed=5, count=-1, out_dir=tmp_path)

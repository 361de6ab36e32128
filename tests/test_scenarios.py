"""Scenario files: every validation rule gives a ConfigError naming file, field and value."""

import math
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from toolkit.errors import ConfigError
from toolkit.scenarios import ids, make

PAPER = ["paper-s1", "paper-s2", "paper-s3", "paper-s4", "paper-s5", "paper-s5-noisy"]

MINIMAL = """
dt = 0.5
t_max = 10.0
[auv]
position = [0.0, 0.0]
[target]
position = [0.0, 20.0]
"""


def test_builtin_scenarios_are_registered_and_valid():
    known = ids()
    for sid in [*PAPER, "motion-1", "motion-2", "motion-3", "motion-4"]:
        assert sid in known
        spec = make(sid)
        assert spec.id == sid


def test_paper_tables_are_transcribed():
    s3 = make("paper-s3")
    assert s3.target.position == (0.0, 100.0)
    assert [o.motion.position for o in s3.obstacles] == [(-8.8, 20.0), (4.3, 126.5)]
    assert s3.obstacles[1].motion.velocity == (-0.1, -2.0)
    s4 = make("paper-s4")
    assert s4.obstacles[0].motion.acceleration == (0.5, 0.0)
    noisy = make("paper-s5-noisy")
    assert noisy.sensor.noise_std**2 == pytest.approx(0.1)


def test_minimal_file_gets_documented_defaults(tmp_path: Path):
    f = tmp_path / "mini.toml"
    f.write_text(MINIMAL)
    s = make(str(f))
    assert s.id == "mini"
    assert s.auv.heading_deg == 90.0 and s.auv.tau_v == 1.0 and s.auv.fov_deg == 120.0
    assert s.sensor.noise_std == 0.0 and s.obstacles == ()
    assert s.auv.params.max_yaw_rate == pytest.approx(np.deg2rad(30.0))


def test_motion_forms():
    s2 = make("motion-2")
    p, v, a = s2.target.state(np.array([0.0, 100.0, 200.0, 250.0]))
    np.testing.assert_allclose(p[1], [0.5 * 0.5 * 100**2, 0.5 * 10 * 100**2])
    np.testing.assert_allclose(p[2], [10000.0, 20000.0])  # the table's restart state
    np.testing.assert_allclose(v[3], [100 - 0.2 * 50, 200 - 0.9 * 50])
    s4 = make("motion-4")
    t = np.array([0.0, 7.0, 31.0])
    p, v, a = s4.target.state(t)
    np.testing.assert_allclose(p[:, 0], 50 * np.sin(t / 10), atol=1e-12)
    np.testing.assert_allclose(p[:, 1], 50 * np.cos(t / 10), atol=1e-12)
    np.testing.assert_allclose(v[:, 0], 5 * np.cos(t / 10), atol=1e-12)
    np.testing.assert_allclose(a[:, 1], -0.5 * np.cos(t / 10), atol=1e-12)


BAD = [
    ("dt = -1\n", "dt", "-1"),
    ("dt = 0.0\n", "dt", "0.0"),
    ("dt = nan\n", "dt", "nan"),
    ("t_max = inf\n", "t_max", "inf"),
    ("t_max = 0.1\n", "t_max", "0.1"),
    ("capture_radius = 0\n", "capture_radius", "0"),
    ('dt = "fast"\n', "dt", "'fast'"),
    ("colour = 3\n", "colour", "3"),
]


@pytest.mark.parametrize("line,field,value", BAD)
def test_bad_top_level_fields(tmp_path: Path, line: str, field: str, value: str):
    body = "\n".join(
        ln for ln in MINIMAL.splitlines() if not ln.startswith(line.split("=")[0].strip() + " ")
    )
    f = tmp_path / "bad.toml"
    f.write_text(line + body)
    with pytest.raises(ConfigError) as ei:
        make(str(f))
    msg = str(ei.value)
    assert str(f) in msg and f"'{field}'" in msg and value in msg
    assert "\n" not in msg


@pytest.mark.parametrize(
    "override,field",
    [
        ({"auv.tau_v": 0.0}, "auv.tau_v"),
        ({"auv.tau_psi": -1.0}, "auv.tau_psi"),
        ({"auv.max_yaw_rate_deg_s": 0.0}, "auv.max_yaw_rate_deg_s"),
        ({"auv.fov_deg": 400.0}, "auv.fov_deg"),
        ({"auv.cruise_speed": 3.0}, "auv.cruise_speed"),
        ({"sensor.noise_std": -0.1}, "sensor.noise_std"),
        ({"obstacles.0.radius": 0.0}, "obstacles.0.radius"),
        ({"obstacles.0.radius": -2.0}, "obstacles.0.radius"),
        ({"obstacles.0.radius": math.nan}, "obstacles.0.radius"),
        ({"obstacles.0.spin": 1.0}, "obstacles.0.spin"),
        ({"target.position": [1.0]}, "target.position"),
        ({"auv.position": "here"}, "auv.position"),
    ],
)
def test_bad_nested_fields(override, field):
    with pytest.raises(ConfigError) as ei:
        make("paper-s4", override)
    assert f"'{field}" in str(ei.value)


def test_missing_required_fields(tmp_path: Path):
    f = tmp_path / "m.toml"
    f.write_text("dt = 0.5\nt_max = 10.0\n[target]\nposition = [0.0, 1.0]\n")
    with pytest.raises(ConfigError, match=r"field 'auv': missing"):
        make(str(f))


def test_malformed_toml_and_unknown_id(tmp_path: Path):
    f = tmp_path / "broken.toml"
    f.write_text("dt = = 0.5\n")
    with pytest.raises(ConfigError, match="malformed TOML"):
        make(str(f))
    with pytest.raises(ConfigError, match="unknown scenario"):
        make("paper-s9")


def test_piecewise_segments_must_start_at_zero_and_increase():
    seg = lambda t: {"t_start": t, "position": [0.0, 0.0]}  # noqa: E731
    with pytest.raises(ConfigError, match=r"target\.segments"):
        make("paper-s4", {"target": {"segments": [seg(1.0)]}})
    with pytest.raises(ConfigError, match="increase"):
        make("paper-s4", {"target": {"segments": [seg(0.0), seg(5.0), seg(5.0)]}})


def test_specs_are_frozen():
    s = make("paper-s4")
    with pytest.raises(ValidationError):
        s.dt = 1.0  # type: ignore[misc]

"""Velocity obstacles: hand-computed cone geometry, the choice rule and the starboard tie-break."""

import math

import numpy as np
import pytest
from pydantic import ValidationError

from tests.planners.fakes import PARAMS, observation
from toolkit.planners._common import SafetyRadiusConfig
from toolkit.planners.base import Planner
from toolkit.planners.vo import (
    MODE_BLOCKED,
    MODE_DEFLECT,
    MODE_FREE,
    VoConfig,
    VoPlanner,
    collision_time,
)

NO_WIDEN = {"margin": 0.0, "uncertainty": "none"}


def _unit(deg):
    return np.array([math.cos(math.radians(deg)), math.sin(math.radians(deg))])


def test_cone_half_angle_is_arcsin_r_over_d():
    # Obstacle 10 m ahead on +x, radius 5 m: half-angle asin(5/10) = 30 deg.
    d, r = np.array([10.0, 0.0]), np.array(5.0)
    assert np.isfinite(collision_time(d, _unit(29.9), r))
    assert np.isfinite(collision_time(d, _unit(-29.9), r))
    assert collision_time(d, _unit(30.1), r) == np.inf
    assert collision_time(d, _unit(-30.1), r) == np.inf
    assert collision_time(d, _unit(180.0), r) == np.inf  # moving away


def test_time_to_collision_along_the_axis_and_off_it():
    d, r = np.array([10.0, 0.0]), np.array(5.0)
    # Along the axis at 1 m/s: contact after (10 - 5) / 1 = 5 s.
    assert collision_time(d, np.array([1.0, 0.0]), r) == pytest.approx(5.0)
    assert collision_time(d, np.array([2.0, 0.0]), r) == pytest.approx(2.5)
    # At 20 deg off axis, |w| = 1: t = 10 cos20 - sqrt(25 - 100 sin^2 20).
    s, c = math.sin(math.radians(20)), math.cos(math.radians(20))
    want = 10 * c - math.sqrt(25 - 100 * s * s)
    assert collision_time(d, _unit(20.0), r) == pytest.approx(want)


def test_moving_obstacle_shifts_the_apex_to_its_velocity():
    # Obstacle velocity (0, 1): AUV velocity (1, 1) is relative (1, 0), straight at it.
    d, r, v_o = np.array([10.0, 0.0]), np.array(5.0), np.array([0.0, 1.0])
    assert collision_time(d, np.array([1.0, 1.0]) - v_o, r) == pytest.approx(5.0)
    # The AUV velocity (1, 0) is relative (1, -1), 45 deg off the axis: outside the 30 deg cone.
    assert collision_time(d, np.array([1.0, 0.0]) - v_o, r) == np.inf


def test_inside_the_radius_only_closing_velocities_are_forbidden():
    d, r = np.array([1.0, 0.0]), np.array(2.0)
    assert collision_time(d, np.array([0.5, 0.3]), r) == 0.0
    assert collision_time(d, np.array([-0.5, 0.3]), r) == np.inf
    assert collision_time(d, np.array([0.0, 1.0]), r) == np.inf


def test_truncation_by_the_horizon():
    # 10 m ahead, radius 1 m, straight at it at 1 m/s: contact at 9 s. Inside an 8 s horizon's
    # cone? No: free. With a 10 s horizon: blocked.
    obs = observation(target=(0.0, 30.0), obstacles=[(0.0, 10.0)])
    for horizon, blocked in ((8.0, False), (10.0, True)):
        p = VoPlanner(VoConfig(horizon_s=horizon, safety=NO_WIDEN))
        p.reset(rng=np.random.default_rng(0))
        cmd = p.plan(obs)
        straight = abs(cmd.psi_c - math.pi / 2) < 1e-12 and cmd.v_c == pytest.approx(1.0)
        assert straight != blocked
        assert cmd.info["mode"] == (MODE_DEFLECT if blocked else MODE_FREE)


def test_free_preferred_velocity_is_commanded():
    p = VoPlanner()
    assert isinstance(p, Planner)
    p.reset(rng=np.random.default_rng(0))
    cmd = p.plan(observation(target=(5.0, 30.0), obstacles=[(-10.0, 0.0)]))
    assert cmd.psi_c == pytest.approx(math.atan2(30.0, 5.0))
    assert cmd.v_c == pytest.approx(PARAMS.cruise_speed)
    assert cmd.info["mode"] == MODE_FREE


def test_head_on_goes_to_starboard_and_leaves_every_cone():
    # Obstacle dead ahead on a reciprocal course, target behind it: a symmetric conflict.
    cfg = VoConfig(safety=NO_WIDEN)
    p = VoPlanner(cfg)
    p.reset(rng=np.random.default_rng(0))
    obs = observation(target=(0.0, 30.0), obstacles=[(0.0, 8.0)], velocities=[(0.0, -1.0)])
    cmd = p.plan(obs)
    assert cmd.info["mode"] == MODE_DEFLECT
    assert cmd.psi_c < math.pi / 2  # clockwise of +y: starboard
    v = cmd.v_c * np.array([math.cos(cmd.psi_c), math.sin(cmd.psi_c)])
    t = collision_time(np.array([0.0, 8.0]), v - np.array([0.0, -1.0]), np.array(1.0))
    assert t > cfg.horizon_s
    # The mirror-image port velocity exists and is equally close: the tie-break decided.
    mirror = math.pi - cmd.psi_c
    vm = cmd.v_c * np.array([math.cos(mirror), math.sin(mirror)])
    assert collision_time(np.array([0.0, 8.0]), vm - np.array([0.0, -1.0]), np.array(1.0)) > 8.0


def test_uncertainty_widens_the_cone():
    cfg = SafetyRadiusConfig(margin=0.5, uncertainty="sqrt", sqrt_scale=2.0)
    cov = np.array([[[0.5, 0.0], [0.0, 0.5]]])
    assert cfg.radius(np.array([1.0]), cov) == pytest.approx([1.5 + 2.0 * 1.0])
    none = SafetyRadiusConfig(margin=0.5, uncertainty="none")
    assert none.radius(np.array([1.0]), cov) == pytest.approx([1.5])
    # Per prediction step: shape (M, N + 1).
    assert cfg.radius(np.ones(2), np.zeros((2, 4, 2, 2))).shape == (2, 4)


def test_boxed_in_takes_the_latest_collision():
    # A ring of obstacles closing in: even stopping (free among still obstacles) collides.
    ang = np.linspace(0, 2 * math.pi, 12, False)
    ring = 3 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    p = VoPlanner(VoConfig(safety=NO_WIDEN))
    p.reset(rng=np.random.default_rng(0))
    cmd = p.plan(observation(obstacles=ring, velocities=-0.5 * ring / 3, radii=np.full(12, 1.5)))
    assert cmd.info["mode"] == MODE_BLOCKED
    assert np.isfinite(cmd.psi_c) and np.isfinite(cmd.v_c)


def test_candidates_respect_the_one_step_window():
    p = VoPlanner(VoConfig(n_headings=9, n_speeds=4))
    obs = observation()
    cand = p.candidates(obs, psi_pref=-math.pi / 2, v_pref=1.0)
    half = PARAMS.max_yaw_rate * obs.dt
    assert np.all(np.abs(cand[:, 0] - math.pi / 2) <= half + 1e-12)
    assert np.all((cand[:, 1] >= 0) & (cand[:, 1] <= PARAMS.max_speed))


@pytest.mark.parametrize(
    "field,value",
    [("horizon_s", 0.0), ("n_headings", 2), ("tie_tol", -1.0), ("nope", 1), ("n_headings", True),
     ("n_speeds", 2.5), ("safety", {"margin": 1e9})],
)  # fmt: skip
def test_config_is_validated(field, value):
    with pytest.raises(ValidationError):
        VoConfig.model_validate({field: value})


def test_a_partial_safety_setting_keeps_the_other_documented_defaults():
    cfg = VoConfig.model_validate({"safety": {"uncertainty": "none"}})
    assert cfg.safety.margin == VoConfig().safety.margin
    assert cfg.safety.uncertainty == "none"


def _in_vo(d, w, radius, tau):
    """Fiorini and Shiller's truncated velocity obstacle, by its definition: the relative
    motion ``d - w t`` comes within ``radius`` for some ``t`` in ``[0, tau]`` (closest approach
    of the segment, written out)."""
    ww = float(w @ w)
    t_star = 0.0 if ww == 0.0 else min(max(float(d @ w) / ww, 0.0), tau)
    return float(np.hypot(*(d - w * t_star))) < radius


@pytest.mark.parametrize("case", range(6))
def test_choice_matches_the_velocity_obstacle_by_definition(case):
    # Random encounters: the planner's command is, among its own candidates, the one nearest
    # the preferred velocity outside every truncated cone as the definition gives them.
    rng = np.random.default_rng(case)
    m = 3
    pos = rng.uniform([-8, 2], [8, 14], (m, 2))
    vel = rng.uniform(-1.0, 1.0, (m, 2))
    cfg = VoConfig(safety=NO_WIDEN)
    p = VoPlanner(cfg)
    p.reset(rng=np.random.default_rng(0))
    obs = observation(target=(0.0, 30.0), obstacles=pos, velocities=vel)
    cmd = p.plan(obs)
    psi_pref = math.atan2(30.0, 0.0)
    cand = p.candidates(obs, psi_pref, 1.0)
    pref = np.array([math.cos(psi_pref), math.sin(psi_pref)])
    free, dist = [], []
    for h, v in cand:
        u = v * np.array([math.cos(h), math.sin(h)])
        free.append(not any(_in_vo(pos[i], u - vel[i], 1.0, cfg.horizon_s) for i in range(m)))
        dist.append(float(np.hypot(*(u - pref))))
    free, dist = np.array(free), np.array(dist)
    if not free.any():
        assert cmd.info["mode"] == MODE_BLOCKED
        return
    best = dist[free].min()
    chosen = np.flatnonzero(free & (dist <= best + cfg.tie_tol))
    got = [(h, v) for h, v in cand[chosen]]
    assert any(
        math.isclose(cmd.psi_c, h, abs_tol=1e-12) and math.isclose(cmd.v_c, v, abs_tol=1e-12)
        for h, v in got
    )

"""The dynamic window: its bounds, the candidates' rollouts, and cases with a known best."""

import math

import numpy as np
import pytest
from pydantic import ValidationError

from tests.planners.fakes import DT, PARAMS, observation
from toolkit.ops import NUMPY
from toolkit.planners.dwa import (
    MODE_ADMISSIBLE,
    MODE_BLOCKED,
    DwaConfig,
    DwaPlanner,
    dynamic_window,
)
from toolkit.vehicle import VehicleState, rollout

NO_WIDEN = {"margin": 0.0, "uncertainty": "none"}


def test_window_bounds_are_the_one_step_reach():
    s = VehicleState(x=0.0, y=0.0, psi=0.3, v=1.0)
    (plo, phi), (vlo, vhi) = dynamic_window(s, PARAMS, DT)
    assert plo == pytest.approx(0.3 - math.radians(120) * 0.5)
    assert phi == pytest.approx(0.3 + math.radians(120) * 0.5)
    c = math.exp(-DT / PARAMS.tau_v)
    assert vlo == pytest.approx(1.0 * c)
    assert vhi == pytest.approx(1.0 * c + 2.0 * (1 - c))
    # The speed bounds are the speeds the lag reaches in one step with commands 0 and V_max.
    for v_c, want in ((0.0, vlo), (PARAMS.max_speed, vhi)):
        _, _, _, v = rollout(NUMPY, 0, 0, 0.3, 1.0, 0.3, v_c, dt=DT, n_steps=1, params=PARAMS)
        assert float(v[0]) == pytest.approx(want)
    # A speed cap below the window clips both ends.
    _, (vlo, vhi) = dynamic_window(s, PARAMS, DT, speed_cap=0.5)
    assert (vlo, vhi) == (0.5, 0.5)


def test_candidates_span_the_window():
    p = DwaPlanner(DwaConfig(n_headings=5, n_speeds=3, speed_cap=PARAMS.max_speed))
    obs = observation()
    cand = p.candidates(obs)
    (plo, phi), (vlo, vhi) = dynamic_window(obs.auv, PARAMS, DT)
    assert cand.shape == (15, 2)
    assert cand[:, 0].min() == pytest.approx(plo) and cand[:, 0].max() == pytest.approx(phi)
    assert cand[:, 1].min() == pytest.approx(vlo) and cand[:, 1].max() == pytest.approx(vhi)


def test_open_water_best_is_straight_at_the_target_at_top_speed():
    p = DwaPlanner(DwaConfig(n_headings=11, n_speeds=5))
    p.reset(rng=np.random.default_rng(0))
    cmd = p.plan(observation(target=(0.0, 30.0)))
    assert cmd.psi_c == pytest.approx(math.pi / 2)
    _, (_, vhi) = dynamic_window(observation().auv, PARAMS, DT, PARAMS.cruise_speed)
    assert cmd.v_c == pytest.approx(vhi)
    assert cmd.info["mode"] == MODE_ADMISSIBLE


def test_scores_match_the_stated_terms():
    cfg = DwaConfig(n_steps=4, safety=NO_WIDEN, clearance_cap=3.0)
    p = DwaPlanner(cfg)
    obs = observation(target=(0.0, 30.0), obstacles=[(5.0, 0.0)])
    cand = np.array([[math.pi / 2, 1.0]])
    g, clear = p.scores(obs, cand)
    # Straight up at 1 m/s: positions (0, 0.5 k); closest to (5, 0) is the first, 5.025 m.
    px, py, _, _ = rollout(NUMPY, 0, 0, math.pi / 2, 1.0, math.pi / 2, 1.0, dt=DT, n_steps=4,
                           params=PARAMS)  # fmt: skip
    want_clear = float(np.min(np.hypot(px - 5.0, py))) - 1.0
    assert clear[0] == pytest.approx(want_clear)
    w = cfg.weights
    want = w.heading * 1.0 + w.clearance * 1.0 + w.velocity * 1.0 / PARAMS.max_speed
    assert g[0] == pytest.approx(want)


def test_blocked_ahead_turns_to_the_open_side():
    # Two obstacles ahead, the left one nearer the path: the best candidate turns right
    # (starboard); mirrored, left.
    cfg = DwaConfig(safety=NO_WIDEN)
    for xs, side in (((-0.5, 3.0), -1), ((0.5, -3.0), +1)):
        p = DwaPlanner(cfg)
        p.reset(rng=np.random.default_rng(0))
        cmd = p.plan(observation(obstacles=[(xs[0], 4.0), (xs[1], 6.0)]))
        assert cmd.info["mode"] == MODE_ADMISSIBLE
        assert math.copysign(1.0, cmd.psi_c - math.pi / 2) == side
        assert cmd.info["clearance"] > 0


def test_symmetric_block_breaks_the_tie_to_starboard():
    p = DwaPlanner(DwaConfig(safety=NO_WIDEN, n_headings=21))
    p.reset(rng=np.random.default_rng(0))
    cmd = p.plan(observation(obstacles=[(0.0, 4.0)]))
    assert cmd.psi_c < math.pi / 2


def test_no_admissible_candidate_takes_the_largest_clearance():
    ang = np.linspace(0, 2 * math.pi, 8, False)
    ring = 1.8 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    p = DwaPlanner(DwaConfig(safety=NO_WIDEN))
    p.reset(rng=np.random.default_rng(0))
    obs = observation(obstacles=ring)
    cmd = p.plan(obs)
    assert cmd.info["mode"] == MODE_BLOCKED
    _, clear = p.scores(obs, p.candidates(obs))
    assert cmd.info["clearance"] == pytest.approx(clear.max())


@pytest.mark.parametrize("field,value", [("n_steps", 0), ("clearance_cap", 0.0), ("x", 1)])
def test_config_is_validated(field, value):
    with pytest.raises(ValidationError):
        DwaConfig.model_validate({field: value})

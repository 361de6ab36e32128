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
    MODE_RECOVERY,
    DwaConfig,
    DwaPlanner,
    arc_commands,
    dynamic_window,
)
from toolkit.vehicle import VehicleParams, VehicleState, rollout, rollout_sequence_numpy

NO_WIDEN = {"margin": 0.0, "uncertainty": "none"}
HOLD = {"family": "heading-hold"}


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
    p = DwaPlanner(DwaConfig(**HOLD, n_headings=5, n_speeds=3, speed_cap=PARAMS.max_speed))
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
    cfg = DwaConfig(**HOLD, n_steps=4, safety=NO_WIDEN, clearance_cap=3.0)
    p = DwaPlanner(cfg)
    obs = observation(target=(0.0, 30.0), obstacles=[(5.0, 0.0)])
    cand = np.array([[math.pi / 2, 1.0]])
    g, clear, _, _ = p.scores(obs, cand)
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
    cfg = DwaConfig(**HOLD, safety=NO_WIDEN)
    for xs, side in (((-0.5, 3.0), -1), ((0.5, -3.0), +1)):
        p = DwaPlanner(cfg)
        p.reset(rng=np.random.default_rng(0))
        cmd = p.plan(observation(obstacles=[(xs[0], 4.0), (xs[1], 6.0)]))
        assert cmd.info["mode"] == MODE_ADMISSIBLE
        assert math.copysign(1.0, cmd.psi_c - math.pi / 2) == side
        assert cmd.info["clearance"] > 0


def test_symmetric_block_breaks_the_tie_to_starboard():
    p = DwaPlanner(DwaConfig(**HOLD, safety=NO_WIDEN, n_headings=21))
    p.reset(rng=np.random.default_rng(0))
    cmd = p.plan(observation(obstacles=[(0.0, 4.0)]))
    assert cmd.psi_c < math.pi / 2


def test_no_admissible_candidate_takes_the_largest_clearance():
    ang = np.linspace(0, 2 * math.pi, 8, False)
    ring = 1.8 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    p = DwaPlanner(DwaConfig(**HOLD, safety=NO_WIDEN))
    p.reset(rng=np.random.default_rng(0))
    obs = observation(obstacles=ring)
    cmd = p.plan(obs)
    assert cmd.info["mode"] == MODE_BLOCKED
    _, clear, _, _ = p.scores(obs, p.candidates(obs))
    assert cmd.info["clearance"] == pytest.approx(clear.max())


@pytest.mark.parametrize(
    "field,value",
    [("n_steps", 0), ("clearance_cap", 0.0), ("x", 1), ("n_steps", True), ("n_steps", 3.5),
     ("family", "spin"), ("weights", {"heading": 1e300}), ("safety", {"margin": 1e9})],
)  # fmt: skip
def test_config_is_validated(field, value):
    with pytest.raises(ValidationError):
        DwaConfig.model_validate({field: value})


def test_admitted_sizes_are_bounded_in_memory():
    # issue 27: at the old bounds (361 x 51 x 200 x 20) a step needed 5.9 GB and 10.6 s.
    from toolkit.errors import from_pydantic

    with pytest.raises(ValidationError) as exc:
        DwaConfig(n_headings=361, n_speeds=51, n_steps=200, substeps=20)
    err = from_pydantic(exc.value, "--set", prefix="planner")
    assert err.field == "planner.n_headings" and "rollout samples" in err.reason
    DwaConfig(n_headings=101, n_speeds=11, n_steps=100, substeps=10)  # 1.1 M samples: admitted


def test_arc_holds_its_yaw_rate():
    omega = np.array([-0.5, 0.0, 0.3, 1.0])
    psi_c, v_c = arc_commands(1.0, omega, np.ones(4), dt=DT, n_steps=16, tau_psi=PARAMS.tau_psi)
    _, _, ps, _ = rollout_sequence_numpy(0, 0, 1.0, 1.0, psi_c, v_c, dt=DT, params=PARAMS)
    # The heading turns at omega (after the first steps), half a step ahead of the ramp.
    rate = np.diff(ps, axis=0) / DT
    assert np.abs(rate[-4:] - omega[None, :]).max() < 2e-3 < np.abs(rate[0] - omega).max()
    t = DT * np.arange(1, 17)
    assert np.abs(ps.T - (1.0 + omega[:, None] * (t + DT / 2)))[:, 8:].max() < 0.03


def test_arcs_reach_further_sideways_than_held_headings():
    # Within 5 s the held-heading family reaches about 1 m sideways; arcs several metres.
    slow = VehicleParams(cruise_speed=1.0, max_speed=2.0, max_yaw_rate=math.radians(30.0))
    obs = observation(target=(0.0, 30.0), params=slow)
    reach = {}
    for fam in ("arc", "heading-hold"):
        p = DwaPlanner(DwaConfig(family=fam, n_steps=10, speed_cap=1.0))
        px, _, _, _, _ = p._rollout(obs, p.candidates(obs))
        reach[fam] = float(np.abs(px[:, -1]).max())
    assert reach["heading-hold"] < 1.5 < 3.0 < reach["arc"]


@pytest.mark.parametrize("y_obstacle,admissible", [(3.2, True), (2.2, False)])
def test_fox_admissibility_is_the_braking_distance(y_obstacle, admissible):
    # Straight ahead at 1 m/s (V_c tau_V = 1 m of braking): the arc first touches the disc
    # (radius 1) at the step ending at y = 2.5 (2 m travelled before it) or y = 1.5 (1 m).
    p = DwaPlanner(DwaConfig(safety=NO_WIDEN, n_steps=10))
    obs = observation(target=(0.0, 30.0), obstacles=[(0.0, y_obstacle)])
    _, clear, ok, _ = p.scores(obs, np.array([[0.0, 1.0]]))
    assert clear[0] < 0 and bool(ok[0]) == admissible


def test_stuck_triggers_a_recovery():
    cfg = DwaConfig(stuck_window_s=2.0, stuck_progress_m=0.5, recovery_s=1.0)
    p = DwaPlanner(cfg)
    p.reset(rng=np.random.default_rng(0))
    still = VehicleState(x=0.0, y=0.0, psi=math.pi / 2, v=0.0)
    modes = []
    for k in range(8):
        obs = observation(target=(0.0, 30.0), auv=still)
        obs = type(obs)(**{**obs.__dict__, "t": k * DT})
        modes.append(p.plan(obs).info["mode"])
    assert MODE_RECOVERY in modes and modes[0] == MODE_ADMISSIBLE


# --------------------------------------------------------------------------- the reference
def _fox_reference(state, goal, obstacles, radius, omegas, speeds, *, dt, n, tau_v, weights,
                   cap):  # fmt: skip
    """Fox et al.'s dynamic window as PythonRobotics writes it (``dwa_control``): unicycle arcs
    ``x += v cos(yaw) dt; yaw += omega dt`` held over the horizon for every ``(v, omega)`` of
    the window, the admissible ones scored and the best taken. Terms as in this toolkit's
    module docstring (heading after one step, clearance capped, velocity; admissible iff the
    path length before the first contact exceeds the braking distance ``v tau_V``); ties to the
    smallest (most clockwise) yaw rate."""
    best, choice = -math.inf, None
    for w in omegas:
        for v in speeds:
            x, y, yaw = state
            travelled, dist, clear = 0.0, math.inf, math.inf
            heading = None
            for k in range(n):
                yaw += w * dt  # PythonRobotics' motion(): yaw first, then the position
                x, y = x + v * math.cos(yaw) * dt, y + v * math.sin(yaw) * dt
                c = min(math.hypot(x - ox, y - oy) - radius for ox, oy in obstacles)
                if c <= 0 and dist == math.inf:
                    dist = travelled
                travelled += v * dt
                clear = min(clear, c)
                if k == 0:
                    theta = math.atan2(goal[1] - y, goal[0] - x) - yaw
                    heading = 1 - abs(math.remainder(theta, 2 * math.pi)) / math.pi
            if not dist > v * tau_v:
                continue
            g = (weights[0] * heading + weights[1] * min(clear, cap) / cap
                 + weights[2] * v / 2.0)  # fmt: skip
            if g > best + 1e-9:
                best, choice = g, (w, v)
    return choice


@pytest.mark.parametrize("case", range(8))
def test_arc_choice_matches_the_reference_without_lags(case):
    # With (almost) no lags the Eq. (1) vehicle is PythonRobotics' unicycle: the same window
    # grid, the same static field, the same choice (to one grid step of yaw rate).
    rng = np.random.default_rng(100 + case)
    fast = VehicleParams(cruise_speed=1.0, max_speed=2.0, tau_v=0.02, tau_psi=0.02,
                         max_yaw_rate=math.radians(120.0))  # fmt: skip
    obstacles = [tuple(rng.uniform([-4, 3], [4, 9])) for _ in range(3)]
    cfg = DwaConfig(safety=NO_WIDEN, n_steps=12, n_headings=13, n_speeds=3, recovery_s=0.0)
    p = DwaPlanner(cfg)
    p.reset(rng=np.random.default_rng(0))
    obs = observation(target=(0.0, 30.0), obstacles=obstacles, params=fast)
    cmd = p.plan(obs)
    cand = p.candidates(obs)
    omegas, speeds = np.unique(cand[:, 0]), np.unique(cand[:, 1])
    w = cfg.weights
    want = _fox_reference((0.0, 0.0, math.pi / 2), (0.0, 30.0), obstacles, 1.0, omegas, speeds,
                          dt=DT, n=12, tau_v=fast.tau_v, weights=(w.heading, w.clearance,
                          w.velocity), cap=cfg.clearance_cap)  # fmt: skip
    assert want is not None
    step = omegas[1] - omegas[0]
    assert abs(cmd.info["yaw_rate"] - want[0]) <= step + 1e-9
    assert cmd.v_c == pytest.approx(want[1])


def _episode(config: DwaConfig):
    from toolkit.scenarios import make
    from toolkit.simulation import run_episode
    from toolkit.tracking import TrackerConfig

    ep = run_episode(
        make("static-three-discs"), DwaPlanner(config),
        tracker_config=TrackerConfig.model_validate({"model": "imm-igauss"}),
    )  # fmt: skip
    return ep.metrics


def test_three_static_discs_stop_heading_hold_but_not_the_arcs():
    # The earlier DWA (held headings, its tuned weights) stops for good in front of the cup;
    # the arcs with the stuck recovery reach the target without touching a disc.
    old = DwaConfig(
        family="heading-hold", n_steps=10, clearance_cap=5.1,
        weights={"heading": 4.8, "clearance": 0.09, "velocity": 0.56}, safety={"margin": 1.8},
    )  # fmt: skip
    before = _episode(old)
    assert not before.captured
    after = _episode(DwaConfig())
    assert after.captured and not after.collision

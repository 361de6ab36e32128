"""SB-MPC: the cost of Johansen et al. on hand-computed cases, and the behaviour it picks."""

import math

import numpy as np
import pytest
from pydantic import ValidationError

from tests.planners.fakes import observation
from toolkit.planners.sbmpc import SbmpcConfig, SbmpcPlanner, behaviour_costs

NO_WIDEN = {"margin": 0.0, "uncertainty": "none"}


def test_cost_without_obstacles_is_deviation_plus_change():
    cfg = SbmpcConfig()
    chi = np.array([-0.5, 0.0, 0.5])
    factor = np.array([1.0, 0.5, 1.0])
    z = np.zeros((3, 4, 2))
    h, risk = behaviour_costs(
        cfg, chi=chi, factor=factor, auv_xy=z, auv_vel=z, obstacles=np.zeros((0, 4, 2)),
        obstacle_vel=np.zeros((0, 4, 2)), radii=np.zeros((0, 4)), dt=0.5, last=(0.0, 1.0),
    )  # fmt: skip
    assert np.all(risk == 0)
    want = [
        cfg.k_chi_starboard * 0.25 + cfg.k_dchi_starboard * 0.25,
        cfg.k_p * 0.5 + cfg.k_dp * 0.5,
        cfg.k_chi_port * 0.25 + cfg.k_dchi_port * 0.25,
    ]
    assert h == pytest.approx(want)


def test_collision_risk_term_by_hand():
    cfg = SbmpcConfig(p=1.0, q=4.0, k_coll=0.5, close_distance=5.0)
    # One behaviour, one obstacle; AUV at (0, k) moving +y at 1 m/s; obstacle at (2, k) still.
    n, dt = 3, 0.5
    t = dt * np.arange(1, n + 1)
    auv = np.stack([np.zeros(n), t], axis=-1)[None]
    vel = np.tile([0.0, 1.0], (1, n, 1))
    obst = np.stack([np.full(n, 2.0), t], axis=-1)[None]
    radii = np.full((1, n), 1.0)
    h, risk = behaviour_costs(
        cfg, chi=np.zeros(1), factor=np.ones(1), auv_xy=auv, auv_vel=vel, obstacles=obst,
        obstacle_vel=np.zeros((1, n, 2)), radii=radii, dt=dt, last=(0.0, 1.0),
    )  # fmt: skip
    # C = 0.5 * 1^2; R(t) = (1/2)^4 / t, largest at t = 0.5: 0.0625 / 0.5 = 0.125.
    assert risk[0] == pytest.approx(0.5 * 0.125)
    assert h[0] == pytest.approx(risk[0])
    # Beyond d_close the risk vanishes.
    far = SbmpcConfig(close_distance=0.5)
    _, risk = behaviour_costs(
        far, chi=np.zeros(1), factor=np.ones(1), auv_xy=auv, auv_vel=vel, obstacles=obst,
        obstacle_vel=np.zeros((1, n, 2)), radii=radii, dt=dt, last=(0.0, 1.0),
    )  # fmt: skip
    assert risk[0] == 0.0


def test_open_water_keeps_the_nominal_behaviour():
    p = SbmpcPlanner()
    p.reset(rng=np.random.default_rng(0))
    cmd = p.plan(observation(target=(3.0, 30.0)))
    assert cmd.info["course_offset"] == 0.0 and cmd.info["speed_factor"] == 1.0
    assert cmd.psi_c == pytest.approx(math.atan2(30.0, 3.0))
    assert cmd.v_c == pytest.approx(1.0)


def test_head_on_turns_to_starboard():
    cfg = SbmpcConfig(k_chi_port=1.3, k_dchi_port=0.9, safety=NO_WIDEN)  # symmetric weights
    p = SbmpcPlanner(cfg)
    p.reset(rng=np.random.default_rng(0))
    cmd = p.plan(observation(obstacles=[(0.0, 6.0)], velocities=[(0.0, -1.0)]))
    assert cmd.info["course_offset"] < 0  # clockwise of the course to the target
    assert cmd.psi_c < math.pi / 2


def test_previous_behaviour_enters_the_change_cost():
    p = SbmpcPlanner(SbmpcConfig(safety=NO_WIDEN))
    p.reset(rng=np.random.default_rng(0))
    obs = observation(obstacles=[(0.0, 6.0)], velocities=[(0.0, -1.0)])
    first = p.plan(obs)
    assert p._last == (first.info["course_offset"], first.info["speed_factor"])
    p.reset(rng=np.random.default_rng(0))
    assert p._last == (0.0, 1.0)


@pytest.mark.parametrize(
    "field,value",
    [("speed_factors", [1.5]), ("course_offsets_deg", []), ("course_offsets_deg", [200.0]),
     ("q", -1.0), ("k_coll", -0.1), ("bogus", 1)],
)  # fmt: skip
def test_config_is_validated(field, value):
    with pytest.raises(ValidationError):
        SbmpcConfig.model_validate({field: value})


@pytest.mark.parametrize("k_p,k_dp,resumes", [(2.5, 2.0, True), (0.64, 2.0, False)])
def test_a_stop_is_left_only_if_k_p_exceeds_k_dp(k_p, k_dp, resumes):
    # After a stop (P_last = 0) in open water, staying costs k_p and full speed costs k_dp:
    # with k_p < k_dp the stop is absorbing (why the documented set keeps k_p > k_dp).
    cfg = SbmpcConfig(k_p=k_p, k_dp=k_dp)
    factor = np.array([0.0, 0.5, 1.0])
    z = np.zeros((3, 4, 2))
    h, _ = behaviour_costs(
        cfg, chi=np.zeros(3), factor=factor, auv_xy=z, auv_vel=z, obstacles=np.zeros((0, 4, 2)),
        obstacle_vel=np.zeros((0, 4, 2)), radii=np.zeros((0, 4)), dt=0.5, last=(0.0, 0.0),
    )  # fmt: skip
    assert (factor[np.argmin(h)] == 1.0) == resumes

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
        cfg.k_chi * 0.25 + cfg.k_dchi_starboard * 0.25,
        cfg.k_p * 0.5 + cfg.k_dp * 0.5,
        cfg.k_chi * 0.25 + cfg.k_dchi_port * 0.25,
    ]
    assert h == pytest.approx(want)


def test_collision_risk_term_by_hand():
    cfg = SbmpcConfig(p=1.0, q=4.0, k_coll=0.5, close_distance=5.0, kappa=0.0)
    # One behaviour, one obstacle; AUV at (0, k) moving +y at 1 m/s; obstacle at (2, k) still;
    # d_safe = 4 m, so R counts (the reference counts R inside d_safe).
    n, dt = 3, 0.5
    t = dt * np.arange(1, n + 1)
    auv = np.stack([np.zeros(n), t], axis=-1)[None]
    vel = np.tile([0.0, 1.0], (1, n, 1))
    obst = np.stack([np.full(n, 2.0), t], axis=-1)[None]
    radii = np.full((1, n), 4.0)
    h, risk = behaviour_costs(
        cfg, chi=np.zeros(1), factor=np.ones(1), auv_xy=auv, auv_vel=vel, obstacles=obst,
        obstacle_vel=np.zeros((1, n, 2)), radii=radii, dt=dt, last=(0.0, 1.0),
    )  # fmt: skip
    # C = 0.5 * (1 / u_d)^2 = 0.5; R(t) = (4/2)^4 / t, largest at t = 0.5: 16 / 0.5 = 32.
    assert risk[0] == pytest.approx(0.5 * 32.0)
    assert h[0] == pytest.approx(risk[0])
    # C scales with (|dv| / u_d)^2: at twice the nominal speed a quarter.
    _, quarter = behaviour_costs(
        cfg, chi=np.zeros(1), factor=np.ones(1), auv_xy=auv, auv_vel=vel, obstacles=obst,
        obstacle_vel=np.zeros((1, n, 2)), radii=radii, dt=dt, last=(0.0, 1.0), nominal_speed=2.0,
    )  # fmt: skip
    assert quarter[0] == pytest.approx(risk[0] / 4)
    # Outside d_safe the risk vanishes.
    _, risk = behaviour_costs(
        cfg, chi=np.zeros(1), factor=np.ones(1), auv_xy=auv, auv_vel=vel, obstacles=obst,
        obstacle_vel=np.zeros((1, n, 2)), radii=np.full((1, n), 1.5), dt=dt, last=(0.0, 1.0),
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
    cfg = SbmpcConfig(k_dchi_port=0.9, kappa=0.0, lambda_=0.0, safety=NO_WIDEN)  # symmetric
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
     ("q", -1.0), ("k_coll", -0.1), ("bogus", 1), ("n_steps", True), ("n_steps", 8.5),
     ("k_coll", 1e308), ("safety", {"margin": 1e300}), ("kappa", 1e9)],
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


def test_behaviour_set_is_bounded_and_named():
    # 45 M behaviours (issue 27) took 24 GB; refused at validation, naming the field.
    from toolkit.errors import from_pydantic

    with pytest.raises(ValidationError) as exc:
        SbmpcConfig(course_offsets_deg=[0.0] * 9000, speed_factors=[1.0] * 5000)
    err = from_pydantic(exc.value, "--set", prefix="planner")
    assert "course_offsets_deg" in err.field and "exceeds" in err.reason
    with pytest.raises(ValidationError) as exc:
        SbmpcConfig(n_steps=1000, substeps=20, course_offsets_deg=[0.0] * 100)
    err = from_pydantic(exc.value, "--set", prefix="planner")
    assert err.field == "planner.n_steps" and "rollout samples" in err.reason


def test_largest_admitted_weight_picks_a_behaviour_without_warnings():
    # k_coll = 1e308 crashed ("argmin of an empty sequence"); the largest admitted value runs.
    import warnings

    p = SbmpcPlanner(SbmpcConfig(k_coll=1e6, kappa=1e6, lambda_=1e6, q=16.0))
    p.reset(rng=np.random.default_rng(0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cmd = p.plan(observation(obstacles=[(0.0, 3.0)], velocities=[(0.0, -1.0)]))
    assert math.isfinite(cmd.psi_c) and math.isfinite(cmd.v_c)


# --------------------------------------------------------------------------- the reference
def _reference_cost(cfg, p_ca, chi_ca, own_xy, own_v, obs_xy, obs_v, d_safe, d_close, dt, last):
    """NTNU colav-simulator's SBMPC.cost_func, written out scalar by scalar as the oracle, in
    this toolkit's frame (x east, y north, angles CCW; the reference is NED and clockwise: its
    ``phi >= 0`` (starboard) is ``bearing <= 0`` here, its ``psi_rel < 0`` is ``psi_rel > 0``).
    Deviations the module documents: C divided by u_d^2 (u_d = 1 here), the head-on test on
    the line of sight, a still obstacle never crossing, one d_safe (no ship lengths)."""
    h1 = 0.0
    for i in range(own_xy.shape[0]):
        t = dt * (i + 1)
        dx, dy = obs_xy[i] - own_xy[i]
        dist = math.hypot(dx, dy)
        r_ = c_ = mu = 0.0
        if dist < d_close:
            vs, vo = own_v[i], obs_v[i]
            psi_s = math.atan2(vs[1], vs[0])
            phi = math.remainder(math.atan2(dy, dx) - psi_s, 2 * math.pi)
            psi_o = math.atan2(vo[1], vo[0])
            psi_rel = math.remainder(psi_o - psi_s, 2 * math.pi)
            nvs, nvo = math.hypot(*vs), math.hypot(*vo)
            dot = float(vs @ vo)
            if dist < d_safe:
                r_ = (1 / t**cfg.p) * (d_safe / dist) ** cfg.q
                c_ = cfg.k_coll * float((vs - vo) @ (vs - vo))
            cos_ot = math.cos(math.radians(cfg.phi_ot_deg))
            ot = dot > cos_ot * nvs * nvo and nvs < nvo
            sb = phi <= 0
            los = float(vs @ np.array([dx, dy])) / dist
            ho = (nvo > 0.05 and dot < -math.cos(math.radians(cfg.phi_ho_deg)) * nvs * nvo
                  and los > math.cos(math.radians(cfg.phi_ah_deg)) * nvs)  # fmt: skip
            cr = (nvo > 0.05 and dot < math.cos(math.radians(cfg.phi_cr_deg)) * nvs * nvo
                  and sb and psi_rel > 0)  # fmt: skip
            mu = float((sb and ho) or (cr and not ot))
        h1 = max(h1, c_ * r_ + cfg.kappa * mu)
    d_chi = chi_ca - last[0]
    k_dchi = cfg.k_dchi_starboard if d_chi < 0 else cfg.k_dchi_port
    return (h1 + cfg.k_p * (1 - p_ca) + cfg.k_chi * chi_ca**2
            + cfg.k_dp * abs(last[1] - p_ca) + k_dchi * d_chi**2)  # fmt: skip


@pytest.mark.parametrize("case", range(6))
def test_costs_match_the_reference_cost_loop(case):
    # Random straight-line encounters at AUV scale, every behaviour of the reference's set.
    rng = np.random.default_rng(case)
    cfg = SbmpcConfig(close_distance=6.0)
    n, dt = 40, 0.5
    t = dt * np.arange(1, n + 1)
    chi = np.deg2rad(np.repeat(cfg.course_offsets_deg, 3))
    factor = np.tile(cfg.speed_factors, len(cfg.course_offsets_deg))
    heading = math.pi / 2 + chi
    speed = np.maximum(factor, 1e-3)
    own_v = np.stack([speed * np.cos(heading), speed * np.sin(heading)], -1)[:, None].repeat(n, 1)
    own_xy = own_v * t[None, :, None]
    m = 2
    start = rng.uniform(-15, 15, (m, 2)) + np.array([0.0, 12.0])
    ov = rng.uniform(-1.2, 1.2, (m, 2))
    obs_xy = start[:, None] + ov[:, None] * t[None, :, None]
    obs_v = np.repeat(ov[:, None], n, axis=1)
    radius = 3.0
    h, _ = behaviour_costs(
        cfg, chi=chi, factor=factor, auv_xy=own_xy, auv_vel=own_v, obstacles=obs_xy,
        obstacle_vel=obs_v, radii=np.full((m, n), radius), dt=dt, last=(0.1, 1.0),
        auv_heading=np.repeat(heading[:, None], n, axis=1),
    )  # fmt: skip
    for k in range(chi.size):
        # The reference: max over obstacles of each obstacle's cost (which includes f + g).
        want = max(
            _reference_cost(cfg, factor[k], chi[k], own_xy[k], own_v[k], obs_xy[i], obs_v[i],
                            radius, radius + cfg.close_distance, dt, (0.1, 1.0))
            for i in range(m)
        )  # fmt: skip
        assert h[k] == pytest.approx(want, rel=1e-9, abs=1e-9), k


def test_colreg_term_penalises_a_port_turn_head_on():
    # Head-on, the obstacle 20 m ahead: turning to port leaves it on the AUV's starboard (mu).
    cfg = SbmpcConfig(k_coll=0.0, lambda_=0.0)
    p = SbmpcPlanner(cfg)
    p.reset(rng=np.random.default_rng(0))
    cmd = p.plan(observation(obstacles=[(0.3, 20.0)], velocities=[(0.0, -1.0)]))
    assert cmd.info["course_offset"] <= 0.0


def test_transition_term_penalises_crossing_the_bow():
    # A crosser from starboard (the AUV gives way): without lambda the cheapest course may cut
    # ahead of it; with lambda the AUV passes astern (course to starboard or slower).
    from toolkit.planners.sbmpc import _transition

    cfg = SbmpcConfig()
    own_v = np.array([0.0, 1.0])
    rel0 = np.array([[12.0, 12.0]])
    vel0 = np.array([[-1.0, 0.0]])
    n, dt = 60, 0.5
    t = dt * np.arange(1, n + 1)
    obs = rel0[:, None] + vel0[:, None] * t[None, :, None]
    # behaviour 0: full speed ahead (reaches the crossing point first: ahead of the bow);
    # behaviour 1: half speed (passes astern).
    auv = np.stack([np.zeros((2, n)), np.array([1.3, 0.4])[:, None] * t[None]], -1)
    rel = obs[None] - auv[:, None]
    d = np.hypot(rel[..., 0], rel[..., 1])
    tau = _transition(cfg, (own_v, rel0, vel0), rel, d, np.full((1, n), 12.0),
                      np.repeat(vel0[:, None], n, axis=1))  # fmt: skip
    assert tau[:, 0].tolist() == [1.0, 0.0]

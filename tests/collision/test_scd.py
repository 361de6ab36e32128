"""SCD model (Algorithm 1): hand-computed cases for Eq. (17)-(19) and the risk flags."""

import math

import numpy as np
import pytest

from toolkit.collision import (
    RiskRadiusConfig,
    ScdConfig,
    detect,
    detection_zones,
    line_geometry,
    repulsion_direction,
    repulsion_magnitude,
    risk_radii,
)
from toolkit.vehicle import VehicleParams, VehicleState

# --- Eq. (17): risk radius variants ---------------------------------------------------------


def _cov(diag_pos, k=2):
    return np.tile(np.diag(diag_pos)[None, None], (1, k, 1, 1))


def test_trace_variant_adds_position_trace_to_safe_radius():
    cfg = RiskRadiusConfig(variant="trace", safety_margin=0.5)
    r = risk_radii(np.array([1.0]), _cov([0.1, 0.3]), cfg)
    np.testing.assert_allclose(r, [[1.9, 1.9]], rtol=0, atol=1e-15)


def test_sqrt_variant_scales_rms_position_error():
    cfg = RiskRadiusConfig(variant="sqrt", safety_margin=0.5, sqrt_scale=2.0)
    r = risk_radii(np.array([1.0]), _cov([0.1, 0.3]), cfg)
    np.testing.assert_allclose(r, 1.5 + 2.0 * math.sqrt(0.4), rtol=0, atol=1e-15)


def test_sqrt_variant_clips_a_rounding_negative_trace():
    cov = _cov([-1e-18, 0.0])
    r = risk_radii(np.array([1.0]), cov, RiskRadiusConfig(variant="sqrt", safety_margin=0.0))
    np.testing.assert_array_equal(r, 1.0)


def test_literal_variant_is_the_trace_of_the_full_covariance():
    full = np.tile(np.diag([0.1, 0.3, 1.0, 2.0])[None, None], (1, 2, 1, 1))
    pos = full[..., :2, :2]
    lit = risk_radii(np.array([1.0]), pos, RiskRadiusConfig(variant="literal"), full)
    np.testing.assert_allclose(lit, 3.4, rtol=0, atol=1e-15)
    cfg = RiskRadiusConfig(variant="literal", literal_includes_safe_radius=True, safety_margin=1)
    np.testing.assert_allclose(risk_radii(np.array([1.0]), pos, cfg, full), 5.4, atol=1e-15)


def test_literal_variant_without_full_covariance_names_the_argument():
    with pytest.raises(ValueError, match="full_cov"):
        risk_radii(np.array([1.0]), _cov([0.1, 0.1]), RiskRadiusConfig(variant="literal"))


def test_risk_radii_rejects_mismatched_shapes():
    with pytest.raises(ValueError, match="position_cov"):
        risk_radii(np.ones(2), _cov([0.1, 0.1]), RiskRadiusConfig())


def test_risk_radius_config_forbids_unknown_keys_and_negative_margin():
    with pytest.raises(ValueError, match="safety_margn"):
        RiskRadiusConfig(safety_margn=1.0)  # type: ignore[call-arg]
    with pytest.raises(ValueError, match="safety_margin"):
        RiskRadiusConfig(safety_margin=-1.0)


# --- Eq. (18): detection zones ---------------------------------------------------------------


def test_zone_of_two_disjoint_circles():
    c, r = detection_zones(np.array([[0.0, 0.0], [4.0, 0.0]]), np.array([1.0, 2.0]))
    np.testing.assert_allclose(c, [[2.5, 0.0]], atol=1e-15)
    np.testing.assert_allclose(r, [3.5], atol=1e-15)


def test_zone_direction_is_right_in_the_third_quadrant():
    # arctan(dy/dx) would point into the first quadrant here; the unit vector (atan2) does not.
    c, r = detection_zones(np.array([[0.0, 0.0], [-3.0, -4.0]]), np.array([1.0, 1.0]))
    np.testing.assert_allclose(c, [[-1.5, -2.0]], atol=1e-15)
    np.testing.assert_allclose(r, [3.5], atol=1e-15)


def test_zone_uses_r_next_minus_r_prev_on_both_axes():
    # The paper's y line has R_k - R_{k+1}; with the correction both axes shift the same way.
    c, _ = detection_zones(np.array([[0.0, 0.0], [3.0, 4.0]]), np.array([1.0, 2.0]))
    shift = (5.0 + 2.0 - 1.0) / 2.0
    np.testing.assert_allclose(c, [[0.6 * shift, 0.8 * shift]], atol=1e-15)


@pytest.mark.parametrize(("ra", "rb", "expect"), [(3.0, 1.0, 0), (1.0, 3.0, 1)])
def test_zone_of_nested_circles_is_the_larger_circle(ra, rb, expect):
    centres = np.array([[0.0, 0.0], [1.0, 0.0]])
    c, r = detection_zones(centres, np.array([ra, rb]))
    np.testing.assert_array_equal(c[0], centres[expect])
    assert r[0] == max(ra, rb)


@pytest.mark.parametrize(("ra", "rb"), [(1.0, 2.0), (2.0, 2.0), (0.0, 0.0)])
def test_zone_of_concentric_circles(ra, rb):
    centres = np.array([[1.0, -2.0], [1.0, -2.0]])
    c, r = detection_zones(centres, np.array([ra, rb]))
    np.testing.assert_array_equal(c[0], [1.0, -2.0])
    assert r[0] == max(ra, rb)
    assert np.all(np.isfinite(c))


def test_zone_is_the_smallest_circle_enclosing_both_random_circles():
    rng = np.random.default_rng(0)
    centres = rng.normal(scale=3.0, size=(500, 2, 2))
    radii = rng.uniform(0.0, 4.0, size=(500, 2))
    c, r = detection_zones(centres, radii)
    for k in range(2):
        reach = np.linalg.norm(c[:, 0] - centres[:, k], axis=-1) + radii[:, k]
        assert np.all(reach <= r[:, 0] + 1e-12)
    dist = np.linalg.norm(centres[:, 1] - centres[:, 0], axis=-1)
    smallest = np.maximum(np.maximum(radii[:, 0], radii[:, 1]), (dist + radii.sum(axis=1)) / 2)
    np.testing.assert_allclose(r[:, 0], smallest, rtol=0, atol=1e-12)


def test_zones_are_vectorised_over_obstacles_and_steps():
    rng = np.random.default_rng(1)
    centres, radii = rng.normal(size=(3, 6, 2)), rng.uniform(0.5, 2.0, (3, 6))
    c, r = detection_zones(centres, radii)
    assert c.shape == (3, 5, 2) and r.shape == (3, 5)
    c1, r1 = detection_zones(centres[2, 3:5], radii[2, 3:5])
    np.testing.assert_array_equal(c[2, 3], c1[0])
    assert r[2, 3] == r1[0]


# --- the trajectory line and Eq. (19) --------------------------------------------------------


def test_line_geometry_distance_and_side():
    d, cross = line_geometry(np.array([[3.0, 5.0], [-2.0, 1.0]]), np.zeros(2), math.pi / 2)
    np.testing.assert_allclose(d, [3.0, 2.0], atol=1e-15)
    assert cross[0] < 0 < cross[1]  # heading north: east is starboard (negative cross)


@pytest.mark.parametrize(
    ("d", "radius", "expect"),
    [
        (1.0, 2.0, (1.0 - 0.5) / 1.0),
        (0.5, 2.0, (2.0 - 0.5) / 0.25),
        (2.0, 2.0, 0.0),
        (3.0, 2.0, 0.0),
        (0.0, 2.0, (4.0 - 0.5) / 0.0625),  # floored at d_min = 0.25
        (0.1, 0.2, 0.0),  # floor above R: zero, never negative
    ],
)
def test_repulsion_magnitude_eq19_with_floor(d, radius, expect):
    got = repulsion_magnitude(np.array(d), np.array(radius), d_min=0.25)
    assert got == pytest.approx(expect, rel=1e-14, abs=0.0)


def test_repulsion_magnitude_rejects_nonpositive_floor():
    with pytest.raises(ValueError, match="d_min"):
        repulsion_magnitude(np.array(1.0), np.array(2.0), d_min=0.0)


def test_repulsion_points_away_from_the_centre_and_breaks_ties_to_starboard():
    heading = math.pi / 2  # north; starboard is +x
    unit, side = repulsion_direction(np.array([0.7, -0.7, 0.0]), heading)
    np.testing.assert_allclose(unit, [[1, 0], [-1, 0], [1, 0]], atol=1e-15)
    np.testing.assert_array_equal(side, [1, -1, 1])
    unit, _ = repulsion_direction(np.array([0.0]), heading, tie_break="port")
    np.testing.assert_allclose(unit, [[-1, 0]], atol=1e-15)
    with pytest.raises(ValueError, match="tie_break"):
        repulsion_direction(np.array([0.0]), heading, tie_break="left")  # type: ignore[arg-type]


# --- Algorithm 1 end to end ------------------------------------------------------------------

PARAMS = VehicleParams()
AUV = VehicleState(x=0.0, y=0.0, psi=math.pi / 2, v=1.0)
DT, N = 0.5, 5


def _head_on(x_offset=0.0, vy=-0.4, y0=3.0, m_cov=0.0):
    t = np.arange(N + 1) * DT
    pos = np.stack([np.full(N + 1, x_offset), y0 + vy * t], axis=-1)[None]
    cov = np.zeros((1, N + 1, 2, 2)) + m_cov * np.eye(2)
    return pos, cov


def test_collinear_head_on_obstacle_is_flagged_and_pushes_to_starboard():
    pos, cov = _head_on()
    cfg = ScdConfig(risk_radius=RiskRadiusConfig(variant="trace", safety_margin=1.0))
    res = detect(AUV, PARAMS, DT, pos, cov, np.array([1.0]), cfg)
    # AUV at (0, 0.5 j); obstacle at (0, 3 - 0.2 j); gap 3 - 0.7 j <= R = 2 from j = 2.
    np.testing.assert_allclose(res.auv_positions[:, 1], 0.5 * np.arange(N + 1), atol=1e-14)
    np.testing.assert_array_equal(res.risk[0], [False, True, True, True, True])
    assert res.flagged[0] and res.first_risk_step[0] == 2 and res.any_risk
    # Zone 2 encloses (0, 2.8) and (0, 2.6), both R = 2: centre (0, 2.7), radius 2.1.
    np.testing.assert_allclose(res.zone_centres[0, 1], [0.0, 2.7], atol=1e-14)
    assert res.zone_radii[0, 1] == pytest.approx(2.1)
    assert res.zone_distance[0, 1] == pytest.approx(0.0, abs=1e-14)
    mag = (1 / 0.25 - 1 / 2.1) / 0.25**2
    np.testing.assert_allclose(res.repulsion[0], [mag, 0.0], rtol=1e-12, atol=1e-12)


def test_port_tie_break_mirrors_the_collinear_repulsion():
    pos, cov = _head_on()
    cfg = ScdConfig(risk_radius=RiskRadiusConfig(variant="trace"), tie_break="port")
    res = detect(AUV, PARAMS, DT, pos, cov, np.array([1.0]), cfg)
    assert res.repulsion[0, 0] < 0 and res.repulsion[0, 1] == pytest.approx(0.0, abs=1e-9)


def test_offset_obstacle_pushes_away_with_eq19_magnitude():
    pos, cov = _head_on(x_offset=-0.5)  # to port of the AUV's line
    cfg = ScdConfig(risk_radius=RiskRadiusConfig(variant="trace"))
    res = detect(AUV, PARAMS, DT, pos, cov, np.array([1.0]), cfg)
    j = res.first_risk_step[0] - 1
    assert res.zone_distance[0, j] == pytest.approx(0.5)
    r = res.zone_radii[0, j]
    np.testing.assert_allclose(res.repulsion[0], [(2 - 1 / r) / 0.25, 0.0], atol=1e-12)
    assert res.zone_side[0, j] == 1.0


def test_risk_radius_config_changes_the_flags():
    pos, cov = _head_on(y0=5.0, m_cov=0.5)
    small = ScdConfig(risk_radius=RiskRadiusConfig(variant="sqrt", sqrt_scale=0.0))
    big = ScdConfig(risk_radius=RiskRadiusConfig(variant="trace"))
    r_small = detect(AUV, PARAMS, DT, pos, cov, np.array([1.0]), small)
    r_big = detect(AUV, PARAMS, DT, pos, cov, np.array([1.0]), big)
    np.testing.assert_allclose(r_small.radii, 2.0)
    np.testing.assert_allclose(r_big.radii, 3.0)  # 2 + tr(0.5 I)
    assert r_big.risk.sum() > r_small.risk.sum()


def test_zone_steps_all_sums_the_flagged_zones():
    pos, cov = _head_on(x_offset=-0.5)
    first = detect(AUV, PARAMS, DT, pos, cov, np.array([1.0]), ScdConfig(zone_steps="first"))
    every = detect(AUV, PARAMS, DT, pos, cov, np.array([1.0]), ScdConfig(zone_steps="all"))
    expect = (
        every.repulsion_magnitude[0, every.risk[0]][:, None]
        * every.repulsion_unit[0, every.risk[0]]
    ).sum(0)
    np.testing.assert_allclose(every.repulsion[0], expect, atol=1e-12)
    assert np.linalg.norm(every.repulsion[0]) > np.linalg.norm(first.repulsion[0])


def test_repulsion_radius_risk_uses_r_ij():
    pos, cov = _head_on(x_offset=-1.9)
    zone = detect(AUV, PARAMS, DT, pos, cov, np.array([1.0]), ScdConfig())
    risk = detect(AUV, PARAMS, DT, pos, cov, np.array([1.0]), ScdConfig(repulsion_radius="risk"))
    j = zone.first_risk_step[0] - 1
    d = zone.zone_distance[0, j]
    assert zone.repulsion_magnitude[0, j] == pytest.approx(
        (1 / d - 1 / zone.zone_radii[0, j]) / d**2
    )
    assert risk.repulsion_magnitude[0, j] == pytest.approx(
        (1 / d - 1 / risk.radii[0, j + 1]) / d**2
    )


def test_far_obstacles_are_not_flagged_and_do_not_repel():
    pos, cov = _head_on(x_offset=10.0)
    res = detect(AUV, PARAMS, DT, pos, cov, np.array([1.0]), ScdConfig())
    assert not res.any_risk and res.first_risk_step[0] == 0
    np.testing.assert_array_equal(res.repulsion, 0.0)


def test_nominal_command_sets_the_prediction_and_the_line():
    pos, cov = _head_on(x_offset=10.0)
    res = detect(AUV, PARAMS, DT, pos, cov, np.array([1.0]), ScdConfig(), command=(0.0, 1.5))
    assert res.line_heading == 0.0 and res.nominal_command == (0.0, 1.5)
    assert res.auv_positions[-1, 0] > 0.0  # turned toward +x


def test_detect_is_vectorised_over_obstacles():
    rng = np.random.default_rng(4)
    t = np.arange(N + 1) * DT
    p0 = rng.uniform(-3, 3, (4, 2)) + np.array([0.0, 3.0])
    vel = rng.normal(scale=0.5, size=(4, 2))
    pos = p0[:, None] + vel[:, None] * t[None, :, None]
    cov = np.zeros((4, N + 1, 2, 2)) + 0.05 * np.eye(2)
    res = detect(AUV, PARAMS, DT, pos, cov, np.ones(4), ScdConfig())
    for i in range(4):
        one = detect(AUV, PARAMS, DT, pos[i : i + 1], cov[i : i + 1], np.ones(1), ScdConfig())
        np.testing.assert_array_equal(res.risk[i], one.risk[0])
        np.testing.assert_allclose(res.repulsion[i], one.repulsion[0], rtol=0, atol=1e-15)


def test_detect_without_obstacles():
    res = detect(
        AUV,
        PARAMS,
        DT,
        np.zeros((0, N + 1, 2)),
        np.zeros((0, N + 1, 2, 2)),
        np.zeros(0),
        ScdConfig(),
    )
    assert not res.any_risk and res.repulsion.shape == (0, 2) and res.n_steps == N


@pytest.mark.parametrize(
    ("pos_shape", "cov_shape", "r_shape", "name"),
    [
        ((1, 6), (1, 6, 2, 2), (1,), "obstacle_positions"),
        ((1, 1, 2), (1, 1, 2, 2), (1,), "obstacle_positions"),
        ((1, 6, 2), (1, 5, 2, 2), (1,), "obstacle_position_cov"),
        ((1, 6, 2), (1, 6, 2, 2), (2,), "safety_radii"),
    ],
)
def test_detect_names_the_bad_argument(pos_shape, cov_shape, r_shape, name):
    with pytest.raises(ValueError, match=name):
        detect(
            AUV, PARAMS, DT, np.zeros(pos_shape), np.zeros(cov_shape), np.ones(r_shape), ScdConfig()
        )

"""Obstacle path noise (a random walk on the true path), TAPF's projection speed, lateral offset."""

import numpy as np
import pytest

from studies.episodes import simulate
from toolkit.planners.tapf import force_share, projection_speed_factor
from toolkit.scenarios import make


def test_path_noise_moves_the_true_obstacle_reproducibly():
    over = {"obstacle_path_noise": 0.1, "sensor.noise_std": 0.0}
    a, _ = simulate("paper-s5", planner="tapf", scenario_overrides=over, seed=3)
    b, _ = simulate("paper-s5", planner="tapf", scenario_overrides=over, seed=3)
    c, _ = simulate("paper-s5", planner="tapf", seed=3)
    assert a.rows["obs0_x"] == b.rows["obs0_x"]
    dx = np.asarray(a.rows["obs0_x"]) - np.asarray(c.rows["obs0_x"][: len(a.rows["obs0_x"])])
    assert dx[0] == 0.0 and np.max(np.abs(dx)) > 0.1
    # The sensor is noiseless: it measures the walked path exactly.
    assert a.rows["obs0_meas_x"] == a.rows["obs0_x"]
    # Steps of the walk have variance q dt per axis.
    steps = np.diff(dx)
    assert np.var(steps) == pytest.approx(0.1 * 0.5, rel=0.6)


def test_zero_path_noise_changes_nothing():
    a, _ = simulate("paper-s5-noisy", planner="tapf", seed=1)
    b, _ = simulate(
        "paper-s5-noisy", planner="tapf", scenario_overrides={"obstacle_path_noise": 0.0}, seed=1
    )
    assert a.rows["auv_x"] == b.rows["auv_x"]


def test_path_noise_must_be_non_negative():
    with pytest.raises(ValueError, match="obstacle_path_noise"):
        make("paper-s5", {"obstacle_path_noise": -1.0})


def test_projection_speed_factor():
    att = np.array([0.0, 1.0])
    assert projection_speed_factor(att, att) == 1.0
    assert projection_speed_factor(np.array([0.0, 0.0]), att) == 0.0
    assert projection_speed_factor(np.array([1.0, -0.5]), att) == 0.0
    assert projection_speed_factor(np.array([3.0, 0.25]), att) == 0.25
    assert projection_speed_factor(att, np.zeros(2)) == 1.0


def test_force_share_is_the_net_force_along_the_attraction():
    att = np.array([0.0, 2.0])
    assert force_share(att, att) == 1.0
    assert force_share(np.array([5.0, 0.0]), att) == 0.0  # repulsion cancels it exactly
    assert force_share(np.array([0.0, -1.0]), att) == -0.5
    assert force_share(att, np.zeros(2)) == 1.0


def test_local_minimum_is_reached_in_the_collinear_scenario():
    """Scenario 2: at constant speed TAPF reaches the point where the repulsion cancels the
    attraction (the net force reverses), then the obstacle runs it over; SCD-SAPF reports no
    force, so the metric is null. (With the linear attraction 20 m out dwarfing the repulsion,
    it never gets there.)"""
    unit = {"attraction": "unit"}
    ep, m = simulate("paper-s2", planner="tapf", planner_params=unit)
    assert not m["success"] and m["local_minimum_s"] is not None
    # The zero lies between the last step with a positive share and the first without.
    share = [i["f_share"] for i in ep.infos]
    k = next(j for j, s in enumerate(share) if s <= 0.0)
    assert k > 0 and min(share[:k]) > 0.0
    assert ep.rows["t"][k - 1] < m["local_minimum_s"] <= ep.rows["t"][k]
    _, m2 = simulate("paper-s2", planner="tapf", planner_params={"attraction": "linear"})
    assert m2["local_minimum_s"] is None
    _, m3 = simulate("paper-s2", planner="scd-sapf", solver="sa")
    assert m3["local_minimum_s"] is None


def _local_minimum(share, clear_at=None, captured_at=None):
    from toolkit.metrics import _local_minimum as lm

    step_t = np.arange(len(share)) * 0.5
    sub_t = np.arange(4 * len(share)) * 0.125
    clearance = np.ones((sub_t.size, 1))
    if clear_at is not None:
        clearance[sub_t >= clear_at] = -0.1
    return lm(np.asarray(share, float), step_t, sub_t, clearance, captured_at)


def test_local_minimum_is_located_between_the_bracketing_steps():
    # Zero crossing a quarter of the way from t = 1.0 (share 0.1) to t = 1.5 (share -0.3).
    assert _local_minimum([1.0, 0.5, 0.1, -0.3, -1.0]) == pytest.approx(1.125)
    assert _local_minimum([0.0, 1.0]) == 0.0  # the first sample is its own time
    assert _local_minimum([1.0, 1.0, 0.0]) == 1.0  # exactly zero at a step
    assert _local_minimum([1.0, 0.8, 0.6]) is None
    # A collision (sub-sampled) before the interpolated zero hides it; one after does not.
    assert _local_minimum([1.0, 0.5, 0.1, -0.3], clear_at=1.0) is None
    assert _local_minimum([1.0, 0.5, 0.1, -0.3], clear_at=1.25) == pytest.approx(1.125)
    assert _local_minimum([1.0, 0.5, 0.1, -0.3], captured_at=1.1) is None
    assert _local_minimum([1.0, float("nan"), -1.0]) == 1.0  # no interpolation across a NaN


def test_projection_mode_slows_tapf_near_an_obstacle():
    _, const = simulate("paper-s1", planner="tapf", planner_params={"speed_mode": "constant"})
    ep, _ = simulate(
        "paper-s1",
        planner="tapf",
        planner_params={"speed_mode": "projection", "attraction": "linear"},
    )
    assert const["max_accel_mps2"] == 0.0
    assert min(ep.rows["cmd_speed"]) < 0.5


def test_lateral_offset_is_positive_to_starboard():
    # Heading north (+y): a path bending to +x goes to starboard.
    _, m = simulate("paper-s5", planner="tapf")  # the target moves to +x
    assert m["lateral_offset_m"] > 0

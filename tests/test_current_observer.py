"""The current observer (toolkit/current_observer.py, ``current.estimate = "observer"``)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from toolkit.current_observer import CurrentObserver, ObserverNoise, matrices, water_velocity
from toolkit.planners.base import Command
from toolkit.scenarios import make
from toolkit.simulation import run_episode

CROSS = {"vehicle.plant": "eq2", "current.speed": 0.5, "current.direction_deg": 0.0}


def _straight_run(n: int, dt: float, current: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """True positions and water velocities of a weaving run at 1 m/s in a current."""
    psi = 0.6 * np.sin(0.1 * dt * np.arange(n + 1))
    water = np.stack([np.cos(psi), np.sin(psi)], axis=1)
    pos = np.zeros((n + 1, 2))
    for k in range(n):
        pos[k + 1] = pos[k] + dt * (0.5 * (water[k] + water[k + 1]) + current)
    return pos, water


def test_the_filter_is_filterpys_kalman_filter_on_the_same_inputs() -> None:
    noise = ObserverNoise(position_std=0.3, velocity_std=0.05, process_std=0.02, prior_std=0.8)
    dt = 0.5
    pos, water = _straight_run(60, dt, np.array([0.4, -0.3]))
    obs = CurrentObserver(noise, dt, np.random.default_rng(7))
    obs.start(pos[0], water[0])
    # The same navigation draws, made here from a twin generator.
    twin = np.random.default_rng(7)
    fix0 = pos[0] + twin.normal(0.0, 0.3, 2)
    w_prev = water[0] + twin.normal(0.0, 0.05, 2)
    F, Q, H, R = matrices(noise, dt)
    kf = KalmanFilter(dim_x=4, dim_z=2, dim_u=4)
    kf.F, kf.Q, kf.H, kf.R, kf.B = F, Q, H, R, np.eye(4)
    kf.x = np.concatenate([fix0, np.zeros(2)])
    kf.P = np.diag([0.09, 0.09, 0.64, 0.64])
    for k in range(1, 61):
        est = obs.step(pos[k], water[k])
        z = pos[k] + twin.normal(0.0, 0.3, 2)
        w = water[k] + twin.normal(0.0, 0.05, 2)
        kf.predict(u=np.concatenate([0.5 * dt * (w_prev + w), np.zeros(2)]))
        kf.update(z)
        w_prev = w
        np.testing.assert_allclose(obs.x, np.ravel(kf.x), rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(obs.P, kf.P, rtol=1e-9, atol=1e-14)
        np.testing.assert_allclose(est, np.ravel(kf.x)[2:], rtol=1e-10, atol=1e-12)


def test_it_finds_a_constant_current_within_its_own_uncertainty() -> None:
    dt, c = 0.5, np.array([0.5, 0.0])
    pos, water = _straight_run(80, dt, c)
    for noise in (ObserverNoise(), ObserverNoise(process_std=0.0)):
        errs = []
        for seed in range(20):
            obs = CurrentObserver(noise, dt, np.random.default_rng(seed))
            assert np.array_equal(obs.start(pos[0], water[0]), np.zeros(2))  # starts at 0
            for k in range(1, 81):
                est = obs.step(pos[k], water[k])
            sd = np.sqrt(np.diag(obs.P)[2:])
            assert np.all(sd < 0.05)
            errs.append((est - c) / sd)
        z = np.asarray(errs)
        assert np.all(np.abs(z) < 4.0)
    # With the truth's own (zero) process noise the filter is consistent: normalised errors
    # of unit variance (20 x 2 samples; the default's random walk makes it conservative).
    assert 0.5 < float(np.mean(z**2)) < 1.7


def test_noise_is_validated() -> None:
    with pytest.raises(ValueError, match="position_std"):
        ObserverNoise(position_std=0.0)
    with pytest.raises(ValueError, match="process_std"):
        ObserverNoise(process_std=-1.0)
    with pytest.raises(ValueError, match="dt"):
        matrices(ObserverNoise(), math.nan)
    with pytest.raises(ValueError):
        make("paper-s4", {**CROSS, "current.observer_position_std_m": 0.0})


def test_water_velocity_rotates_surge_and_sway() -> None:
    np.testing.assert_allclose(water_velocity(math.pi / 2, 1.0, 0.5), [-0.5, 1.0], atol=1e-15)


def _spy_episode(overrides: dict, seed: int = 0) -> tuple[list, object]:
    seen: list = []

    class Spy:
        name = "spy"

        def reset(self, *, rng: np.random.Generator) -> None:
            del rng

        def plan(self, obs):
            seen.append(None if obs.current is None else np.array(obs.current))
            return Command(psi_c=math.pi / 2, v_c=1.0)

    spec = make("paper-s4", {**overrides, "obstacles": [], "t_max": 30.0})
    return seen, run_episode(spec, Spy(), seed=seed)


def test_in_an_episode_the_planner_is_given_the_estimate_at_each_step() -> None:
    seen, ep = _spy_episode({**CROSS, "current.estimate": "observer"})
    assert np.array_equal(seen[0], np.zeros(2))  # the start value
    assert np.allclose(seen[-1], [0.5, 0.0], atol=0.05)  # learnt within 30 s
    np.testing.assert_array_equal(np.array(seen)[:, 0], ep.rows["current_est_x"])
    # The AUV then makes good the asked course (north) over ground despite the current.
    assert abs(ep.rows["auv_x"][-1] - ep.rows["auv_x"][20]) < 2.0
    _, ep2 = _spy_episode({**CROSS, "current.estimate": "observer"})
    assert ep2.rows == ep.rows  # seeded: bit-identical
    _, ep3 = _spy_episode({**CROSS, "current.estimate": "observer"}, seed=1)
    assert ep3.rows["current_est_x"] != ep.rows["current_est_x"]


def test_without_a_current_the_observer_runs_and_finds_none() -> None:
    seen, ep = _spy_episode({"vehicle.plant": "eq2", "current.estimate": "observer"})
    assert all(s is not None for s in seen)
    assert np.all(np.abs(seen[-1]) < 0.05)
    # The other streams are untouched: the same episode with no estimate moves the same way
    # to within the observer's small error.
    _, ref = _spy_episode({"vehicle.plant": "eq2"})
    assert abs(ep.rows["auv_y"][-1] - ref.rows["auv_y"][-1]) < 1.0


def test_under_the_eq2_plant_it_learns_a_cross_current_within_5_s() -> None:
    """docs/vehicle.md: within 0.05 m/s of a 0.5 m/s cross current from 4-5 s on (five seeds,
    a weaving run)."""

    class Weave:
        name = "weave"

        def reset(self, *, rng: np.random.Generator) -> None:
            del rng

        def plan(self, obs):
            return Command(psi_c=math.pi / 2 + 0.5 * math.sin(0.2 * obs.t), v_c=1.0)

    spec = make("paper-s4", {**CROSS, "current.estimate": "observer", "obstacles": [],
                             "t_max": 40.0})  # fmt: skip
    for seed in range(5):
        ep = run_episode(spec, Weave(), seed=seed)
        err = np.hypot(np.array(ep.rows["current_est_x"]) - 0.5, ep.rows["current_est_y"])
        late = np.array(ep.rows["t"]) >= 5.0
        assert np.all(err[late] < 0.05), seed
        assert np.any(err[~late] >= 0.05), seed  # it has to learn it: starts at 0


def test_the_study_config_pairs_three_estimates_under_the_same_current() -> None:
    """studies/configs/current-observer.toml (the counts on docs/vehicle.md)."""
    from pathlib import Path

    from studies.sweep import expand_tasks
    from studies.sweep.config import load_study

    path = Path(__file__).resolve().parents[1] / "studies" / "configs" / "current-observer.toml"
    study = load_study(path)
    names = {v.name for v in study.variants}
    for p in ("nmpc-eq2", "scd-sapf+sa", "dwa", "vo", "sbmpc"):
        assert {f"{p}@none", f"{p}@observer", f"{p}@true-mean"} <= names, p
    assert len(study.scenarios) == 11 and len(expand_tasks(study)) == 165
    for v in study.variants:
        o = v.scenario_overrides
        assert o["vehicle.plant"] == "eq2" and o["current.speed"] == 0.5, v.name
        assert o["current.direction_deg"] == 0.0


def test_under_the_eq1_plant_it_reads_the_water_velocity_from_heading_and_speed() -> None:
    over = {"current.speed": 0.3, "current.direction_deg": 45.0, "current.estimate": "observer"}
    seen, ep = _spy_episode(over)
    c = 0.3 * np.array([math.cos(math.pi / 4), math.sin(math.pi / 4)])
    assert np.allclose(seen[-1], c, atol=0.05)
    assert ep.scenario.vehicle.plant == "eq1"

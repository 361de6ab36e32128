"""The Eq. (1) fit per speed and the speed-scheduled planner model (toolkit.identification)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from toolkit.identification import (
    Schedule,
    horizon_error,
    identify_at,
    identify_eq1,
    planner_params,
    planner_schedule,
    speed_grid,
)
from toolkit.planners.base import Command, Observation
from toolkit.plant import VehicleModelSpec
from toolkit.scenarios import make
from toolkit.simulation import run_episode
from toolkit.vehicle import VehicleParams

P = VehicleParams()


def _spec(hull: str = "remus100", model: str = "scheduled") -> VehicleModelSpec:
    return VehicleModelSpec(plant="eq2", hull=hull, planner_model=model)  # type: ignore[arg-type]


def test_schedule_picks_the_nearest_node() -> None:
    ps = tuple(replace(P, tau_psi=t) for t in (3.0, 2.0, 1.0))
    s = Schedule(speeds=(0.5, 1.0, 2.0), params=ps)
    # 0.75 m/s is a tie between 0.5 and 1.0 m/s: the slower node.
    assert [s.at(u).tau_psi for u in (0.0, 0.74, 0.75, 0.76, 1.4, 1.6, 9.0)] == [
        3.0, 3.0, 3.0, 2.0, 2.0, 1.0, 1.0,
    ]  # fmt: skip
    assert s.at(math.nan).tau_psi == 2.0  # the cruise node (cruise 1 m/s)


def test_schedule_only_for_scheduled_eq2() -> None:
    assert planner_schedule(_spec(model="identified"), P) is None
    assert planner_schedule(VehicleModelSpec(plant="eq1", planner_model="scheduled"), P) is None


def test_schedule_nodes_and_cruise_node_is_the_identified_fit() -> None:
    spec = _spec()
    s = planner_schedule(spec, P)
    assert s is not None
    assert s.speeds == speed_grid(spec, P)
    assert s.speeds[0] == 0.25 and P.cruise_speed in s.speeds
    assert s.speeds[-1] == pytest.approx(0.95 * P.max_speed)  # max_speed below the thrust's
    assert s.at(P.cruise_speed) == planner_params(_spec(model="identified"), P)
    # The hull turns faster the faster it goes (rudder force ~ u^2): r_max grows, tau_psi falls.
    rates = [p.max_yaw_rate for p in s.params]
    lags = [p.tau_psi for p in s.params]
    assert rates == sorted(rates) and lags == sorted(lags, reverse=True)


def test_fossen_fit_at_half_a_metre_per_second_finds_the_rate_limited_minimum() -> None:
    # From the default start alone the fit stopped in a slow pure lag: tau_psi 15.9 s,
    # heading RMS 11.1 deg (the previous session's note).
    fit = identify_at(_spec("remus100-fossen"), P, 0.5)
    assert fit.tau_psi < 5.0
    assert math.degrees(max(fit.rms[2:])) < 5.0


def test_identify_at_is_identify_eq1_at_that_cruise_speed() -> None:
    spec = _spec(model="identified")
    assert identify_at(spec, P, 1.5) == identify_eq1(spec, replace(P, cruise_speed=1.5))
    with pytest.raises(ValueError, match="speed"):
        identify_at(spec, P, 0.0)


def test_fit_at_the_actual_speed_predicts_the_heading_better_off_cruise() -> None:
    spec = _spec(model="identified")
    single = planner_params(spec, P)  # fitted at 1 m/s
    for u in (0.5, 1.9):
        at = planner_params(spec, replace(P, cruise_speed=u))
        e_single = horizon_error(spec, P, single, u)
        e_at = horizon_error(spec, P, at, u)
        assert e_at.heading_rms < 0.6 * e_single.heading_rms
    same = horizon_error(spec, P, single, 1.0)
    assert same == horizon_error(spec, P, planner_params(spec, P), 1.0)
    with pytest.raises(ValueError, match="speed"):
        horizon_error(spec, P, single, -1.0)


class _Slow:
    """Commands 0.3 m/s straight ahead and records the parameters it is shown."""

    name = "slow"

    def __init__(self) -> None:
        self.seen: list[VehicleParams] = []

    def reset(self, *, rng: np.random.Generator) -> None:
        self.seen = []

    def plan(self, obs: Observation) -> Command:
        self.seen.append(obs.vehicle)
        return Command(psi_c=obs.auv.psi, v_c=0.3)


@pytest.mark.parametrize("model", ["identified", "scheduled"])
def test_episode_feeds_the_node_of_the_current_speed(model: str) -> None:
    sc = make("paper-s4", {"vehicle.plant": "eq2", "vehicle.planner_model": model, "t_max": 8.0})
    planner = _Slow()
    run_episode(sc, planner, seed=0)
    first, last = planner.seen[0], planner.seen[-1]
    cruise = planner_params(
        sc.vehicle.model_copy(update={"planner_model": "identified"}), sc.auv.params
    )
    assert first == cruise  # starts at the cruise speed
    if model == "identified":
        assert last == cruise
    else:
        sched = planner_schedule(sc.vehicle, sc.auv.params)
        assert sched is not None
        assert last == sched.params[0]  # slowed to 0.3 m/s: the 0.25 m/s node
        assert last.max_yaw_rate < 0.5 * cruise.max_yaw_rate

"""The nonlinear MPC on the Eq. (2) dynamics (issue 26, item 2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from studies.factory import make_planner, planner_names
from toolkit.planners.nmpc_eq2 import SEARCH_SPACE, NmpcEq2Config, eq2_rates
from toolkit.plant import HULLS, CurrentSpec, Eq2Plant, VehicleModelSpec
from toolkit.scenarios import make
from toolkit.simulation import run_episode
from toolkit.vehicle import VehicleParams


@pytest.mark.parametrize("hull", sorted(HULLS))
def test_its_model_is_the_plant(hull: str) -> None:
    """The MPC's Eq. (2) rates (CasADi and float) equal the plant's own, current included."""
    import casadi as ca

    cur = CurrentSpec(speed=0.4, direction_deg=30.0)
    plant = Eq2Plant(VehicleParams(), VehicleModelSpec(plant="eq2", hull=hull), cur)
    rng = np.random.default_rng(3)
    z = ca.SX.sym("z", 6)
    a = ca.SX.sym("a", 2)
    f = ca.Function("f", [z, a], [ca.vertcat(*eq2_rates(ca, plant.hull, z, a[0], a[1], cur.mean))])
    for _ in range(20):
        s = (*rng.normal(0, 5, 2), rng.uniform(-3, 3), rng.uniform(0, 2.5), *rng.normal(0, 0.3, 2))
        thrust, rudder = rng.uniform(-5, 10), rng.uniform(-0.2, 0.2)
        want = np.array(plant.derivatives(s, thrust, rudder, 0.0))
        got_f = np.array(eq2_rates(math, plant.hull, s, thrust, rudder, cur.mean))
        got_c = np.array(f(s, [thrust, rudder])).reshape(-1)
        np.testing.assert_allclose(got_f, want, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(got_c, want, rtol=1e-12, atol=1e-12)


def test_registered_with_a_search_space() -> None:
    assert "nmpc-eq2" in planner_names()
    fields = NmpcEq2Config.model_fields
    for p in SEARCH_SPACE:
        section, _, key = p["name"].partition(".")
        assert section == "planner" and key in fields and p["low"] < p["high"]


def test_commands_the_actuators_and_captures_the_collinear_s2() -> None:
    """paper-s2 (collinear, head-on) under the Eq. 2 plant alone: every Eq. 1-model planner of
    the robustness study collided there before this planner existed."""
    spec = make("paper-s2", {"vehicle.plant": "eq2", "t_max": 40.0})
    pl, _, _ = make_planner("nmpc-eq2")
    ep = run_episode(spec, pl, seed=0)
    assert ep.metrics.success, ep.metrics
    assert ep.metrics.min_clearance_m > 0.5
    info = ep.infos[5]
    assert info["status"] == 0 and math.isfinite(info["thrust_n"])
    # The plant applied the planner's actuators, not its own controller's.
    assert ep.rows["thrust_n"][5] == pytest.approx(info["thrust_n"])


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["paper-s1", "paper-s3", "paper-s4", "paper-s5"])
def test_passes_the_paper_scenarios_under_eq2(scenario: str) -> None:
    spec = make(scenario, {"vehicle.plant": "eq2"})
    pl, _, _ = make_planner("nmpc-eq2")
    ep = run_episode(spec, pl, seed=0)
    assert ep.metrics.success, ep.metrics


def test_a_known_current_is_in_its_model() -> None:
    spec = make(
        "paper-s4",
        {"vehicle.plant": "eq2", "current.speed": 0.5, "current.direction_deg": 0.0,
         "current.estimate": "true-mean", "t_max": 40.0},
    )  # fmt: skip
    pl, _, _ = make_planner("nmpc-eq2")
    assert run_episode(spec, pl, seed=0).metrics.success


def test_the_observers_estimate_is_in_its_model() -> None:
    """The current it is given (here: the observer's estimate, ``current.estimate =
    "observer"``) is in its predictions: the predicted path is drifted by it."""
    from studies.bench.planner import observation

    base = observation(0, 10)
    plans = []
    for c in (None, np.array([0.3, -0.1])):
        obs = type(base)(**{**base.__dict__, "current": c})
        pl, _, _ = make_planner("nmpc-eq2")
        pl.reset(rng=np.random.default_rng(0))
        pl.plan(obs)
        plans.append(pl.last_plan)
    (x0, x1) = plans
    drift = x1[:2, 1] - x0[:2, 1]  # one step of 0.5 s: the same actuators to first order
    np.testing.assert_allclose(drift, [0.15, -0.05], atol=0.03)


def test_with_the_observer_it_captures_in_an_unknown_cross_current() -> None:
    """paper-s1 under the Eq. 2 plant in a 0.5 m/s cross current: with no estimate it is
    drifted past the target until time runs out (studies/configs/current-observer.toml); with
    the observer's estimate it captures."""
    spec = make(
        "paper-s1",
        {"vehicle.plant": "eq2", "current.speed": 0.5, "current.direction_deg": 0.0,
         "current.estimate": "observer"},
    )  # fmt: skip
    pl, _, _ = make_planner("nmpc-eq2")
    ep = run_episode(spec, pl, seed=0)
    assert ep.metrics.success, ep.metrics
    assert abs(ep.rows["current_est_x"][-1] - 0.5) < 0.05

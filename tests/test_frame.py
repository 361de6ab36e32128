"""One frame: planners command in the frame of the state they are shown (issue 26, item 1).

With a known current the simulator shows every planner its course and speed over ground and
reads its command as one; a planner given a known uniform current then ends where it would
without one. Before this, planners saw the water-relative heading while their commands were
read over ground: DWA and VO, whose windows are +-(max_yaw_rate dt) around the heading they
see, were turned back by the crab correction each step and never reached the target.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from studies.factory import make_planner
from toolkit.plant import crab_command
from toolkit.scenarios import make
from toolkit.simulation import over_ground, run_episode
from toolkit.vehicle import VehicleState

#: A slow-turning vehicle (8 deg/s: a +-4 deg window at dt = 0.5 s, much less than the 30 deg
#: crab angle of a 0.5 m/s cross current at 1 m/s) running to a target 20 m ahead.
BASE = {"auv.max_yaw_rate_deg_s": 8.0, "obstacles": [], "t_max": 60.0}
CROSS = {"current.speed": 0.5, "current.direction_deg": 0.0, "current.estimate": "true-mean"}


@pytest.mark.parametrize("planner", ["tapf", "vo", "dwa", "sbmpc", "scd-sapf"])
def test_known_uniform_current_ends_where_no_current_does(planner: str) -> None:
    ends = []
    for cur in ({}, CROSS):
        spec = make("paper-s4", {**BASE, **cur})
        pl, _, _ = make_planner(planner)
        ep = run_episode(spec, pl, seed=0)
        assert ep.metrics.captured, (planner, cur)
        ends.append((ep.metrics.tracking_time_s, ep.rows["auv_x"][-1], ep.rows["auv_y"][-1]))
    (t0, x0, y0), (t1, x1, y1) = ends
    assert abs(t1 - t0) <= 0.05 * t0
    assert math.hypot(x1 - x0, y1 - y0) < 1.0


def test_planners_are_shown_the_over_ground_state_with_a_known_current() -> None:
    seen = []

    class Spy:
        name = "spy"

        def reset(self, *, rng: np.random.Generator) -> None:
            del rng

        def plan(self, obs):
            from toolkit.planners.base import Command

            seen.append((obs.auv, obs.current, obs.body))
            return Command(psi_c=math.pi / 2, v_c=1.0)

    spec = make("paper-s4", {**BASE, **CROSS, "t_max": 5.0, "vehicle.plant": "eq2"})
    run_episode(spec, Spy(), seed=0)
    auv, current, body = seen[-1]
    assert np.allclose(current, [0.5, 0.0])
    # The plant crabs to make good the asked course (north) at the asked speed over ground.
    assert abs(auv.psi - math.pi / 2) < math.radians(2.0)
    assert abs(auv.v - 1.0) < 0.05
    assert body is not None and abs(body[2] - auv.psi) > math.radians(20.0)  # heading != course


def test_over_ground_and_crab_command_are_inverse() -> None:
    c = np.array([0.3, -0.2])
    psi_w, v_w = crab_command(1.0, 1.2, c, 5.0)
    g = over_ground(VehicleState(x=0.0, y=0.0, psi=psi_w, v=v_w), None, c)
    assert g.psi == pytest.approx(1.0) and g.v == pytest.approx(1.2)
    same = VehicleState(x=1.0, y=2.0, psi=0.4, v=1.0)
    assert over_ground(same, None, None) is same


@pytest.mark.parametrize("planner", ["dwa", "vo"])
def test_dwa_and_vo_capture_in_s4_under_eq2_with_a_known_cross_current(planner: str) -> None:
    """Issue 26's new-user run: both failed to capture with the current known (they captured
    with it unknown); shown the course over ground they capture with it known too."""
    for est in ("none", "true-mean"):
        spec = make(
            "paper-s4",
            {"vehicle.plant": "eq2", "current.speed": 0.5, "current.direction_deg": 0.0,
             "current.estimate": est},
        )  # fmt: skip
        pl, _, _ = make_planner(planner)
        assert run_episode(spec, pl, seed=0).metrics.captured, (planner, est)

"""The Eq. (2) plant (REMUS 100 under its controller), the current, and the Eq. (1) fit."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from toolkit.identification import Response, fit_eq1, identify_eq1
from toolkit.ops import NUMPY
from toolkit.plant import (
    REMUS100,
    CurrentSpec,
    Eq1Plant,
    Eq2Plant,
    VehicleModelSpec,
    crab_command,
)
from toolkit.scenarios import make
from toolkit.simulation import run_episode
from toolkit.vehicle import VehicleParams, VehicleState, heading_error, rollout

P = VehicleParams()
EQ2 = VehicleModelSpec(plant="eq2")


def _commands(k: int) -> tuple[float, float]:
    """A demanding command sequence: speed and heading steps both ways, over 60 s (dt 0.5 s)."""
    psi = (math.radians(90), math.radians(-45), math.radians(170), 0.3)[(k // 30) % 4]
    v = (1.5, 0.8, 2.0, 1.0)[(k // 20) % 4]
    return psi, v


def test_rk4_agrees_with_solve_ivp_over_60_s() -> None:
    """Same held actuator sequence, RK4 sub-steps vs DOP853 at tight tolerances: 1e-6."""
    current = CurrentSpec(
        speed=0.3, direction_deg=60.0, shear_per_s=0.01, amplitude=0.2, period_s=50
    )
    plant = Eq2Plant(P, EQ2, current)
    plant.reset(VehicleState(x=0.0, y=0.0, psi=0.3, v=1.0))
    dt, K = 0.5, 10
    hc = dt / K
    actuators = []
    states = [plant.body_state]
    t = 0.0
    for k in range(120):
        psi_c, v_c = _commands(k)
        # Record the actuators the controller applies: re-run its law on a copy.
        for j in range(K):
            s = plant.body_state
            thrust, rudder = plant.control(s, psi_c, v_c, hc)
            actuators.append((thrust, rudder))
            tj = t + j * hc
            for i in range(plant.spec.rk4_steps):
                h = hc / plant.spec.rk4_steps
                s = plant.rk4(s, thrust, rudder, tj + i * h, h)
            plant._s = s  # advance exactly as Eq2Plant.advance does
            states.append(s)
        t += dt
    # The same sequence through advance() gives the same states.
    plant2 = Eq2Plant(P, EQ2, current)
    plant2.reset(VehicleState(x=0.0, y=0.0, psi=0.3, v=1.0))
    t = 0.0
    for k in range(120):
        plant2.advance(*_commands(k), t, dt, K)
        t += dt
    assert np.array_equal(np.array(plant2.body_state), np.array(states[-1]))

    y = np.array(states[0], dtype=float)
    for n, (thrust, rudder) in enumerate(actuators):
        sol = solve_ivp(
            lambda tt, s, a=thrust, b=rudder: plant.derivatives(tuple(s), a, b, tt),
            (n * hc, (n + 1) * hc),
            y,
            method="DOP853",
            rtol=1e-12,
            atol=1e-12,
        )
        y = sol.y[:, -1]
    err = np.abs(y - np.array(states[-1]))
    assert err.max() < 1e-6, err
    assert states[-1][3] > 0.5  # it really moved and turned
    assert abs(states[-1][2] - states[0][2]) > 1.0


def _steady_turn(u0: float, rudder: float, hull=REMUS100) -> tuple[float, float, float]:
    from toolkit import plant as plant_mod

    saved = plant_mod.HULLS["remus100"]
    plant_mod.HULLS["remus100"] = hull
    try:
        pl = Eq2Plant(P, EQ2)
    finally:
        plant_mod.HULLS["remus100"] = saved
    s = (0.0, 0.0, 0.0, u0, 0.0, 0.0)
    thrust = -hull.X_uu * u0 * u0
    for _ in range(6000):
        s = pl.rk4(s, thrust, rudder, 0.0, 0.02)
    return s[3], s[4], s[5]


def test_steady_turn_behaviour() -> None:
    """Full rudder: a steady turn to port with outward sideslip, speed lost to the turn, and a
    radius independent of the speed (every force of the model scales with u^2)."""
    u1, v1, r1 = _steady_turn(1.0, REMUS100.max_rudder)
    u2, v2, r2 = _steady_turn(1.5, REMUS100.max_rudder)
    rad1, rad2 = math.hypot(u1, v1) / r1, math.hypot(u2, v2) / r2
    assert r1 > 0 and v1 < 0  # port turn, sideslip to starboard (outward)
    assert 0.7 < u1 < 0.95  # the turn bleeds speed
    assert rad1 == pytest.approx(rad2, rel=1e-6)
    assert 4.0 < rad1 < 8.0  # ~6 m: the REMUS 100's tight turn at 13.6 deg rudder
    # Mirror: starboard rudder gives the mirrored turn.
    u3, v3, r3 = _steady_turn(1.0, -REMUS100.max_rudder)
    assert (u3, v3, r3) == pytest.approx((u1, -v1, -r1), rel=1e-9)
    # Less rudder, wider turn.
    u4, v4, r4 = _steady_turn(1.0, 0.3 * REMUS100.max_rudder)
    assert math.hypot(u4, v4) / r4 > rad1 * 1.2


def test_tenfold_smaller_crossflow_transcription_turns_tight_regardless() -> None:
    """Why the thesis values: with Y_vv, N_rr ten times smaller the hull's steady turn barely
    depends on the rudder (docs/vehicle.md)."""
    weak = dataclasses.replace(REMUS100, Y_vv=-131.0, N_rr=-9.4)
    u1, v1, r1 = _steady_turn(1.0, weak.max_rudder, weak)
    u2, v2, r2 = _steady_turn(1.0, 0.3 * weak.max_rudder, weak)
    rad1, rad2 = math.hypot(u1, v1) / r1, math.hypot(u2, v2) / r2
    assert rad1 < 2.0 and rad2 < 2.0


def test_controller_follows_commands() -> None:
    plant = Eq2Plant(P, EQ2)
    plant.reset(VehicleState(x=0.0, y=0.0, psi=0.0, v=1.0))
    t = 0.0
    for _ in range(120):  # 60 s
        plant.advance(math.radians(60.0), 1.4, t, 0.5, 10)
        t += 0.5
    _x, _y, psi, u, _v, r = plant.body_state
    assert psi == pytest.approx(math.radians(60.0), abs=math.radians(1.0))
    assert u == pytest.approx(1.4, abs=0.01)
    assert abs(r) < 1e-3


def test_straight_run_is_steady() -> None:
    plant = Eq2Plant(P, EQ2)
    plant.reset(VehicleState(x=0.0, y=0.0, psi=0.5, v=1.0))
    step = plant.advance(0.5, 1.0, 0.0, 0.5, 10)
    assert step.state.v == pytest.approx(1.0, abs=1e-12)
    assert step.state.psi == pytest.approx(0.5, abs=1e-12)
    assert step.xy[-1] == pytest.approx([0.5 * math.cos(0.5), 0.5 * math.sin(0.5)], abs=1e-12)


def test_eq1_plant_is_the_rollout() -> None:
    """The default plant is the planners' own model, bit for bit."""
    s = VehicleState(x=1.0, y=-2.0, psi=0.4, v=0.7)
    plant = Eq1Plant(P)
    plant.reset(s)
    step = plant.advance(2.0, 1.6, 0.0, 0.5, 10)
    px, py, _ps, vv = rollout(
        NUMPY, 1.0, -2.0, 0.4, 0.7, 2.0, 1.6, dt=0.05, n_steps=10, params=P, substeps=2
    )
    assert np.array_equal(step.xy, np.stack([px, py], axis=-1))
    assert step.state.v == float(vv[-1])


def test_uniform_current_drifts_eq1_and_eq2_alike() -> None:
    cur = CurrentSpec(speed=0.4, direction_deg=90.0, amplitude=0.5, period_s=20.0)
    for plant in (Eq1Plant(P, cur), Eq2Plant(P, EQ2, cur)):
        plant.reset(VehicleState(x=0.0, y=0.0, psi=0.0, v=0.0))
        t = 0.0
        for _ in range(20):
            step = plant.advance(0.0, 0.0, t, 0.5, 10)
            t += 0.5
        expected = cur.uniform_displacement(np.array(t))
        assert step.xy[-1] == pytest.approx(expected, abs=1e-9)


def test_crab_command_makes_good_the_course() -> None:
    c = np.array([0.0, 0.5])
    psi, v = crab_command(0.0, 1.0, c, 2.0)
    over_ground = v * np.array([math.cos(psi), math.sin(psi)]) + c
    assert over_ground == pytest.approx([1.0, 0.0])
    assert crab_command(0.3, 0.0, np.zeros(2), 2.0) == (0.3, 0.0)


def test_fit_recovers_eq1_from_its_own_responses() -> None:
    true = dict(tau_v=2.5, tau_psi=1.7, rmax=0.21)
    t = np.arange(0, 30.0, 0.05)
    rs = (
        Response("speed", 1.5, 1.0, t, 1.5 - 0.5 * np.exp(-t / true["tau_v"])),
        Response("heading", 1.2, 0.0, t, 1.2 - heading_error(NUMPY, 1.2, t, 1.7, 0.21)),
        Response("heading", 0.3, 0.0, t, 0.3 - heading_error(NUMPY, 0.3, t, 1.7, 0.21)),
    )
    fit = fit_eq1(rs, 1.0)
    assert (fit.tau_v, fit.tau_psi, fit.max_yaw_rate) == pytest.approx((2.5, 1.7, 0.21), rel=1e-6)
    assert max(fit.rms) < 1e-8


def test_identified_eq1_fits_the_remus() -> None:
    fit = identify_eq1(EQ2, P)
    assert 0.5 < fit.tau_v < 5.0
    assert 0.3 < fit.tau_psi < 5.0
    assert 0.05 < fit.max_yaw_rate < 0.5  # slower than Eq. (1)'s default 30 deg/s
    assert max(fit.rms) < 0.1  # m/s or rad


def test_episode_on_eq2_records_body_velocities() -> None:
    from studies.factory import make_planner

    spec = make("paper-s4", {"vehicle.plant": "eq2", "t_max": 10.0})
    planner, _, _ = make_planner("tapf")
    ep = run_episode(spec, planner, seed=0)
    for col in ("auv_surge", "auv_sway", "auv_yaw_rate_deg_s", "thrust_n", "rudder_deg"):
        assert len(ep.rows[col]) == ep.metrics.steps
    assert max(abs(v) for v in ep.rows["auv_yaw_rate_deg_s"]) > 0.5
    assert ep.metrics.max_yaw_rate_radps < math.radians(30.0)


def test_default_plant_keeps_eq1_columns_only() -> None:
    from studies.factory import make_planner

    planner, _, _ = make_planner("tapf")
    ep = run_episode(make("paper-s4", {"t_max": 5.0}), planner, seed=0)
    assert "auv_surge" not in ep.rows and "current_x" not in ep.rows


@pytest.mark.parametrize(
    "bad", [{"vehicle.plant": "eq3"}, {"current.speed": -1.0}, {"vehicle.rk4_steps": 0}]
)
def test_bad_vehicle_and_current_fields_name_the_field(bad: dict) -> None:
    from toolkit.errors import ConfigError

    with pytest.raises(ConfigError) as exc:
        make("paper-s4", bad)
    assert next(iter(bad)).split(".")[-1] in str(exc.value)

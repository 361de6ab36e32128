"""The Eq. (1) vehicle against its analytic lag response and a high-accuracy ODE solve."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from toolkit.ops import NUMPY, casadi_ops
from toolkit.vehicle import (
    VehicleParams,
    VehicleState,
    clamp_to_fov,
    fov_heading_window,
    heading_error,
    initial_rates,
    rollout,
    step,
)


def _ode(params, psi_c, v_c):
    def f(t, s):
        _x, _y, psi, v = s
        e = np.arctan2(np.sin(psi_c - psi), np.cos(psi_c - psi))
        r = np.clip(e / params.tau_psi, -params.max_yaw_rate, params.max_yaw_rate)
        return [v * np.cos(psi), v * np.sin(psi), r, (v_c - v) / params.tau_v]

    return f


def test_speed_lag_is_exact_first_order_response():
    p = VehicleParams(tau_v=2.0, max_speed=3.0)
    t = np.arange(1, 9) * 0.5
    _, _, _, v = rollout(NUMPY, 0.0, 0.0, 0.0, 0.5, 0.0, 2.0, dt=0.5, n_steps=8, params=p)
    np.testing.assert_allclose(v, 2.0 + (0.5 - 2.0) * np.exp(-t / 2.0), rtol=0, atol=1e-14)


def test_unsaturated_heading_lag_is_exponential():
    p = VehicleParams(tau_psi=1.5, max_yaw_rate=10.0)
    t = np.linspace(0, 5, 11)
    e = heading_error(NUMPY, 0.4, t, p.tau_psi, p.max_yaw_rate)
    np.testing.assert_allclose(e, 0.4 * np.exp(-t / 1.5), atol=1e-15)


def test_saturated_heading_lag_ramps_then_decays():
    tau, r = 1.0, 0.5
    e0 = -2.0  # |e0| > r tau: ramp at -r... the error shrinks at rate r until |e| = r tau
    t1 = (abs(e0) - r * tau) / r
    assert heading_error(NUMPY, e0, 1.0, tau, r) == pytest.approx(e0 + r * 1.0)
    assert heading_error(NUMPY, e0, t1, tau, r) == pytest.approx(-r * tau)
    assert heading_error(NUMPY, e0, t1 + 2.0, tau, r) == pytest.approx(-r * tau * np.exp(-2.0))


def test_heading_error_is_wrapped_the_short_way():
    p = VehicleParams(max_yaw_rate=100.0)
    # From +170 deg to -170 deg is a 20 deg left turn, not 340 deg right.
    _, _, psi, _ = rollout(
        NUMPY, 0.0, 0.0, np.deg2rad(170), 1.0, np.deg2rad(-170), 1.0, dt=10.0, n_steps=1, params=p
    )
    assert np.rad2deg(psi[0]) == pytest.approx(190.0, abs=1e-3)


@pytest.mark.parametrize(
    "psi0,psi_c,v0,v_c", [(-1.0, 1.5, 0.5, 1.8), (3.0, -3.0, 1.0, 0.2), (0.0, 2.5, 2.0, 2.0)]
)
def test_rollout_matches_ode_solution(psi0, psi_c, v0, v_c):
    p = VehicleParams(max_yaw_rate=0.5, tau_psi=0.8, tau_v=1.2)
    ts = 0.5 * np.arange(1, 7)
    sol = solve_ivp(
        _ode(p, psi_c, v_c), [0, ts[-1]], [1.0, -2.0, psi0, v0], rtol=1e-12, atol=1e-12, t_eval=ts
    )
    px, py, ps, vv = rollout(
        NUMPY, 1.0, -2.0, psi0, v0, psi_c, v_c, dt=0.5, n_steps=6, params=p, substeps=20
    )
    np.testing.assert_allclose(px, sol.y[0], atol=1e-8)
    np.testing.assert_allclose(py, sol.y[1], atol=1e-8)
    np.testing.assert_allclose(np.unwrap(ps), np.unwrap(sol.y[2]), atol=1e-8)
    np.testing.assert_allclose(vv, sol.y[3], atol=1e-9)


def test_rollout_broadcasts_over_candidates_and_matches_casadi():
    import casadi as ca

    p = VehicleParams(max_yaw_rate=0.7)
    rng = np.random.default_rng(3)
    psi_c, v_c = rng.uniform(-3, 3, 7), rng.uniform(0, 2, 7)
    px, py, _, _ = rollout(NUMPY, 0.0, 0.0, 0.3, 1.0, psi_c, v_c, dt=0.5, n_steps=5, params=p)
    assert px.shape == (7, 5)
    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    sx, sy, _, _ = rollout(casadi_ops(), 0.0, 0.0, 0.3, 1.0, a, b, dt=0.5, n_steps=5, params=p)
    f = ca.Function("f", [a, b], [sx, sy])
    for i in range(7):
        gx, gy = f(psi_c[i], v_c[i])
        np.testing.assert_allclose(gx.full().ravel(), px[i], rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(gy.full().ravel(), py[i], rtol=1e-13, atol=1e-13)


def test_commanded_speed_is_clipped_and_rates_reported():
    p = VehicleParams(max_speed=2.0, tau_v=1.0, tau_psi=1.0, max_yaw_rate=0.3)
    s = VehicleState(x=0.0, y=0.0, psi=0.0, v=1.0)
    r, a = initial_rates(s, 1.0, 5.0, p)
    assert r == pytest.approx(0.3)
    assert a == pytest.approx(1.0)
    s2 = step(s, 0.0, 5.0, 100.0, p, substeps=50)
    assert s2.v == pytest.approx(2.0)


def test_bad_vehicle_params_raise():
    with pytest.raises(ValueError, match="tau_v"):
        VehicleParams(tau_v=0.0)
    with pytest.raises(ValueError, match="dt"):
        rollout(NUMPY, 0, 0, 0, 1, 0, 1, dt=-0.5, n_steps=2, params=VehicleParams())


def test_fov_window_and_clamp():
    lo, hi = fov_heading_window(np.zeros(2), np.array([0.0, 10.0]), np.deg2rad(120))
    assert np.rad2deg(lo) == pytest.approx(30.0)
    assert np.rad2deg(hi) == pytest.approx(150.0)
    assert clamp_to_fov(0.0, float(lo), float(hi)) == pytest.approx(float(lo))
    assert clamp_to_fov(np.pi / 2, float(lo), float(hi)) == pytest.approx(np.pi / 2)


def test_a_nan_candidate_does_not_change_the_others():
    # One NaN row must not switch the saturated-heading branch off for the rest of the batch.
    p = VehicleParams(max_yaw_rate=0.5)
    batch = rollout(
        NUMPY, 0.0, 0.0, 0.0, 1.0, np.array([np.nan, 3.0]), 1.0, dt=0.5, n_steps=3, params=p
    )
    alone = rollout(NUMPY, 0.0, 0.0, 0.0, 1.0, 3.0, 1.0, dt=0.5, n_steps=3, params=p)
    np.testing.assert_allclose(batch[0][1], alone[0], rtol=1e-14, atol=1e-14)
    assert np.all(np.isnan(batch[0][0]))

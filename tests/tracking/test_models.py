"""Discrete motion models (Appendix A) against Van Loan's method and the integral of e^{At}B."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from toolkit.tracking import models as M

from ._reference import input_integral_exact, van_loan_exact

ALPHAS = [1e-9, 1e-6, 1e-4, 1e-2, 0.1, 0.5, 1.0, 2.0, 10.0, 50.0]
DTS = [1e-3, 0.05, 0.5, 1.0, 5.0]


def _singer_continuous(alpha: float) -> tuple[np.ndarray, np.ndarray]:
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -alpha]])
    gqg = np.zeros((3, 3))
    gqg[2, 2] = 2.0 * alpha  # white-noise density 2 alpha sigma_a^2 at sigma_a^2 = 1 (A15)
    return a, gqg


def _rel(ours: np.ndarray, ref: np.ndarray) -> float:
    """Largest entrywise relative error (exact zeros must match exactly)."""
    denom = np.where(ref == 0.0, 1.0, np.abs(ref))
    return float(np.max(np.abs(ours - ref) / denom))


@pytest.mark.parametrize("dt", DTS)
def test_cv_and_ca_match_van_loan(dt: float) -> None:
    a_cv = np.array([[0.0, 1.0], [0.0, 0.0]])
    gqg_cv = np.array([[0.0, 0.0], [0.0, 1.0]])
    phi, q = van_loan_exact(a_cv, gqg_cv, dt)
    cv = M.constant_velocity(dt, 1.0)
    assert _rel(cv.phi, phi) < 1e-12 and _rel(cv.q, q) < 1e-12

    a_ca = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    gqg_ca = np.zeros((3, 3))
    gqg_ca[2, 2] = 1.0
    phi, q = van_loan_exact(a_ca, gqg_ca, dt)
    ca = M.constant_acceleration(dt, 1.0)
    assert _rel(ca.phi, phi) < 1e-12 and _rel(ca.q, q) < 1e-12


@pytest.mark.parametrize("dt", DTS)
@pytest.mark.parametrize("alpha", ALPHAS)
def test_singer_and_current_statistical_match_high_precision_van_loan(
    alpha: float, dt: float
) -> None:
    a, gqg = _singer_continuous(alpha)
    phi_ref, q_ref = van_loan_exact(a, gqg, dt)
    u_ref = input_integral_exact(a, np.array([0.0, 0.0, alpha]), dt)
    for model in (M.singer(dt, alpha), M.current_statistical(dt, alpha)):
        assert _rel(model.phi, phi_ref) < 1e-10, model.name
        assert _rel(model.q_unit, q_ref) < 1e-10, model.name
    cs = M.current_statistical(dt, alpha)
    assert cs.u is not None
    assert _rel(cs.u, u_ref) < 1e-10


@pytest.mark.parametrize("dt", [0.05, 0.5, 1.0, 5.0])
@pytest.mark.parametrize("alpha", [1e-3, 0.1, 0.5, 1.0, 2.0])
def test_singer_matches_scipy_expm_van_loan(alpha: float, dt: float) -> None:
    # The brief's reference: scipy.linalg.expm of the augmented matrix. expm is accurate
    # relative to the matrix norm, so compare normwise (the entrywise check is the test above).
    a, gqg = _singer_continuous(alpha)
    n = 3
    c = np.zeros((2 * n, 2 * n))
    c[:n, :n], c[:n, n:], c[n:, n:] = -a, gqg, a.T
    f = scipy.linalg.expm(c * dt)
    phi = f[n:, n:].T
    q = phi @ f[:n, n:]
    model = M.singer(dt, alpha)
    assert np.max(np.abs(model.phi - phi)) <= 1e-10 * np.max(np.abs(phi))
    assert np.max(np.abs(model.q_unit - q)) <= 1e-10 * np.max(np.abs(q))


@pytest.mark.parametrize(("alpha", "dt"), [(1e-4, 0.5), (0.1, 1.0), (1.0, 0.5), (3.0, 2.0)])
def test_input_matrix_matches_quadrature_of_expm(alpha: float, dt: float) -> None:
    a, _ = _singer_continuous(alpha)
    b = np.array([0.0, 0.0, alpha])
    u_ref, _ = scipy.integrate.quad_vec(
        lambda t: scipy.linalg.expm(a * t) @ b, 0.0, dt, epsabs=0, epsrel=1e-13
    )
    u = M.current_statistical(dt, alpha).u
    assert u is not None
    np.testing.assert_allclose(u, u_ref, rtol=1e-10, atol=0)


def test_paper_literal_q33_and_a22_disagree_with_van_loan() -> None:
    # The corrections are needed: A20's q33 = (1 - e^{-2aT}) / (2 a^2) and A22's first
    # column entry (1 + e^{-aT}) are not the discretisation of the model.
    alpha, dt = 0.5, 1.0
    a, gqg = _singer_continuous(alpha)
    _, q_ref = van_loan_exact(a, gqg, dt)
    x = alpha * dt
    q33_paper = 2 * alpha * (1 - np.exp(-2 * x)) / (2 * alpha**2)
    assert abs(q33_paper - q_ref[2, 2]) > 0.1 * q_ref[2, 2]
    u_ref = input_integral_exact(a, np.array([0.0, 0.0, alpha]), dt)
    u1_paper = (-dt + alpha * dt**2 / 2 + (1 + np.exp(-x)) / alpha) / alpha
    assert abs(u1_paper - u_ref[0]) > 1.0


def test_naive_closed_form_cancels_where_ours_does_not() -> None:
    # At alpha T = 1e-4 the literal Eq. (A20) q11 is negative (-0.11 vs 1e-5); the series is exact.
    alpha, dt = 1e-4, 1.0
    x = alpha * dt
    naive = (1 - np.exp(-2 * x) + 2 * x + 2 * x**3 / 3 - 2 * x**2 - 4 * x * np.exp(-x)) / (
        2 * alpha**5
    )
    a, gqg = _singer_continuous(alpha)
    _, q_ref = van_loan_exact(a, gqg, dt)
    assert abs(2 * alpha * naive - q_ref[0, 0]) > 1e-3 * q_ref[0, 0]
    assert _rel(M.singer(dt, alpha).q_unit[0, 0], q_ref[0, 0]) < 1e-12


def test_current_statistical_mean_prediction_is_constant_acceleration() -> None:
    # With a_bar = the current acceleration, Phi x + U a_bar = Phi_CA x (Section "as implemented").
    dt = 0.7
    cs = M.current_statistical(dt, [0.01, 0.3, 4.0])
    ca = M.constant_acceleration(dt)
    x = np.array([1.5, -0.4, 0.25])
    assert cs.u is not None
    pred = cs.phi @ x + cs.u * x[2]
    np.testing.assert_allclose(pred, np.broadcast_to(ca.phi @ x, (3, 3)), rtol=1e-13, atol=1e-15)


def test_batched_alpha_and_noise_shapes() -> None:
    alphas = np.array([0.05, 0.5, 2.0])
    model = M.current_statistical(0.5, alphas, sigma2=0.2)
    assert model.phi.shape == (3, 3, 3) and model.q_unit.shape == (3, 3, 3)
    assert model.u is not None and model.u.shape == (3, 3)
    for i, a in enumerate(alphas):
        single = M.current_statistical(0.5, a)
        np.testing.assert_array_equal(model.phi[i], single.phi)
        np.testing.assert_array_equal(model.q_unit[i], single.q_unit)
    np.testing.assert_allclose(model.q, 0.2 * model.q_unit, rtol=1e-15)
    sig = np.full((4, 2, 3), 0.3)  # one variance per object, axis and mode
    assert model.noise(sig).shape == (4, 2, 3, 3, 3)
    assert np.all(np.linalg.eigvalsh(model.q_unit) > -1e-15)


def test_block_diag_2d_state_order() -> None:
    ca = M.constant_acceleration(0.5)
    big = M.block_diag_2d(ca.phi)
    assert big.shape == (6, 6)
    np.testing.assert_array_equal(big[:3, :3], ca.phi)
    np.testing.assert_array_equal(big[3:, 3:], ca.phi)
    assert not big[:3, 3:].any() and not big[3:, :3].any()


@pytest.mark.parametrize("bad", [0.0, -0.1, np.nan, np.inf])
def test_bad_alpha_and_dt_raise(bad: float) -> None:
    with pytest.raises(ValueError, match="alpha"):
        M.singer(0.5, bad)
    with pytest.raises(ValueError, match="alpha"):
        M.current_statistical(0.5, [0.1, bad])
    with pytest.raises(ValueError, match="dt"):
        M.constant_velocity(bad)
    with pytest.raises(ValueError, match="dt"):
        M.singer(bad, 0.1)


def test_bad_sigma2_and_shapes_raise() -> None:
    with pytest.raises(ValueError, match="sigma2"):
        M.constant_acceleration(0.5, -1.0)
    with pytest.raises(ValueError, match="sigma2"):
        M.singer(0.5, 0.1).noise(np.array([0.1, -0.2]))
    with pytest.raises(ValueError, match="m must"):
        M.block_diag_2d(np.zeros(3))
    with pytest.raises(ValueError, match="n must"):
        M.position_measurement(4)

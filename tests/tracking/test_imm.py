"""IMM against filterpy's IMMEstimator, the mixed-size embedding, and bad input."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from toolkit.tracking import kalman as K
from toolkit.tracking import models as M
from toolkit.tracking.bank import TrackerConfig, make_tracker
from toolkit.tracking.imm import (
    IMMState,
    check_transition,
    embed_model,
    imm_predict,
    imm_predict_n,
    imm_update,
    mix,
)

TRANSITION = np.array([[0.9, 0.05, 0.05], [0.1, 0.8, 0.1], [0.05, 0.15, 0.8]])


def _joint_models(dt: float) -> tuple[np.ndarray, np.ndarray]:
    ms = [M.singer(dt, a, s) for a, s in [(0.05, 0.05), (0.5, 0.2), (2.0, 1.0)]]
    return np.stack([M.block_diag_2d(m.phi) for m in ms]), np.stack(
        [M.block_diag_2d(m.q) for m in ms]
    )


def _h2() -> np.ndarray:
    h = np.zeros((2, 6))
    h[0, 0] = h[1, 3] = 1.0
    return h


def test_matches_filterpy_imm_estimator() -> None:
    from filterpy.kalman import IMMEstimator, KalmanFilter

    phi, q = _joint_models(0.5)
    h, r = _h2(), 0.04 * np.eye(2)
    mu0 = np.array([0.5, 0.3, 0.2])
    rng = np.random.default_rng(0)
    x0 = rng.normal(size=6)
    p0 = np.diag(rng.uniform(0.5, 2.0, 6))
    filters = []
    for i in range(3):
        kf = KalmanFilter(dim_x=6, dim_z=2)
        kf.F, kf.Q, kf.H, kf.R = phi[i].copy(), q[i].copy(), h.copy(), r.copy()
        kf.x, kf.P = x0.reshape(6, 1).copy(), p0.copy()
        filters.append(kf)
    peer = IMMEstimator(filters, mu0.copy(), TRANSITION)
    state = IMMState(K.GaussianState(np.tile(x0, (3, 1)), np.tile(p0, (3, 1, 1))), mu0)
    # A target that maneuvers halfway, so the mode probabilities move.
    for k in range(60):
        z = np.array([0.3 * k, 0.1 * k + (0.05 * (k - 30) ** 2 if k > 30 else 0.0)])
        z = z + rng.normal(0.0, 0.2, size=2)
        peer.predict()
        prior = imm_predict(state, TRANSITION, phi, q)
        for i, f in enumerate(filters):
            np.testing.assert_allclose(prior.modes.mean[i], f.x[:, 0], rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(prior.modes.cov[i], f.P, rtol=1e-9, atol=1e-9)
        peer.update(z.reshape(2, 1))
        res = imm_update(prior, z, h, r)
        state = res.state
        comb = state.combined()
        np.testing.assert_allclose(state.probabilities, peer.mu, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(comb.mean, peer.x[:, 0], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(comb.cov, peer.P, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(
            np.exp(res.log_likelihood), peer.likelihood, rtol=1e-9, atol=1e-300
        )
    assert state.probabilities.max() > 0.6  # the test exercised real mode switching


def test_batched_objects_equal_one_at_a_time() -> None:
    phi, q = _joint_models(0.5)
    h, r = _h2(), 0.1 * np.eye(2)
    rng = np.random.default_rng(1)
    means = rng.normal(size=(4, 3, 6))
    covs = np.broadcast_to(np.eye(6), (4, 3, 6, 6)).copy()
    probs = rng.dirichlet(np.ones(3), size=4)
    z = rng.normal(size=(4, 2))
    batch = imm_update(
        imm_predict(IMMState(K.GaussianState(means, covs), probs), TRANSITION, phi, q), z, h, r
    )
    for i in range(4):
        one = imm_update(
            imm_predict(IMMState(K.GaussianState(means[i], covs[i]), probs[i]), TRANSITION, phi, q),
            z[i],
            h,
            r,
        )
        np.testing.assert_allclose(batch.state.modes.mean[i], one.state.modes.mean, rtol=1e-13)
        np.testing.assert_allclose(
            batch.state.probabilities[i], one.state.probabilities, rtol=1e-13
        )


def test_cv_embedded_with_ca_behaves_like_a_standalone_cv_filter() -> None:
    dt = 0.5
    cv, ca = M.constant_velocity(dt, 0.05), M.constant_acceleration(dt, 0.01)
    pad = 0.3
    phi_cv, q_cv = embed_model(cv.phi, cv.q, (0, 1), 3, pad_variance=pad)
    np.testing.assert_array_equal(phi_cv[:2, :2], cv.phi)
    assert not phi_cv[2].any() and not phi_cv[:, 2].any() and q_cv[2, 2] == pad
    phi = np.stack([phi_cv, ca.phi])
    q = np.stack([q_cv, ca.q])
    trans = np.array([[0.95, 0.05], [0.05, 0.95]])
    h, r = np.array([[1.0, 0.0, 0.0]]), np.array([[0.04]])
    state = IMMState(
        K.GaussianState(np.zeros((2, 3)), np.tile(np.eye(3), (2, 1, 1))), np.array([0.5, 0.5])
    )
    rng = np.random.default_rng(2)
    p_ca = []
    for k in range(40):
        z = np.array([0.1 * k**2 + rng.normal(0.0, 0.2)])
        mixed, _ = mix(state, trans)
        # The CV mode from its mixed initial condition, run as a plain 2-state filter.
        cv_prior = K.predict(K.GaussianState(mixed.mean[0, :2], mixed.cov[0, :2, :2]), cv)
        cv_post = K.update(cv_prior, z, [[1.0, 0.0]], r)
        res = imm_update(imm_predict(state, trans, phi, q), z, h, r)
        state = res.state
        np.testing.assert_allclose(
            state.modes.mean[0, :2], cv_post.state.mean, rtol=1e-12, atol=1e-12
        )
        np.testing.assert_allclose(
            state.modes.cov[0, :2, :2], cv_post.state.cov, rtol=1e-12, atol=1e-12
        )
        assert state.modes.mean[0, 2] == 0.0 and state.modes.cov[0, 2, 2] == pytest.approx(pad)
        np.testing.assert_allclose(res.innovation[0], cv_post.innovation, rtol=1e-12, atol=1e-12)
        p_ca.append(state.probabilities[1])
    assert np.mean(p_ca[20:]) > 0.7  # an accelerating target: CA wins


def test_predict_n_follows_the_markov_chain() -> None:
    phi, q = _joint_models(0.5)
    rng = np.random.default_rng(3)
    state = IMMState(
        K.GaussianState(
            rng.normal(size=(2, 3, 6)), np.broadcast_to(np.eye(6), (2, 3, 6, 6)).copy()
        ),
        np.array([[1.0, 0.0, 0.0], [0.2, 0.3, 0.5]]),
    )
    means, covs, probs = imm_predict_n(state, TRANSITION, phi, q, 4)
    assert means.shape == (2, 5, 6) and covs.shape == (2, 5, 6, 6) and probs.shape == (2, 5, 3)
    for j in range(5):
        np.testing.assert_allclose(
            probs[:, j], state.probabilities @ np.linalg.matrix_power(TRANSITION, j), rtol=1e-13
        )
    np.testing.assert_allclose(means[:, 0], state.combined().mean)
    s = imm_predict(state, TRANSITION, phi, q)
    np.testing.assert_allclose(means[:, 1], s.combined().mean, rtol=1e-13)
    assert np.all(np.diff(covs[..., 0, 0], axis=-1) > 0)


def test_bank_imm_mode_probabilities_react_to_a_maneuver() -> None:
    dt = 0.5
    tb = make_tracker(TrackerConfig(model="imm-igauss"), n_objects=1, dt=dt, noise_std=0.05)
    rng = np.random.default_rng(4)
    fast = []
    for k in range(60):
        t = k * dt
        y = 0.0 if t < 20 else 0.5 * 0.8 * (t - 20) ** 2  # a hard 0.8 m/s^2 turn-in at 20 s
        tb.step(np.array([[1.0 * t, y]]) + rng.normal(0.0, 0.05, size=(1, 2)))
        mu = tb.mode_probabilities  # type: ignore[attr-defined]
        assert mu.shape == (1, 3) and np.isclose(mu.sum(), 1.0)
        fast.append(mu[0, 2])
    # Before the maneuver no mode dominates; within 5 s of it the fast mode (alpha = 2) does.
    assert np.mean(fast[20:40]) < 0.6
    assert np.max(fast[41:50]) > 0.9


def test_bad_input_raises() -> None:
    with pytest.raises(ValueError, match="rows summing to 1"):
        check_transition([[0.5, 0.6], [0.5, 0.5]])
    with pytest.raises(ValueError, match="shape"):
        check_transition(np.eye(2), 3)
    with pytest.raises(ValueError, match="probabilities must"):
        IMMState(
            K.GaussianState(np.zeros((2, 3)), np.tile(np.eye(3), (2, 1, 1))), np.array([0.7, 0.7])
        )
    with pytest.raises(ValueError, match="probabilities must have shape"):
        IMMState(K.GaussianState(np.zeros((2, 3)), np.tile(np.eye(3), (2, 1, 1))), np.array([1.0]))
    with pytest.raises(ValueError, match="index"):
        embed_model(np.eye(2), np.eye(2), (0, 0), 3)
    with pytest.raises(ValueError, match="pad_variance"):
        embed_model(np.eye(2), np.eye(2), (0, 1), 3, pad_variance=-1.0)
    state = IMMState(
        K.GaussianState(np.zeros((2, 3)), np.tile(np.eye(3), (2, 1, 1))), np.array([0.5, 0.5])
    )
    kw: dict[str, Any] = {"z": [0.0], "H": [[1.0, 0.0, 0.0]], "R": [[1.0]]}
    with pytest.raises(ValueError, match="R must"):
        imm_update(state, **(kw | {"R": [[-1.0]]}))
    with pytest.raises(ValueError, match="z must"):
        imm_update(state, **(kw | {"z": [np.nan]}))
    with pytest.raises(ValueError, match="H must"):
        imm_update(state, **(kw | {"H": [[1.0, 0.0]]}))
    with pytest.raises(ValueError, match="mean_acceleration"):
        make_tracker(
            TrackerConfig(model="imm-igauss", mean_acceleration="predicted"),
            n_objects=1,
            dt=0.5,
            noise_std=0.1,
        )

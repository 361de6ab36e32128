"""Tracker bank: the interface the episode runner relies on, per model."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pydantic import ValidationError

from toolkit.motion import ConstantAcceleration
from toolkit.tracking import kalman as K
from toolkit.tracking import models as M
from toolkit.tracking.adaptive import variance_adaptive_gauss, variance_igauss
from toolkit.tracking.bank import TrackerConfig, make_tracker

ALL = ["raw", "cv", "ca", "singer", "agauss", "igauss", "imm-igauss"]
KALMAN = ["cv", "ca", "singer", "agauss", "igauss"]


def _measurements(
    n_steps: int, n_objects: int, dt: float, noise: float, seed: int = 0
) -> np.ndarray:
    rng = np.random.default_rng(seed)
    motion = ConstantAcceleration(
        position=(1.0, -2.0), velocity=(0.8, 0.3), acceleration=(0.02, -0.01)
    )
    truth, _, _ = motion.state(dt * np.arange(n_steps))
    offsets = rng.uniform(-10, 10, size=(n_objects, 2))
    return truth[:, None, :] + offsets + rng.normal(0.0, noise, size=(n_steps, n_objects, 2))


@pytest.mark.parametrize("model", ALL)
def test_interface_shapes_and_frozen_outputs(model: str) -> None:
    tb = make_tracker(TrackerConfig(model=model), n_objects=4, dt=0.5, noise_std=0.1)  # type: ignore[arg-type]
    zs = _measurements(12, 4, 0.5, 0.1)
    for z in zs:
        tb.step(z)
    est = tb.estimate()
    assert est.position.shape == est.velocity.shape == est.acceleration.shape == (4, 2)
    assert est.position_cov.shape == (4, 2, 2)
    pred = tb.predict(5)
    assert pred.position.shape == (4, 6, 2) and pred.position_cov.shape == (4, 6, 2, 2)
    assert pred.mean.shape == (4, 6, 6) and pred.cov.shape == (4, 6, 6, 6)
    np.testing.assert_allclose(pred.position[:, 0], est.position, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(pred.position_cov[:, 0], est.position_cov, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(pred.mean[..., [0, 3]], pred.position)
    np.testing.assert_array_equal(pred.cov[..., [0, 3], :][..., :, [0, 3]], pred.position_cov)
    assert np.all(np.linalg.eigvalsh(pred.position_cov) > 0)
    if model != "raw":  # uncertainty grows along the horizon
        assert np.all(np.diff(pred.position_cov[..., 0, 0], axis=1) > 0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        est.position = est.position  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        pred.position[0, 0, 0] = 1.0
    assert np.all(np.abs(est.position - zs[-1]) < 1.0)


def test_raw_passes_measurements_through() -> None:
    tb = make_tracker(TrackerConfig(model="raw"), n_objects=2, dt=0.5, noise_std=0.0)
    z1 = np.array([[0.0, 1.0], [2.0, 3.0]])
    tb.step(z1)
    e = tb.estimate()
    np.testing.assert_array_equal(e.position, z1)
    np.testing.assert_array_equal(e.velocity, 0.0)
    np.testing.assert_allclose(e.position_cov, np.broadcast_to(0.05**2 * np.eye(2), (2, 2, 2)))
    z2 = z1 + np.array([[0.5, -0.25], [0.0, 1.0]])
    tb.step(z2)
    e = tb.estimate()
    np.testing.assert_allclose(e.velocity, [[1.0, -0.5], [0.0, 2.0]])
    np.testing.assert_array_equal(e.acceleration, 0.0)
    p = tb.predict(3)
    np.testing.assert_allclose(p.position[:, 3], z2 + 1.5 * e.velocity)
    np.testing.assert_allclose(p.position_cov[:, 3], p.position_cov[:, 0])


@pytest.mark.parametrize("model", ["cv", "ca", "singer"])
def test_bank_equals_the_kalman_filter_run_by_hand(model: str) -> None:
    cfg = TrackerConfig(model=model)  # type: ignore[arg-type]
    dt, noise = 0.5, 0.2
    tb = make_tracker(cfg, n_objects=3, dt=dt, noise_std=noise)
    mm = {
        "cv": M.constant_velocity(dt, cfg.cv_sigma2),
        "ca": M.constant_acceleration(dt, cfg.ca_sigma2),
    }.get(model, M.singer(dt, cfg.singer_alpha, cfg.singer_sigma2))
    zs = _measurements(15, 3, dt, noise, seed=1)
    n = mm.n
    mean = np.zeros((3, 2, n))
    mean[..., 0] = zs[0]
    var = [noise**2, cfg.init_velocity_std**2, cfg.init_acceleration_std**2][:n]
    state = K.GaussianState(mean, np.broadcast_to(np.diag(var), (3, 2, n, n)).copy())
    tb.step(zs[0])
    for z in zs[1:]:
        tb.step(z)
        state = K.update(
            K.predict(state, mm), z[..., None], M.position_measurement(n), [[noise**2]]
        ).state
    est = tb.estimate()
    np.testing.assert_allclose(est.position, state.mean[..., 0], rtol=1e-13)
    np.testing.assert_allclose(est.velocity, state.mean[..., 1], rtol=1e-13)
    np.testing.assert_allclose(est.position_cov[:, 0, 0], state.cov[:, 0, 0, 0], rtol=1e-13)
    means, _ = K.predict_n(state, mm.phi, mm.q, 4)
    np.testing.assert_allclose(tb.predict(4).position[:, 4], means[..., 4, 0], rtol=1e-12)


def test_adaptive_variances_follow_eq14_and_eq15() -> None:
    dt = 0.5
    zs = _measurements(10, 2, dt, 0.1, seed=2)
    cfg = TrackerConfig(model="agauss", agauss_b=2.0, sigma2_floor=1e-6)
    tb = make_tracker(cfg, n_objects=2, dt=dt, noise_std=0.1)
    accs = []
    for z in zs:
        tb.step(z)
        accs.append(tb.estimate().acceleration)
    expected = variance_adaptive_gauss(accs[-1], accs[-2], dt=dt, b=2.0, floor=1e-6)
    np.testing.assert_allclose(tb.sigma2, expected, rtol=1e-14)  # type: ignore[attr-defined]

    cfg = TrackerConfig(model="igauss", sigma2_floor=1e-6)
    tb = make_tracker(cfg, n_objects=2, dt=dt, noise_std=0.1)
    vels, accs = [], []
    for z in zs:
        tb.step(z)
        vels.append(tb.estimate().velocity)
        accs.append(tb.estimate().acceleration)
    lam = tb.last_lambda  # type: ignore[attr-defined]
    expected = variance_igauss(
        vels[-1], vels[-2], vels[-3], accs[-1], accs[-2], dt=dt, lam=lam, floor=1e-6
    )
    np.testing.assert_allclose(tb.sigma2, expected, rtol=1e-14)  # type: ignore[attr-defined]


def test_variance_floor_holds_on_a_noiseless_straight_track() -> None:
    cfg = TrackerConfig(model="igauss", sigma2_floor=3e-4)
    tb = make_tracker(cfg, n_objects=1, dt=0.5, noise_std=0.0)
    for k in range(30):
        tb.step(np.array([[0.5 * k, 0.0]]))
    assert np.all(tb.sigma2 >= 3e-4)  # type: ignore[attr-defined]
    assert np.isclose(tb.sigma2[0, 1], 3e-4)  # type: ignore[attr-defined]


@pytest.mark.parametrize("model", ["cv", "ca", "singer", "agauss", "igauss", "imm-igauss"])
def test_filters_beat_raw_on_a_noisy_smooth_track(model: str) -> None:
    dt, noise = 0.5, 0.3
    zs = _measurements(120, 5, dt, noise, seed=3)
    truth = _measurements(120, 5, dt, 0.0, seed=3)
    errs = {}
    for name in ("raw", model):
        tb = make_tracker(TrackerConfig(model=name), n_objects=5, dt=dt, noise_std=noise)  # type: ignore[arg-type]
        e = []
        for k, z in enumerate(zs):
            tb.step(z)
            if k >= 40:
                e.append(tb.estimate().position - truth[k])
        errs[name] = float(np.sqrt(np.mean(np.square(e))))
    assert errs[model] < 0.8 * errs["raw"], errs


def test_zero_objects() -> None:
    tb = make_tracker(TrackerConfig(model="ca"), n_objects=0, dt=0.5, noise_std=0.1)
    tb.step(np.zeros((0, 2)))
    tb.step(np.zeros((0, 2)))
    assert tb.estimate().position.shape == (0, 2)
    assert tb.predict(5).position.shape == (0, 6, 2)


def test_bad_arguments_raise() -> None:
    cfg = TrackerConfig(model="cv")
    with pytest.raises(ValueError, match="n_objects"):
        make_tracker(cfg, n_objects=-1, dt=0.5, noise_std=0.1)
    with pytest.raises(ValueError, match="dt"):
        make_tracker(cfg, n_objects=1, dt=0.0, noise_std=0.1)
    with pytest.raises(ValueError, match="noise_std"):
        make_tracker(cfg, n_objects=1, dt=0.5, noise_std=-0.1)
    tb = make_tracker(cfg, n_objects=2, dt=0.5, noise_std=0.1)
    with pytest.raises(RuntimeError, match="step"):
        tb.estimate()
    with pytest.raises(ValueError, match=r"z must have shape \(2, 2\)"):
        tb.step(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="z must be finite"):
        tb.step(np.array([[0.0, np.nan], [0.0, 0.0]]))
    tb.step(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="n must"):
        tb.predict(-1)
    with pytest.raises(ValidationError):
        TrackerConfig(model="kalman")  # type: ignore[arg-type]
    with pytest.raises(ValidationError):
        TrackerConfig(min_measurement_std=0.0)
    with pytest.raises(ValidationError, match="Extra inputs"):
        TrackerConfig(alpha=0.1)  # type: ignore[call-arg]
    with pytest.raises(ValidationError, match="imm_transition"):
        TrackerConfig(imm_transition=((0.5, 0.5, 0.1), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)))
    with pytest.raises(ValidationError, match="imm_alphas"):
        TrackerConfig(imm_alphas=(0.1, 0.0, 1.0))
    # Absurd but finite: refused at validation (a squared 1e300 overflows in the filter).
    for field in ("min_measurement_std", "sigma2_init", "singer_alpha", "cv_sigma2"):
        with pytest.raises(ValidationError, match=field):
            TrackerConfig(**{field: 1e300})
    with pytest.raises(ValidationError, match="imm_alphas"):
        TrackerConfig(imm_alphas=(0.1, 1e300, 1.0))

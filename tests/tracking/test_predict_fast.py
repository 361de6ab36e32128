"""The planner-step fast paths of the prediction against the reference formulas.

:func:`toolkit.tracking.kalman.predict_n` skips broadcasting when nothing broadcasts and writes
each step through one index; a bank's recursive prediction assembles its outputs from the
per-axis arrays without moving axes. Both only copy values, so they must equal the
straightforward loop and the ``moveaxis``/padding assembly exactly, for every model and batch
shape. A bank's :meth:`predict` is the same recursion in closed form (powers of ``Phi`` and
sums of ``Phi^i Q Phi^iT`` built once per horizon): equal to it to rounding, and exactly
symmetric.
"""

from __future__ import annotations

import numpy as np
import pytest

import toolkit.tracking.kalman as K
from toolkit.tracking import TrackerConfig, make_tracker


def _reference_predict_n(state, phi, q, n_steps, drift=None):
    mean, cov = state.mean, state.cov
    batch = np.broadcast_shapes(mean.shape[:-1], phi.shape[:-2], q.shape[:-2])
    n = mean.shape[-1]
    means = np.empty((*batch, n_steps + 1, n))
    covs = np.empty((*batch, n_steps + 1, n, n))
    m = np.broadcast_to(mean, (*batch, n))
    p = np.broadcast_to(cov, (*batch, n, n))
    means[..., 0, :] = m
    covs[..., 0, :, :] = p
    for j in range(1, n_steps + 1):
        m, p = K.predict_arrays(m, p, phi, q, drift)
        means[..., j, :] = m
        covs[..., j, :, :] = p
    return means, 0.5 * (covs + covs.swapaxes(-1, -2))


def _spd(rng, shape, n):
    a = rng.normal(size=(*shape, n, n))
    return a @ a.swapaxes(-1, -2) + np.eye(n)


@pytest.mark.parametrize(
    ("mean_batch", "phi_batch", "q_batch"),
    [((3, 2), (), (3, 2)), ((1, 2), (), ()), ((5, 2), (), (5, 2)), ((2,), (4, 2), ()),
     ((), (3,), (3,)), ((0, 2), (), (0, 2))],
)  # fmt: skip
@pytest.mark.parametrize("with_drift", [False, True])
def test_predict_n_is_bitwise_the_reference_loop(mean_batch, phi_batch, q_batch, with_drift):
    rng = np.random.default_rng(len(mean_batch) + 10 * len(phi_batch) + with_drift)
    n = 3
    state = K.GaussianState.trusted(rng.normal(size=(*mean_batch, n)), _spd(rng, mean_batch, n))
    phi = rng.normal(size=(*phi_batch, n, n))
    q = _spd(rng, q_batch, n)
    batch = np.broadcast_shapes(mean_batch, phi_batch, q_batch)
    drift = rng.normal(size=(*batch, n)) if with_drift else None
    for steps in (0, 1, 5):
        got = K.predict_n(state, phi, q, steps, drift)
        want = _reference_predict_n(state, phi, q, steps, drift)
        for g, w in zip(got, want, strict=True):
            assert g.shape == w.shape and g.tobytes() == w.tobytes()


@pytest.mark.parametrize("model", ["cv", "ca", "singer", "agauss", "igauss"])
def test_bank_recursive_prediction_is_bitwise_the_padded_moved_axes(model):
    m = 3
    bank = make_tracker(TrackerConfig(model=model), n_objects=m, dt=0.5, noise_std=0.1)
    rng = np.random.default_rng(4)
    p = rng.normal(size=(m, 2))
    for _ in range(8):
        p = p + 0.3 + 0.05 * rng.normal(size=(m, 2))
        bank.step(p)
    got = bank._predict_recursive(5)
    q = bank.model.q if bank.sigma2 is None else bank.model.noise(bank.sigma2)
    a_bar = bank._a_bar(bank.state)
    drift = None if a_bar is None else bank.model.u * a_bar[..., None]
    means, covs = _reference_predict_n(bank.state, bank.model.phi, q, 5, drift)
    means, covs = np.moveaxis(means, -2, 1), np.moveaxis(covs, -3, 1)
    k = means.shape[-1]
    m6, c6 = np.zeros((*means.shape[:2], 6)), np.zeros((*means.shape[:2], 6, 6))
    for axis in (0, 1):
        o = 3 * axis
        m6[..., o : o + k] = means[..., axis, :]
        c6[..., o : o + k, o : o + k] = covs[..., axis, :, :]
    pcov = np.zeros((*means.shape[:2], 2, 2))
    pcov[..., 0, 0], pcov[..., 1, 1] = covs[..., 0, 0, 0], covs[..., 1, 0, 0]
    want = {"position": means[..., 0], "position_cov": pcov, "mean": m6, "cov": c6}
    for name, w in want.items():
        g = getattr(got, name)
        assert g.shape == w.shape and g.tobytes() == np.ascontiguousarray(w).tobytes(), name
        assert not g.flags.writeable


@pytest.mark.parametrize("model", ["cv", "ca", "singer", "agauss", "igauss"])
@pytest.mark.parametrize("mean_acceleration", ["filtered", "predicted"])
@pytest.mark.parametrize("m", [0, 1, 3, 7])
def test_bank_closed_form_prediction_is_the_recursion_to_rounding(model, mean_acceleration, m):
    config = TrackerConfig(model=model, mean_acceleration=mean_acceleration)
    bank = make_tracker(config, n_objects=m, dt=0.5, noise_std=0.1)
    rng = np.random.default_rng(7 + m)
    p = rng.normal(size=(m, 2))
    for _ in range(10):
        p = p + 0.3 + 0.05 * rng.normal(size=(m, 2))
        bank.step(p)
        for n in (0, 1, 5, 20):
            got, want = bank.predict(n), bank._predict_recursive(n)
            bank._cache_key = ()  # the next n is a new prediction
            for name in ("position", "position_cov", "mean", "cov"):
                g, w = getattr(got, name), getattr(want, name)
                assert g.shape == w.shape and not g.flags.writeable, name
                scale = max(float(np.abs(w).max(initial=0.0)), 1e-300)
                assert float(np.abs(g - w).max(initial=0.0)) <= 1e-12 * scale, name
                assert np.array_equal(g == 0.0, w == 0.0), name  # the same zero padding
            for c in (got.position_cov, got.cov):
                assert np.array_equal(c, c.swapaxes(-1, -2))


def test_a_prediction_is_read_only_and_its_lazy_covariances_are_the_recursions():
    # The closed-form prediction computes its covariances on first access (the planner reads
    # only the target's positions): the values are those of the bank's state at predict time,
    # even when the bank has stepped since, and every access returns the same array.
    bank = make_tracker(TrackerConfig(model="igauss"), n_objects=2, dt=0.5, noise_std=0.1)
    rng = np.random.default_rng(4)
    for _ in range(5):
        bank.step(rng.normal(size=(2, 2)))
    pred = bank.predict(4)
    ref = bank._predict_recursive(4)
    bank.step(rng.normal(size=(2, 2)))  # after predict, before the covariances are read
    np.testing.assert_allclose(pred.position_cov, ref.position_cov, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(pred.cov, ref.cov, rtol=1e-12, atol=1e-15)
    assert pred.cov is pred.cov and pred.position_cov is pred.position_cov
    assert not pred.cov.flags.writeable and not pred.position_cov.flags.writeable
    with pytest.raises(AttributeError, match="read-only"):
        pred.position = ref.position  # type: ignore[misc]

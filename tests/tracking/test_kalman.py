"""Kalman filter (Eq. A25-A31) against filterpy, layout equivalence, Joseph form, bad input."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from toolkit.tracking import kalman as K
from toolkit.tracking import models as M


def _fp_filter(model: M.DiscreteModel, x0: np.ndarray, p0: np.ndarray, r: float):  # type: ignore[no-untyped-def]
    from filterpy.kalman import KalmanFilter

    kf = KalmanFilter(dim_x=2 * model.n, dim_z=2)
    kf.F = M.block_diag_2d(model.phi)
    kf.Q = M.block_diag_2d(model.q)
    kf.H = np.zeros((2, 2 * model.n))
    kf.H[0, 0] = kf.H[1, model.n] = 1.0
    kf.R = r * np.eye(2)
    kf.x = x0.reshape(-1, 1).copy()
    kf.P = p0.copy()
    return kf


@pytest.mark.parametrize(
    "model",
    [M.constant_velocity(0.5, 0.3), M.constant_acceleration(0.5, 0.05), M.singer(0.5, 0.2, 0.4)],
    ids=lambda m: m.name,
)
def test_per_axis_filter_matches_filterpy(model: M.DiscreteModel) -> None:
    rng = np.random.default_rng(3)
    n = model.n
    r = 0.04
    x0 = rng.normal(size=(2, n))
    p0 = np.stack([np.diag(rng.uniform(0.5, 2.0, n)) for _ in range(2)])
    state = K.GaussianState(x0, p0)
    kf = _fp_filter(model, x0.reshape(-1), K.to_joint(state).cov, r)
    h = M.position_measurement(n)
    rr = np.full((1, 1), r)
    for _ in range(40):
        z = rng.normal(size=2) * 3
        state = K.predict(state, model)
        kf.predict()
        res = K.update(state, z[:, None], h, rr)
        kf.update(z.reshape(2, 1))
        state = res.state
        joint = K.to_joint(state)
        np.testing.assert_allclose(joint.mean, kf.x[:, 0], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(joint.cov, kf.P, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(res.innovation[:, 0], kf.y[:, 0], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(
            res.innovation_cov[:, 0, 0], np.diag(kf.S), rtol=1e-10, atol=1e-12
        )


def test_joint_layout_with_two_dim_measurement_equals_per_axis() -> None:
    rng = np.random.default_rng(4)
    model = M.singer(0.5, 0.3, 0.2)
    joint_model = dataclasses.replace(
        model, phi=M.block_diag_2d(model.phi), q_unit=M.block_diag_2d(model.q_unit)
    )
    state = K.GaussianState(np.zeros((2, 3)), np.broadcast_to(np.eye(3), (2, 3, 3)).copy())
    joint = K.to_joint(state)
    h2 = np.zeros((2, 6))
    h2[0, 0] = h2[1, 3] = 1.0
    for _ in range(20):
        z = rng.normal(size=2)
        state = K.update(
            K.predict(state, model), z[:, None], M.position_measurement(3), [[0.1]]
        ).state
        joint = K.update(K.predict(joint, joint_model), z, h2, 0.1 * np.eye(2)).state
    back = K.to_joint(state)
    np.testing.assert_allclose(joint.mean, back.mean, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(joint.cov, back.cov, rtol=1e-12, atol=1e-14)
    rt = K.from_joint(joint)
    np.testing.assert_allclose(rt.cov, state.cov, rtol=1e-12, atol=1e-14)


def test_update_batches_over_objects() -> None:
    rng = np.random.default_rng(5)
    model = M.constant_acceleration(0.5, 0.1)
    means = rng.normal(size=(7, 2, 3))
    covs = np.broadcast_to(np.eye(3), (7, 2, 3, 3)).copy()
    z = rng.normal(size=(7, 2, 1))
    res = K.update(
        K.predict(K.GaussianState(means, covs), model), z, M.position_measurement(3), [[0.2]]
    )
    for i in range(7):
        one = K.update(
            K.predict(K.GaussianState(means[i], covs[i]), model),
            z[i],
            M.position_measurement(3),
            [[0.2]],
        )
        np.testing.assert_allclose(res.state.mean[i], one.state.mean, rtol=1e-14)
        np.testing.assert_allclose(res.state.cov[i], one.state.cov, rtol=1e-14)


def test_joseph_form_keeps_covariance_symmetric_psd_when_ill_conditioned() -> None:
    # A near-perfect sensor on a wide prior (the textbook (I - K H) P form drifts from symmetry
    # by ~1e-11 relative here): the Joseph form plus symmetrisation stays exactly symmetric, PSD.
    model = M.singer(0.1, 0.05, 1e4)
    state = K.GaussianState(np.zeros(3), np.diag([1e8, 1e6, 1e4]))
    h = np.array([[1.0, 0.0, 0.0]])
    rng = np.random.default_rng(0)
    for _ in range(200):
        state = K.update(K.predict(state, model), rng.normal(size=1), h, [[1e-12]]).state
        np.testing.assert_array_equal(state.cov, state.cov.T)
        eig = np.linalg.eigvalsh(state.cov)
        assert eig[0] >= -1e-12 * eig[-1]


def test_states_are_immutable_and_inputs_untouched() -> None:
    mean = np.array([1.0, 2.0, 3.0])
    cov = np.eye(3)
    state = K.GaussianState(mean, cov)
    with pytest.raises(dataclasses.FrozenInstanceError):
        state.mean = np.zeros(3)  # type: ignore[misc]
    model = M.current_statistical(0.5, 0.2, 0.1)
    prior = K.predict(state, model)
    K.update(prior, [0.5], [[1.0, 0.0, 0.0]], [[0.1]])
    np.testing.assert_array_equal(state.mean, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(state.cov, np.eye(3))
    assert prior is not state


def test_current_statistical_predict_uses_a_bar() -> None:
    model = M.current_statistical(0.5, 0.4, 0.1)
    state = K.GaussianState(np.array([0.0, 1.0, 0.2]), np.eye(3))
    assert model.u is not None
    default = K.predict(state, model)
    np.testing.assert_allclose(default.mean, model.phi @ state.mean + model.u * 0.2, rtol=1e-15)
    other = K.predict(state, model, a_bar=-1.0)
    np.testing.assert_allclose(other.mean, model.phi @ state.mean - model.u, rtol=1e-15)
    with pytest.raises(ValueError, match="a_bar"):
        K.predict(state, M.singer(0.5, 0.4), a_bar=1.0)


def test_predict_n_equals_repeated_predict_for_many_objects() -> None:
    rng = np.random.default_rng(6)
    model = M.singer(0.5, 0.3, 0.2)
    sig = rng.uniform(0.01, 1.0, size=(100, 2))
    means = rng.normal(size=(100, 2, 3))
    a = rng.normal(size=(100, 2, 3, 3))
    covs = a @ a.swapaxes(-1, -2) + 0.1 * np.eye(3)
    state = K.GaussianState(means, covs)
    q = model.noise(sig)
    pm, pc = K.predict_n(state, model.phi, q, 5)
    assert pm.shape == (100, 2, 6, 3) and pc.shape == (100, 2, 6, 3, 3)
    np.testing.assert_array_equal(pm[..., 0, :], means)
    s = state
    for j in range(1, 6):
        s = K.predict(s, model, sigma2=sig)
        np.testing.assert_allclose(pm[..., j, :], s.mean, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(pc[..., j, :, :], s.cov, rtol=1e-12, atol=1e-13)
    np.testing.assert_array_equal(pc, pc.swapaxes(-1, -2))
    with pytest.raises(ValueError, match="n_steps"):
        K.predict_n(state, model.phi, q, -1)


def test_predict_n_with_drift_follows_constant_acceleration() -> None:
    model = M.current_statistical(0.5, 0.3, 0.2)
    state = K.GaussianState(np.array([[0.0, 1.0, 0.4]]), np.eye(3)[None])
    assert model.u is not None
    pm, _ = K.predict_n(state, model.phi, model.q, 4, drift=model.u * 0.4)
    t = 0.5 * np.arange(5)
    np.testing.assert_allclose(pm[0, :, 0], t + 0.2 * t**2, rtol=1e-13, atol=1e-14)


def test_nis_and_nees_values() -> None:
    s = np.array([[4.0, 0.0], [0.0, 1.0]])
    assert K.nis(np.array([2.0, 1.0]), s) == pytest.approx(2.0)
    state = K.GaussianState(np.array([1.0, 0.0]), np.diag([0.25, 4.0]))
    assert K.nees(state, np.array([0.0, 2.0])) == pytest.approx(5.0)
    ll = K.log_likelihood(np.array([2.0, 1.0]), s)
    assert ll == pytest.approx(-0.5 * (2.0 + np.log(4.0) + 2 * np.log(2 * np.pi)))


@pytest.mark.parametrize(
    ("mean", "cov", "match"),
    [
        (np.zeros(3), np.zeros((2, 2)), "cov must have shape"),
        (np.zeros(3), np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), "symmetric"),
        (np.zeros(2), np.array([[1.0, 2.0], [2.0, 1.0]]), "positive semi-definite"),
        (np.array([np.nan, 0.0]), np.eye(2), "mean must be finite"),
        (np.zeros(2), np.array([[np.inf, 0.0], [0.0, 1.0]]), "cov must be finite"),
        (np.float64(1.0), np.eye(1), "mean must have shape"),
    ],
)
def test_bad_state_raises(mean: np.ndarray, cov: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        K.GaussianState(mean, cov)


def test_bad_update_arguments_raise() -> None:
    state = K.GaussianState(np.zeros(3), np.eye(3))
    h = [[1.0, 0.0, 0.0]]
    with pytest.raises(ValueError, match="H must"):
        K.update(state, [1.0], [[1.0, 0.0]], [[1.0]])
    with pytest.raises(ValueError, match="z must have shape"):
        K.update(state, [1.0, 2.0], h, [[1.0]])
    with pytest.raises(ValueError, match="z must be finite"):
        K.update(state, [np.nan], h, [[1.0]])
    with pytest.raises(ValueError, match="R must have shape"):
        K.update(state, [1.0], h, np.eye(2))
    with pytest.raises(ValueError, match="R must be positive"):
        K.update(state, [1.0], h, [[-1.0]])
    with pytest.raises(ValueError, match="R must be symmetric"):
        K.update(
            K.GaussianState(np.zeros(2), np.eye(2)), [1.0, 1.0], np.eye(2), [[1.0, 0.2], [0.0, 1.0]]
        )
    with pytest.raises(ValueError, match="broadcast"):
        K.update(
            K.GaussianState(np.zeros((3, 3)), np.broadcast_to(np.eye(3), (3, 3, 3))),
            np.zeros((2, 1)),
            h,
            [[1.0]],
        )
    with pytest.raises(ValueError, match="dimension"):
        K.predict(state, M.constant_velocity(0.5))


def _random_state(rng: np.random.Generator, batch: tuple[int, ...], n: int) -> K.GaussianState:
    a = rng.normal(size=(*batch, n, n))
    return K.GaussianState(rng.normal(size=(*batch, n)), a @ a.swapaxes(-1, -2) + 0.1 * np.eye(n))


@pytest.mark.parametrize("batch", [(), (2,), (5, 2)])
@pytest.mark.parametrize("n", [2, 3])
def test_position_fast_path_equals_general_update(batch: tuple[int, ...], n: int) -> None:
    # H = [[1, 0, ...]] takes the slice-based path; the general matrix-product path is the
    # reference, over a whole filter run (errors would accumulate).
    rng = np.random.default_rng(7)
    model = M.singer(0.5, 0.3, 0.2) if n == 3 else M.constant_velocity(0.5, 0.3)
    h = M.position_measurement(n)
    r = rng.uniform(0.01, 0.5, size=(*batch, 1, 1))
    fast = ref = _random_state(rng, batch, n)
    for _ in range(30):
        z = rng.normal(size=(*batch, 1)) * 3
        rf = K.update(K.predict(fast, model), z, h, r)
        prior = K.predict(ref, model)
        rr = K._update_general(prior.mean, prior.cov, z, h, r)
        fast, ref = rf.state, rr.state
        np.testing.assert_allclose(fast.mean, ref.mean, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(fast.cov, ref.cov, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(rf.innovation, rr.innovation, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(rf.innovation_cov, rr.innovation_cov, rtol=1e-12)
        np.testing.assert_array_equal(fast.cov, fast.cov.swapaxes(-1, -2))


@pytest.mark.parametrize(
    "h", [M.position_measurement(3), np.array([[0.5, 1.0, 0.0]])], ids=["position", "general"]
)
def test_predict_update_equals_predict_then_update(h: np.ndarray) -> None:
    rng = np.random.default_rng(8)
    model = M.current_statistical(0.5, 0.3, 0.1)
    r = np.full((1, 1), 0.05)
    fused = sep = _random_state(rng, (4, 2), 3)
    for _ in range(20):
        z = rng.normal(size=(4, 2, 1))
        sig = rng.uniform(0.01, 1.0, size=(4, 2))
        a_bar = rng.normal(size=(4, 2))
        prior_f, res_f = K.predict_update(fused, model, z, h, r, sigma2=sig, a_bar=a_bar)
        prior_s = K.predict(sep, model, sigma2=sig, a_bar=a_bar)
        res_s = K.update(prior_s, z, h, r)
        np.testing.assert_array_equal(prior_f.mean, prior_s.mean)
        np.testing.assert_array_equal(prior_f.cov, prior_s.cov)
        np.testing.assert_array_equal(res_f.state.mean, res_s.state.mean)
        np.testing.assert_array_equal(res_f.state.cov, res_s.state.cov)
        np.testing.assert_array_equal(res_f.innovation, res_s.innovation)
        fused, sep = res_f.state, res_s.state


# Small-batch paths: the scalar Joseph position update (at most K._SMALL_ROWS filters) and
# the one-product predict of the packed states it returns. Pinned against the matrix-product
# reference on random PSD inputs and against filterpy.

_SMALL_BATCHES = [(), (1,), (2,), (3, 2), (K._SMALL_ROWS,)]


def _model(n: int) -> M.DiscreteModel:
    return M.singer(0.5, 0.3, 0.2) if n == 3 else M.constant_velocity(0.5, 0.3)


@pytest.mark.parametrize("per_batch_r", [False, True], ids=["shared_r", "per_batch_r"])
@pytest.mark.parametrize("batch", _SMALL_BATCHES, ids=str)
@pytest.mark.parametrize("n", [2, 3])
def test_scalar_update_equals_reference(batch: tuple[int, ...], n: int, per_batch_r: bool) -> None:
    rng = np.random.default_rng(11)
    h = M.position_measurement(n)
    for _ in range(10):
        prior = _random_state(rng, batch, n)
        z = rng.normal(size=(*batch, 1)) * 3
        r = rng.uniform(0.01, 2.0, size=(*batch, 1, 1) if per_batch_r else (1, 1))
        small = K._update_position_small(prior.mean, prior.cov, z, r, None)
        assert small is not None
        for ref in (
            K._update_general(prior.mean, prior.cov, z, h, r),
            K._update_position_arrays(prior.mean, prior.cov, z, r),
        ):
            np.testing.assert_allclose(small.state.mean, ref.state.mean, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(small.state.cov, ref.state.cov, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(small.innovation, ref.innovation, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(small.innovation_cov, ref.innovation_cov, rtol=1e-12)
        assert small.state.mean.shape == (*batch, n)
        assert small.state.cov.shape == (*batch, n, n)
        assert small.innovation.shape == (*batch, 1)
        assert small.innovation_cov.shape == (*batch, 1, 1)
        np.testing.assert_array_equal(small.state.cov, small.state.cov.swapaxes(-1, -2))
        assert np.all(np.linalg.eigvalsh(small.state.cov) > 0)


@pytest.mark.parametrize("batch", _SMALL_BATCHES, ids=str)
@pytest.mark.parametrize("n", [2, 3])
def test_packed_filter_run_equals_reference(batch: tuple[int, ...], n: int) -> None:
    # The public calls on a small batch take the packed paths from the first update on; the
    # reference is predict_arrays + _update_general on plain arrays, over a whole run.
    rng = np.random.default_rng(12)
    model, h = _model(n), M.position_measurement(n)
    r = np.full((1, 1), 0.05)
    fast = _random_state(rng, batch, n)
    ref_m, ref_p = fast.mean, fast.cov
    for step in range(30):
        z = rng.normal(size=(*batch, 1)) * 3
        prior = K.predict(fast, model)
        assert (prior._packed is not None) == (step > 0)
        res = K.update(prior, z, h, r)
        assert res.state._packed is not None
        pm, pp = K.predict_arrays(ref_m, ref_p, model.phi, model.q)
        np.testing.assert_allclose(prior.mean, pm, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(prior.cov, pp, rtol=1e-12, atol=1e-12)
        ref = K._update_general(pm, pp, z, h, r)
        np.testing.assert_allclose(res.state.mean, ref.state.mean, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(res.state.cov, ref.state.cov, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(res.innovation, ref.innovation, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(res.innovation_cov, ref.innovation_cov, rtol=1e-12)
        fast, ref_m, ref_p = res.state, ref.state.mean, ref.state.cov


@pytest.mark.parametrize(
    "model",
    [M.constant_velocity(0.5, 0.3), M.constant_acceleration(0.5, 0.05), M.singer(0.5, 0.2, 0.4)],
    ids=lambda m: m.name,
)
def test_packed_single_object_matches_filterpy(model: M.DiscreteModel) -> None:
    # Random PSD (not diagonal) initial covariance, one object, the packed paths throughout.
    rng = np.random.default_rng(13)
    n = model.n
    state = _random_state(rng, (2,), n)
    kf = _fp_filter(model, state.mean.reshape(-1), K.to_joint(state).cov, 0.04)
    h, rr = M.position_measurement(n), np.full((1, 1), 0.04)
    for _ in range(40):
        z = rng.normal(size=2) * 3
        _prior, res = K.predict_update(state, model, z[:, None], h, rr)
        kf.predict()
        kf.update(z.reshape(2, 1))
        state = res.state
        assert state._packed is not None
        joint = K.to_joint(state)
        np.testing.assert_allclose(joint.mean, kf.x[:, 0], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(joint.cov, kf.P, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(res.innovation[:, 0], kf.y[:, 0], rtol=1e-12, atol=1e-12)


def test_small_and_large_batches_agree() -> None:
    # Rows of a batch above the scalar threshold (matrix path) equal the same filters run
    # a few at a time (scalar and packed paths).
    rng = np.random.default_rng(14)
    model, h, r = _model(3), M.position_measurement(3), np.full((1, 1), 0.05)
    big = _random_state(rng, (K._SMALL_ROWS + 2, 1), 3)
    parts = [big[:3], big[3:6], big[6:]]
    for _ in range(10):
        z = rng.normal(size=(K._SMALL_ROWS + 2, 1, 1))
        big = K.update(K.predict(big, model), z, h, r).state
        assert big._packed is None
        parts = [
            K.update(K.predict(s, model), zz, h, r).state
            for s, zz in zip(parts, (z[:3], z[3:6], z[6:]), strict=True)
        ]
        np.testing.assert_allclose(
            np.concatenate([s.cov for s in parts]), big.cov, rtol=1e-12, atol=1e-12
        )
        np.testing.assert_allclose(
            np.concatenate([s.mean for s in parts]), big.mean, rtol=1e-12, atol=1e-12
        )


def test_packed_state_inputs_are_not_mutated_and_fallbacks_agree() -> None:
    rng = np.random.default_rng(15)
    model, h, r = _model(3), M.position_measurement(3), np.full((1, 1), 0.05)
    z = rng.normal(size=(2, 1))
    packed = K.update(K.predict(_random_state(rng, (2,), 3), model), z, h, r).state
    plain = K.GaussianState(packed.mean.copy(), packed.cov.copy())
    assert packed._packed is not None and plain._packed is None
    before = packed._packed.copy()
    cases = [
        {},
        {"sigma2": np.array([0.1, 0.3])},
        {"q": 0.2 * model.q_unit},
    ]
    for kw in cases:
        a, b = K.predict(packed, model, **kw), K.predict(plain, model, **kw)
        np.testing.assert_allclose(a.mean, b.mean, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(a.cov, b.cov, rtol=1e-12, atol=1e-12)
    cs = M.current_statistical(0.5, 0.3, 0.1)
    a, b = K.predict(packed, cs, a_bar=[0.2, -0.1]), K.predict(plain, cs, a_bar=[0.2, -0.1])
    np.testing.assert_array_equal(a.mean, b.mean)
    np.testing.assert_array_equal(a.cov, b.cov)
    a, b = K.predict(packed, cs), K.predict(plain, cs)
    np.testing.assert_array_equal(a.mean, b.mean)
    general = np.array([[0.5, 1.0, 0.0]])
    ua, ub = K.update(packed, z, general, r), K.update(plain, z, general, r)
    np.testing.assert_array_equal(ua.state.cov, ub.state.cov)
    np.testing.assert_array_equal(packed._packed, before)
    # dataclasses.replace and indexing give plain (unpacked) states.
    assert dataclasses.replace(packed, mean=packed.mean + 1.0)._packed is None
    assert packed[0]._packed is None


def test_affine_transition_only_for_plain_models() -> None:
    imm_like = M.singer(0.5, np.array([0.1, 0.5]), 0.2)  # a batch of Phi
    assert K._affine_transition(imm_like, 13) is None
    assert K._affine_transition(M.current_statistical(0.5, 0.3), 13) is None  # drift U a_bar
    t = K._affine_transition(M.singer(0.5, 0.3, 0.2), 15)
    assert t is not None and t.shape == (15, 13) and not t.flags.writeable

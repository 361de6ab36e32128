"""The fast IMM paths equal their step-by-step references bit for bit.

``imm_horizon`` / ``imm_predict_n`` against ``n`` calls of :func:`imm_predict` and one
:func:`combine` per step (the formulation of the module docstring), and the batched
"imm-igauss" bank over ``M`` objects against ``M`` one-object banks fed the same
measurements: equal arrays (``assert_array_equal``), not equal to a tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest

from toolkit.tracking import kalman as K
from toolkit.tracking import models as M
from toolkit.tracking.bank import TrackerConfig, make_tracker
from toolkit.tracking.imm import IMMState, imm_horizon, imm_predict, imm_predict_n

TRANSITION = np.array([[0.9, 0.05, 0.05], [0.1, 0.8, 0.1], [0.05, 0.15, 0.8]])


def _reference_predict_n(state, transition, phi, q, n_steps, drift=None):  # type: ignore[no-untyped-def]
    means, covs, probs = [], [], []
    s = state
    for j in range(n_steps + 1):
        if j:
            s = imm_predict(s, transition, phi, q, drift)
        c = s.combined()
        means.append(c.mean)
        covs.append(c.cov)
        probs.append(s.probabilities)
    return np.stack(means, axis=-2), np.stack(covs, axis=-3), np.stack(probs, axis=-2)


def _random_state(rng: np.random.Generator, m: int) -> IMMState:
    a = rng.normal(size=(m, 3, 6, 6))
    cov = a @ a.swapaxes(-1, -2) + 0.1 * np.eye(6)
    mu = rng.dirichlet(np.ones(3), size=m)
    return IMMState(K.GaussianState(rng.normal(size=(m, 3, 6)) * 5.0, cov), mu)


@pytest.mark.parametrize("m", [1, 3, 7])
@pytest.mark.parametrize("n_steps", [0, 1, 5, 12])
def test_horizon_equals_the_step_by_step_recursion(m: int, n_steps: int) -> None:
    rng = np.random.default_rng(100 * m + n_steps)
    cs = M.current_statistical(0.5, np.array([0.05, 0.5, 2.0]))
    assert cs.u is not None
    phi = M.block_diag_2d(cs.phi)
    u = np.concatenate([cs.u, cs.u], axis=-1)
    acc_of = np.array([2, 2, 2, 5, 5, 5])
    q = rng.uniform(0.001, 0.5, size=(m, 3, 1, 1)) * M.block_diag_2d(cs.q_unit)

    def drift(x0: np.ndarray) -> np.ndarray:
        return u * x0[..., acc_of]

    for d in (None, drift):
        state = _random_state(rng, m)
        want = _reference_predict_n(state, TRANSITION, phi, q, n_steps, d)
        got = imm_predict_n(state, TRANSITION, phi, q, n_steps, d)
        for g, w in zip(got, want, strict=True):
            np.testing.assert_array_equal(g, w)
        h = imm_horizon(state, TRANSITION, phi, q, n_steps, d)
        np.testing.assert_array_equal(h.mean()[..., [0, 3]], want[0][..., [0, 3]])
        assert h.mode_covs().shape == (m, n_steps + 1, 3, 6, 6)


def _track(zs: np.ndarray, noise: float) -> list:  # type: ignore[type-arg]
    m = zs.shape[1]
    cfg = TrackerConfig(model="imm-igauss")
    bank = make_tracker(cfg, n_objects=m, dt=0.5, noise_std=noise)
    singles = [make_tracker(cfg, n_objects=1, dt=0.5, noise_std=noise) for _ in range(m)]
    out = []
    for z in zs:
        bank.step(z)
        for i, s in enumerate(singles):
            s.step(z[i : i + 1])
        out.append((bank, singles))
        p = bank.predict(5)
        e = bank.estimate()
        for i, s in enumerate(singles):
            ps, es = s.predict(5), s.estimate()
            for name in ("position", "position_cov", "mean", "cov"):
                np.testing.assert_array_equal(getattr(p, name)[i], getattr(ps, name)[0])
            for name in ("position", "velocity", "acceleration", "position_cov"):
                np.testing.assert_array_equal(getattr(e, name)[i], getattr(es, name)[0])
            np.testing.assert_array_equal(bank.sigma2[i], s.sigma2[0])  # type: ignore[attr-defined]
            np.testing.assert_array_equal(
                bank.mode_probabilities[i],  # type: ignore[attr-defined]
                s.mode_probabilities[0],  # type: ignore[attr-defined]
            )
    return out


@pytest.mark.parametrize("m", [2, 5])
def test_batched_bank_equals_one_bank_per_object(m: int) -> None:
    rng = np.random.default_rng(m)
    t = 0.5 * np.arange(40)[:, None, None]
    start = rng.uniform(-50, 50, size=(1, m, 2))
    vel = rng.uniform(-2, 2, size=(1, m, 2))
    turn = np.where(t > 10, 0.3 * (t - 10) ** 2, 0.0)
    zs = start + vel * t + turn * rng.uniform(-1, 1, size=(1, m, 2))
    _track(zs + rng.normal(0.0, 0.2, size=zs.shape), 0.2)


@pytest.mark.parametrize("model", ["imm-igauss", "igauss", "cv"])
def test_group_views_equal_one_bank_per_group(model: str) -> None:
    from toolkit.tracking.bank import TrackerGroup, TrackerView

    cfg = TrackerConfig(model=model)  # type: ignore[arg-type]
    rng = np.random.default_rng(7)
    sizes, stds = (1, 4), (0.02, 0.3)  # the target's std below min_measurement_std
    group = TrackerGroup(cfg, sizes=sizes, dt=0.5, noise_stds=stds)
    assert all(isinstance(v, TrackerView) for v in group.views) == (model == "imm-igauss")
    own = [make_tracker(cfg, n_objects=k, dt=0.5, noise_std=sd) for k, sd in zip(sizes, stds)]
    t = 0.5 * np.arange(30)[:, None, None]
    zs = rng.uniform(-20, 20, size=(1, 5, 2)) + rng.uniform(-1, 1, size=(1, 5, 2)) * t
    zs = zs + rng.normal(0.0, 0.3, size=zs.shape) + np.where(t > 5, 0.2 * (t - 5) ** 2, 0.0)
    for z in zs:
        parts = (z[:1], z[1:])
        group.step(parts)
        for bank, zz in zip(own, parts):
            bank.step(zz)
        for view, bank in zip(group.views, own):
            for n in (5, 3):
                pv, pb = view.predict(n), bank.predict(n)
                assert view.predict(n) is pv
                for name in ("position", "mean", "position_cov", "cov"):
                    np.testing.assert_array_equal(getattr(pv, name), getattr(pb, name))
            ev, eb = view.estimate(), bank.estimate()
            for name in ("position", "velocity", "acceleration", "position_cov"):
                np.testing.assert_array_equal(getattr(ev, name), getattr(eb, name))
                assert not getattr(ev, name).flags.writeable


def test_group_refuses_bad_sizes() -> None:
    from toolkit.tracking.bank import TrackerGroup

    with pytest.raises(ValueError, match="sizes"):
        TrackerGroup(TrackerConfig(model="imm-igauss"), sizes=(1, 0), dt=0.5, noise_stds=(0.1, 0.1))
    with pytest.raises(ValueError, match="dt"):
        TrackerGroup(TrackerConfig(model="imm-igauss"), sizes=(1,), dt=0.0, noise_stds=(0.1,))


def test_horizon_first_step_equals_imm_predict() -> None:
    rng = np.random.default_rng(11)
    cs = M.current_statistical(0.5, np.array([0.05, 0.5, 2.0]))
    phi = M.block_diag_2d(cs.phi)
    q = rng.uniform(0.001, 0.5, size=(4, 3, 1, 1)) * M.block_diag_2d(cs.q_unit)
    state = _random_state(rng, 4)
    h = imm_horizon(state, TRANSITION, phi, q, 5)
    one = imm_predict(state, TRANSITION, phi, q)
    np.testing.assert_array_equal(h.mode_means[:, 1], one.modes.mean)
    np.testing.assert_array_equal(h.mode_covs()[:, 1], one.modes.cov)
    np.testing.assert_array_equal(h.probabilities[:, 1], one.probabilities)


@pytest.mark.parametrize("read", ["position", "position_cov", "none"])
def test_bank_step_reusing_the_prediction_equals_a_bank_never_asked(read: str) -> None:
    """step() takes its IMM prediction from the planner's horizon when that was computed from
    the same state: every output equals the one of a bank that was never asked to predict."""
    cfg = TrackerConfig(model="imm-igauss")
    rng = np.random.default_rng(5)
    asked = make_tracker(cfg, n_objects=3, dt=0.5, noise_std=0.2)
    quiet = make_tracker(cfg, n_objects=3, dt=0.5, noise_std=0.2)
    t = 0.5 * np.arange(40)[:, None, None]
    zs = rng.uniform(-9, 9, size=(1, 3, 2)) + rng.uniform(-1, 1, size=(1, 3, 2)) * t
    zs = zs + np.where(t > 8, 0.4 * (t - 8) ** 2, 0.0) * rng.uniform(-1, 1, size=(1, 3, 2))
    for z in zs + rng.normal(0.0, 0.2, size=zs.shape):
        asked.step(z)
        quiet.step(z)
        if read != "none":
            getattr(asked.predict(5), read)
        np.testing.assert_array_equal(asked.sigma2, quiet.sigma2)  # type: ignore[attr-defined]
        a, b = asked.state, quiet.state  # type: ignore[attr-defined]
        np.testing.assert_array_equal(a.modes.mean, b.modes.mean)
        np.testing.assert_array_equal(a.modes.cov, b.modes.cov)
        np.testing.assert_array_equal(a.probabilities, b.probabilities)


def test_bank_estimate_equals_the_combined_state() -> None:
    cfg = TrackerConfig(model="imm-igauss")
    rng = np.random.default_rng(9)
    tb = make_tracker(cfg, n_objects=3, dt=0.5, noise_std=0.2)
    for z in rng.normal(size=(12, 3, 2)).cumsum(axis=0):
        tb.step(z)
        est = tb.estimate()
        comb = tb.state.combined()  # type: ignore[attr-defined]
        np.testing.assert_array_equal(est.position, comb.mean[:, [0, 3]])
        np.testing.assert_array_equal(est.velocity, comb.mean[:, [1, 4]])
        np.testing.assert_array_equal(est.acceleration, comb.mean[:, [2, 5]])
        np.testing.assert_array_equal(est.position_cov, comb.cov[:, [0, 3]][:, :, [0, 3]])
        assert not est.position_cov.flags.writeable
        with pytest.raises(AttributeError, match="read-only"):
            est.position = est.position  # type: ignore[misc]


def _reference_update(prior: IMMState, z: np.ndarray, h: np.ndarray, r: np.ndarray) -> tuple:  # type: ignore[type-arg]
    """imm_update as first written: S^-1 by _inv_small, log det S recomputed."""
    from toolkit.tracking.kalman import _eye, _inv_small

    x, p = prior.modes.mean, prior.modes.cov
    ht = h.swapaxes(-1, -2)
    innov = z[..., None, :] - (h @ x[..., :, None])[..., 0]
    pht = p @ ht
    s = h @ pht + r
    s_inv = _inv_small(s)
    k = pht @ s_inv
    x_new = x + (k @ innov[..., :, None])[..., 0]
    a = _eye(x.shape[-1]) - k @ h
    p_new = a @ p @ a.swapaxes(-1, -2)
    p_new += k @ r @ k.swapaxes(-1, -2)
    p_new += p_new.swapaxes(-1, -2).copy()
    p_new *= 0.5
    nis = np.add.reduce(innov * (s_inv @ innov[..., :, None])[..., 0], axis=-1)
    logdet = np.log(s[..., 0, 0] * s[..., 1, 1] - s[..., 0, 1] * s[..., 1, 0])
    loglik = -0.5 * (nis + logdet + 2 * np.log(2.0 * np.pi))
    with np.errstate(divide="ignore"):
        logpost = np.log(prior.probabilities) + loglik
    logpost -= np.maximum.reduce(logpost, axis=-1, keepdims=True)
    post = np.exp(logpost)
    post /= np.add.reduce(post, axis=-1, keepdims=True)
    return x_new, p_new, post, innov, s, loglik


@pytest.mark.parametrize("m", [1, 4])
def test_update_equals_its_reference(m: int) -> None:
    from toolkit.tracking.imm import imm_update

    rng = np.random.default_rng(21 + m)
    h = np.zeros((2, 6))
    h[0, 0] = h[1, 3] = 1.0
    for r in (0.04 * np.eye(2), rng.uniform(0.01, 0.2, size=(m, 1, 1, 1)) * np.eye(2)):
        prior = _random_state(rng, m)
        z = rng.normal(size=(m, 2)) * 5.0
        got = imm_update(prior, z, h, r, validate=False)
        want = _reference_update(prior, z, h, r)
        for g, w in zip(
            (got.state.modes.mean, got.state.modes.cov, got.state.probabilities,
             got.innovation, got.innovation_cov, got.log_likelihood),
            want,
            strict=True,
        ):  # fmt: skip
            np.testing.assert_array_equal(g, w)

"""The compiled IMM (toolkit.tracking._imm_kernel) equals the numpy IMM to rounding.

Against :func:`imm_horizon` / :func:`imm_update` on random states (every output), and a whole
"imm-igauss" bank run both ways on the same measurements. The tolerance is rounding
(``rtol=1e-12``): numpy's batched matmul sums in BLAS's order, the kernel in index order.
"""

from __future__ import annotations

import numpy as np
import pytest

from toolkit.native import _toolchain
from toolkit.tracking import _imm_kernel
from toolkit.tracking import imm_bank as imm_bank_mod
from toolkit.tracking import kalman as K
from toolkit.tracking import models as M
from toolkit.tracking.bank import TrackerConfig, make_tracker
from toolkit.tracking.imm import IMMState, imm_horizon, imm_update

TRANSITION = np.array([[0.9, 0.05, 0.05], [0.1, 0.8, 0.1], [0.05, 0.15, 0.8]])
ACC_OF = np.array([2, 2, 2, 5, 5, 5])
RTOL = 1e-12

pytestmark = pytest.mark.skipif(
    _imm_kernel.unavailable() is not None, reason=str(_imm_kernel.unavailable())
)


def _close(got: np.ndarray, want: np.ndarray) -> None:
    scale = max(1.0, float(np.max(np.abs(want)))) if want.size else 1.0
    np.testing.assert_allclose(got, want, rtol=RTOL, atol=RTOL * scale)


def _models() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    cs = M.current_statistical(0.5, np.array([0.05, 0.5, 2.0]))
    assert cs.u is not None
    return (
        M.block_diag_2d(cs.phi),
        np.concatenate([cs.u, cs.u], axis=-1),
        M.block_diag_2d(cs.q_unit),
    )


def _random_state(rng: np.random.Generator, m: int) -> IMMState:
    a = rng.normal(size=(m, 3, 6, 6))
    cov = a @ a.swapaxes(-1, -2) + 0.1 * np.eye(6)
    mu = rng.dirichlet(np.ones(3), size=m)
    mu[0] = [1.0, 0.0, 0.0]  # a zero probability: the mixing's c_j = 0 branch
    return IMMState(K.GaussianState(rng.normal(size=(m, 3, 6)) * 5.0, cov), mu)


def _h(m: int) -> np.ndarray:
    h = np.zeros((m, 6))
    h[0, 0] = 1.0
    if m == 2:
        h[1, 3] = 1.0
    return h


@pytest.mark.parametrize("m", [1, 3, 7])
@pytest.mark.parametrize("n_steps", [0, 1, 5, 12])
@pytest.mark.parametrize("drift", [False, True])
def test_horizon_equals_numpy(m: int, n_steps: int, drift: bool) -> None:
    rng = np.random.default_rng(100 * m + n_steps + drift)
    phi, u, q_unit = _models()
    q = rng.uniform(0.001, 0.5, size=(m, 3, 1, 1)) * q_unit
    state = _random_state(rng, m)
    kern = _imm_kernel.imm_kernel(TRANSITION, phi, u if drift else None, ACC_OF, _h(2))
    assert kern is not None

    def fn(x0: np.ndarray) -> np.ndarray:
        return u * x0[..., ACC_OF]

    want = imm_horizon(state, TRANSITION, phi, q, n_steps, fn if drift else None)
    got = kern.horizon(state, q, n_steps)
    _close(got.mode_means, want.mode_means)
    _close(got.probabilities, want.probabilities)
    _close(got.mode_covs(), want.mode_covs())
    _close(got.mean(), want.mean())
    _close(got.cov(), want.cov())
    # A shared q (r, n, n) broadcasts like numpy's.
    _close(kern.horizon(state, q[0], n_steps).cov(), imm_horizon(
        state, TRANSITION, phi, q[0], n_steps, fn if drift else None).cov())  # fmt: skip


@pytest.mark.parametrize("meas", [1, 2])
@pytest.mark.parametrize("per_object_r", [False, True])
def test_update_equals_numpy(meas: int, per_object_r: bool) -> None:
    rng = np.random.default_rng(10 * meas + per_object_r)
    phi, u, _ = _models()
    m = 4
    prior = _random_state(rng, m)
    z = rng.normal(size=(m, meas)) * 5.0
    if per_object_r:
        r = np.stack([s**2 * np.eye(meas) for s in rng.uniform(0.1, 2.0, size=m)])[:, None]
    else:
        r = 0.3**2 * np.eye(meas)
    kern = _imm_kernel.imm_kernel(TRANSITION, phi, u, ACC_OF, _h(meas))
    assert kern is not None
    want = imm_update(prior, z, _h(meas), r)
    got = kern.update(prior, z, r)
    _close(got.state.modes.mean, want.state.modes.mean)
    _close(got.state.modes.cov, want.state.modes.cov)
    _close(got.state.probabilities, want.state.probabilities)
    _close(got.innovation, want.innovation)
    _close(got.innovation_cov, want.innovation_cov)
    _close(got.log_likelihood, want.log_likelihood)
    np.testing.assert_array_equal(got.state.modes.cov, got.state.modes.cov.swapaxes(-1, -2))


def test_kernel_refuses_wrong_shapes() -> None:
    phi, u, _ = _models()
    kern = _imm_kernel.imm_kernel(TRANSITION, phi, u, ACC_OF, _h(2))
    assert kern is not None
    state = _random_state(np.random.default_rng(0), 2)
    with pytest.raises(ValueError, match="q must be"):
        kern.horizon(state, np.zeros((5, 3, 6, 6)), 3)
    with pytest.raises(ValueError, match="z must be"):
        kern.update(state, np.zeros((2, 3)), np.eye(2))
    with pytest.raises(ValueError, match="R must be"):
        kern.update(state, np.zeros((2, 2)), np.eye(3))
    with pytest.raises(ValueError, match="h"):
        _imm_kernel.IMMKernel(
            TRANSITION, phi, u, ACC_OF, np.zeros((3, 6)), _imm_kernel._functions()
        )


def _run_bank(zs: np.ndarray, stds: tuple[float, ...] | None) -> list[tuple[np.ndarray, ...]]:
    cfg = TrackerConfig(model="imm-igauss")
    bank = imm_bank_mod.IMMBank(
        cfg, n_objects=zs.shape[1], dt=0.5, noise_std=0.2, object_noise_std=stds
    )
    out = []
    for z in zs:
        bank.step(z)
        p = bank.predict(5)
        e = bank.estimate()
        out.append((p.position, p.position_cov, p.cov, e.position, e.velocity, bank.sigma2,
                    bank.mode_probabilities))  # fmt: skip
    return out


@pytest.mark.parametrize("stds", [None, (0.05, 0.3, 1.0)])
def test_bank_episode_equals_the_numpy_bank(
    monkeypatch: pytest.MonkeyPatch, stds: tuple[float, ...] | None
) -> None:
    """A bank's whole run (40 steps, manoeuvres, fuzzy lambda and Eq. 15 feeding back) agrees
    with the numpy bank's to rounding: the compiled IMM and adaptation change no estimate."""
    rng = np.random.default_rng(3)
    t = 0.5 * np.arange(40)[:, None, None]
    zs = rng.uniform(-30, 30, size=(1, 3, 2)) + rng.uniform(-2, 2, size=(1, 3, 2)) * t
    zs = zs + np.where(t > 8, 0.3 * (t - 8) ** 2, 0.0) * rng.uniform(-1, 1, size=(1, 3, 2))
    zs = zs + rng.normal(0.0, 0.2, size=zs.shape)
    compiled = _run_bank(zs, stds)
    monkeypatch.setattr(imm_bank_mod, "imm_kernel", lambda *a, **k: None)
    monkeypatch.setattr(imm_bank_mod, "igauss_kernel", lambda *a, **k: None)
    numpy_ = _run_bank(zs, stds)
    for a, b in zip(compiled, numpy_, strict=True):
        for x, y in zip(a, b, strict=True):
            np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-9)


def test_compile_disabled_falls_back_to_numpy(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("AUVOA_COMPILE", "0")
    _toolchain.forget()
    try:
        assert "AUVOA_COMPILE" in str(_imm_kernel.unavailable())
        bank = make_tracker(TrackerConfig(model="imm-igauss"), n_objects=2, dt=0.5, noise_std=0.2)
        assert bank._kernel is None  # type: ignore[attr-defined]
        assert bank._adapt is None  # type: ignore[attr-defined]
        bank.step(np.zeros((2, 2)))
        bank.step(np.ones((2, 2)))
        assert bank.predict(3).cov.shape == (2, 4, 6, 6)
    finally:
        monkeypatch.delenv("AUVOA_COMPILE")
        _toolchain.forget()
    assert _imm_kernel.unavailable() is None

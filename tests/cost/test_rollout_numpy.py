"""The fast numpy branch of ``vehicle.rollout`` against the reference formulas it replaces.

The cost's batched evaluation runs through this branch, so it is pinned here: the same values
as the straightforward ``heading_error``-based expression, for every broadcasting shape and for
saturated, unsaturated and mixed heading errors.
"""

import zlib

import numpy as np
import pytest

from toolkit.ops import NUMPY, wrap_angle
from toolkit.vehicle import (
    VehicleParams,
    _simpson_weights,
    heading_error,
    rollout,
    rollout_sequence_numpy,
)


def _reference(x, y, psi, v, psi_c, v_c, *, dt, n_steps, params, substeps):
    """The textbook form: trailing node axis, heading_error() as written."""
    tn, W = _simpson_weights(n_steps, substeps)
    t = tn * dt
    v_c = np.clip(v_c, 0.0, params.max_speed)
    e0 = wrap_angle(NUMPY, np.asarray(psi_c) - psi)
    e0_, v0_, vc_, psi_ = (np.asarray(a, dtype=float)[..., None] for a in (e0, v, v_c, psi))
    psi_t = psi_ + e0_ - heading_error(NUMPY, e0_, t, params.tau_psi, params.max_yaw_rate)
    v_t = vc_ + (v0_ - vc_) * np.exp(-t / params.tau_v)
    px = np.asarray(x)[..., None] + (v_t * np.cos(psi_t) @ W.T) * dt
    py = np.asarray(y)[..., None] + (v_t * np.sin(psi_t) @ W.T) * dt
    ends = 2 * substeps * np.arange(1, n_steps + 1)
    return px, py, psi_t[..., ends], v_t[..., ends]


@pytest.mark.parametrize("regime", ["unsaturated", "saturated", "mixed"])
@pytest.mark.parametrize("shape", [(), (7,), (3, 4)])
@pytest.mark.parametrize("substeps", [1, 3])
def test_fast_numpy_rollout_matches_reference(regime, shape, substeps):
    rng = np.random.default_rng(zlib.crc32(repr((regime, shape, substeps)).encode()))
    params = VehicleParams(tau_psi=0.8, tau_v=1.3, max_yaw_rate=0.6, max_speed=2.5)
    span = {"unsaturated": 0.4, "saturated": 3.0, "mixed": 1.5}[regime]
    lo = {"unsaturated": 0.0, "saturated": 0.6, "mixed": 0.0}[regime]
    mag = rng.uniform(lo, span, shape)
    psi = 0.3
    psi_c = psi + np.where(rng.random(shape) < 0.5, -1.0, 1.0) * mag
    v_c = rng.uniform(-0.5, 3.0, shape)  # includes speeds the model clips
    kw = dict(dt=0.5, n_steps=5, params=params, substeps=substeps)
    got = rollout(NUMPY, 1.0, -2.0, psi, 0.7, psi_c, v_c, **kw)
    ref = _reference(1.0, -2.0, psi, 0.7, psi_c, v_c, **kw)
    for g, r in zip(got, ref):
        assert g.shape == r.shape == (*shape, 5)
        np.testing.assert_allclose(g, r, rtol=0, atol=1e-13)


@pytest.mark.parametrize(
    "shapes",
    [
        # x, y, psi, v, psi_c, v_c
        ((4, 1), (1, 5), (4, 5), (5,), (4, 1), ()),
        ((6,), (), (), (), (), ()),
        ((), (), (), (3,), (), (3,)),
        ((2, 3), (2, 3), (2, 3), (2, 3), (2, 3), (2, 3)),
    ],
)
def test_fast_numpy_rollout_keeps_each_outputs_broadcast_shape(shapes):
    rng = np.random.default_rng(3)
    x, y, psi, v, psi_c, v_c = (
        rng.uniform(-3.0, 3.0, s) if i in (2, 4) else rng.uniform(0.0, 2.0, s)
        for i, s in enumerate(shapes)
    )
    kw = dict(dt=0.25, n_steps=3, params=VehicleParams(), substeps=2)
    got = rollout(NUMPY, x, y, psi, v, psi_c, v_c, **kw)
    ref = _reference(x, y, psi, v, psi_c, v_c, **kw)
    for g, r in zip(got, ref):
        assert g.shape == r.shape
        np.testing.assert_allclose(g, r, rtol=0, atol=1e-13)


def _chained(x, y, psi, v, psi_c, v_c, *, dt, params, substeps):
    """N one-step rollout() calls, each starting where the last ended (the definition)."""
    cols = [[], [], [], []]
    for j in range(psi_c.shape[0]):
        out = rollout(
            NUMPY, x, y, psi, v, psi_c[j], v_c[j], dt=dt, n_steps=1, params=params,
            substeps=substeps,
        )  # fmt: skip
        x, y, psi, v = (o[..., 0] for o in out)
        for c, val in zip(cols, (x, y, psi, v)):
            c.append(val)
    return tuple(np.stack(c) for c in cols)


@pytest.mark.parametrize("regime", ["unsaturated", "saturated", "mixed"])
@pytest.mark.parametrize("substeps", [1, 2])
@pytest.mark.parametrize("b", [1, 6])
def test_sequence_rollout_equals_chained_one_step_rollouts(regime, substeps, b):
    rng = np.random.default_rng(zlib.crc32(repr((regime, substeps, b, "seq")).encode()))
    params = VehicleParams(tau_psi=0.8, tau_v=1.3, max_yaw_rate=0.6, max_speed=2.5)
    n = 12
    span = {"unsaturated": 0.3, "saturated": 3.0, "mixed": 1.2}[regime]
    psi_c = 0.4 + np.cumsum(rng.uniform(-span, span, (n, b)), axis=0) * 0.3
    if regime == "saturated":
        psi_c = 0.4 + rng.uniform(-3.0, 3.0, (n, b))
    v_c = rng.uniform(-0.5, 3.0, (n, b))  # includes speeds the model clips
    x0, y0 = rng.uniform(-5.0, 5.0, b), rng.uniform(-5.0, 5.0, b)
    kw = dict(dt=0.5, params=params, substeps=substeps)
    got = rollout_sequence_numpy(x0, y0, 0.4, 0.9, psi_c, v_c, **kw)
    ref = _chained(x0, y0, np.full(b, 0.4), np.full(b, 0.9), psi_c, v_c, **kw)
    for g, r in zip(got, ref, strict=True):
        assert g.shape == r.shape == (n, b)
        np.testing.assert_allclose(g, r, rtol=1e-13, atol=1e-13)


def test_sequence_rollout_rows_are_independent_and_nan_stays_in_its_row():
    rng = np.random.default_rng(11)
    params = VehicleParams()
    psi_c = rng.uniform(-2.0, 2.0, (8, 5))
    v_c = rng.uniform(0.0, 2.0, (8, 5))
    psi_c[3, 2] = np.nan
    kw = dict(dt=0.5, params=params, substeps=1)
    full = rollout_sequence_numpy(0.0, 0.0, 0.1, 1.0, psi_c, v_c, **kw)
    assert np.isnan(full[0][3:, 2]).all() and np.isfinite(full[0][:, [0, 1, 3, 4]]).all()
    for col in (0, 4):
        one = rollout_sequence_numpy(0.0, 0.0, 0.1, 1.0, psi_c[:, [col]], v_c[:, [col]], **kw)
        for a, o in zip(full, one, strict=True):
            np.testing.assert_allclose(a[:, col], o[:, 0], rtol=1e-14, atol=1e-14)


def test_sequence_rollout_rejects_bad_shapes_and_step():
    p = VehicleParams()
    with pytest.raises(ValueError, match="shape"):
        rollout_sequence_numpy(0.0, 0.0, 0.0, 1.0, np.zeros(3), np.zeros(3), dt=0.5, params=p)
    with pytest.raises(ValueError, match="dt"):
        rollout_sequence_numpy(0.0, 0.0, 0.0, 1.0, np.zeros((3, 1)), np.zeros((3, 1)), dt=0.0,
                               params=p)  # fmt: skip

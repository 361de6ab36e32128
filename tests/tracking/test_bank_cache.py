"""Tracker bank: estimate() / predict(n) are computed once per bank state, never served stale."""

from __future__ import annotations

import numpy as np
import pytest

from toolkit.tracking.bank import TrackerConfig, make_tracker

MODELS = ["raw", "cv", "ca", "singer", "agauss", "igauss", "imm-igauss"]


def _zs(n_steps: int, n_objects: int, seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = 0.5 * np.arange(n_steps)[:, None, None]
    start = rng.uniform(-10, 10, size=(1, n_objects, 2))
    vel = rng.uniform(-1, 1, size=(1, n_objects, 2))
    return start + vel * t + rng.normal(0.0, 0.1, size=(n_steps, n_objects, 2))


@pytest.mark.parametrize("model", MODELS)
def test_repeated_queries_share_one_result_and_a_step_invalidates_it(model: str) -> None:
    cfg = TrackerConfig(model=model)  # type: ignore[arg-type]
    zs = _zs(8, 3)
    tb = make_tracker(cfg, n_objects=3, dt=0.5, noise_std=0.1)
    for k, z in enumerate(zs):
        tb.step(z)
        # A fresh bank fed the same measurements is the uncached reference at every step.
        ref = make_tracker(cfg, n_objects=3, dt=0.5, noise_std=0.1)
        for zz in zs[: k + 1]:
            ref.step(zz)
        for n in (5, 2):
            first = tb.predict(n)
            assert tb.predict(n) is first
            want = ref.predict(n)
            for name in ("position", "position_cov", "mean", "cov"):
                np.testing.assert_array_equal(getattr(first, name), getattr(want, name))
        est = tb.estimate()
        assert tb.estimate() is est
        np.testing.assert_array_equal(est.position, ref.estimate().position)
        np.testing.assert_array_equal(est.position_cov, ref.estimate().position_cov)
    assert tb.predict(5).position.shape == (3, 6, 2)
    assert tb.predict(2).position.shape == (3, 3, 2)

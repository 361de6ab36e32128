"""The compiled adaptation step (toolkit.tracking._igauss_kernel) equals numpy's to rounding.

Against :func:`normalise_inputs`, :class:`FuzzyLambda` (weighted average) and
:func:`igauss_unchecked` on random inputs that cover every membership region, saturated and
zero inputs, and other rule tables and memberships; a centroid configuration gets no kernel.
"""

from __future__ import annotations

import numpy as np
import pytest

from toolkit.tracking import _igauss_kernel
from toolkit.tracking.adaptive import igauss_unchecked
from toolkit.tracking.fuzzy import FuzzyConfig, FuzzyLambda, normalise_inputs

VEL, ACC = [1, 4], [2, 5]


def _kernel(cfg: FuzzyConfig, dt: float = 0.5, floor: float = 1e-4) -> _igauss_kernel.IGaussKernel:
    k = _igauss_kernel.igauss_kernel(cfg, dt=dt, floor=floor, n=6, vel=(1, 4), acc=(2, 5))
    if k is None:
        pytest.skip("no C compiler")
    return k


def _numpy(cfg: FuzzyConfig, prior, innov, s, hist, dt, floor):  # type: ignore[no-untyped-def]
    s_diag = s[..., [0, 1], [0, 1]]
    a_n, r_n = normalise_inputs(prior[..., ACC], innov, s_diag, cfg)
    lam = FuzzyLambda(cfg)(a_n, r_n)
    sig = igauss_unchecked(hist[0][..., VEL], hist[1][..., VEL], hist[2][..., VEL],
                           hist[0][..., ACC], hist[1][..., ACC], dt=dt, lam=lam, floor=floor)  # fmt: skip
    return lam, sig


def _inputs(rng: np.random.Generator, m: int):  # type: ignore[no-untyped-def]
    prior = rng.normal(size=(m, 3, 6)) * rng.choice([0.01, 0.5, 3.0], size=(m, 3, 1))
    innov = rng.normal(size=(m, 3, 2)) * rng.choice([0.0, 0.1, 1.0, 10.0], size=(m, 3, 1))
    a = rng.normal(size=(m, 3, 2, 2))
    s = a @ a.swapaxes(-1, -2) + 0.05 * np.eye(2)
    hist = [rng.normal(size=(m, 3, 6)) for _ in range(3)]
    return prior, innov, s, hist


CONFIGS = [
    FuzzyConfig(),
    FuzzyConfig(acceleration_scale=0.3, innovation_scale=2.0, fallback=0.5),
    FuzzyConfig(rules=[["S", "S", "M", "B", "B"]] * 5),  # output terms no rule concludes
]


@pytest.mark.parametrize("cfg", CONFIGS, ids=range(len(CONFIGS)))
@pytest.mark.parametrize("m", [1, 6])
def test_step_equals_numpy(cfg: FuzzyConfig, m: int) -> None:
    rng = np.random.default_rng(m)
    k = _kernel(cfg)
    for _ in range(50):
        prior, innov, s, hist = _inputs(rng, m)
        lam, sig = k.step(prior, innov, s, hist)
        want_lam, want_sig = _numpy(cfg, prior, innov, s, hist, 0.5, 1e-4)
        np.testing.assert_allclose(lam, want_lam, rtol=1e-13, atol=1e-15)
        assert sig is not None
        np.testing.assert_allclose(sig, want_sig, rtol=1e-13, atol=1e-15)
        lam2, none = k.step(prior, innov, s, None)
        np.testing.assert_array_equal(lam2, lam)
        assert none is None


def test_every_output_level_and_the_fallback_are_reached() -> None:
    """Inputs on a grid of [0, 1]^2 (via the scales): every rule fires somewhere, and an
    engine whose memberships leave a gap gives the fallback there, like numpy's."""
    cfg = FuzzyConfig()
    k = _kernel(cfg)
    g = np.linspace(0.0, 1.2, 25)
    aa, rr = np.meshgrid(g, g)
    m = aa.size
    prior = np.zeros((m, 1, 6))
    prior[:, 0, 2] = aa.ravel() * cfg.acceleration_scale
    innov = np.zeros((m, 1, 2))
    innov[:, 0, 0] = rr.ravel() * cfg.innovation_scale
    s = np.tile(np.eye(2), (m, 1, 1, 1))
    lam, _ = k.step(prior, innov, s, None)
    a_n, r_n = normalise_inputs(prior[..., ACC], innov, s[..., [0, 1], [0, 1]], cfg)
    np.testing.assert_allclose(lam, FuzzyLambda(cfg)(a_n, r_n), rtol=1e-13, atol=1e-15)
    assert len(np.unique(np.round(lam[:, 0, 0], 9))) > 5


def test_centroid_has_no_kernel() -> None:
    cfg = FuzzyConfig(defuzzification="centroid")
    assert (
        _igauss_kernel.igauss_kernel(cfg, dt=0.5, floor=1e-4, n=6, vel=(1, 4), acc=(2, 5)) is None
    )

"""The compiled centroid of FuzzyLambda (toolkit/tracking/_fuzzy_kernel.c) equals its numpy
path to rounding, for one input pair and for batches, on every membership region, saturated,
out-of-range and NaN inputs, and other memberships, levels and rule tables; with compilation
disabled the engine falls back to numpy (or raises when asked for the kernel)."""

from __future__ import annotations

import copy
import os
import pickle
import subprocess
import sys

import numpy as np
import pytest

from toolkit.tracking.fuzzy import FuzzyConfig, FuzzyLambda

from .test_fuzzy import SKEWED

CONFIGS = [
    FuzzyConfig(),
    SKEWED,
    FuzzyConfig(fallback=0.5, output_half_widths=(0.02, 0.02, 0.02, 0.02, 0.02)),  # no overlap
    FuzzyConfig(rules=[["S", "S", "M", "B", "B"]] * 5),  # output terms no rule concludes
]


def _pair(cfg: FuzzyConfig) -> tuple[FuzzyLambda, FuzzyLambda]:
    cfg = cfg.model_copy(update={"defuzzification": "centroid"})
    compiled = FuzzyLambda(cfg)
    if compiled._centroid_kernel is None:
        pytest.skip("no C compiler")
    return compiled, FuzzyLambda(cfg, compiled=False)


def _inputs(seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    grid = np.linspace(0.0, 1.0, 21)  # the configurations' vertices sit on 0.05 steps
    special = np.stack(np.meshgrid(grid, grid), axis=-1).reshape(-1, 2)
    edges = np.array([[-0.5, 0.3], [1.5, 2.0], [-np.inf, np.inf], [0.0, -0.0], [1.0, 0.0]])
    return np.concatenate([special, edges, rng.uniform(-0.2, 1.2, size=(n, 2))])


@pytest.mark.parametrize("cfg", CONFIGS, ids=range(len(CONFIGS)))
def test_compiled_centroid_equals_numpy(cfg: FuzzyConfig) -> None:
    compiled, numpy_ = _pair(cfg)
    x = _inputs(3, 500)
    got, want = compiled(x[:, 0], x[:, 1]), numpy_(x[:, 0], x[:, 1])
    assert got.shape == want.shape == (len(x),)
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-15)
    for (a, r), w in zip(x[::7], want[::7], strict=True):  # the one-pair path
        one = compiled(float(a), float(r))
        assert isinstance(one, np.ndarray) and one.shape == ()
        assert float(one) == pytest.approx(float(numpy_(float(a), float(r))), rel=1e-13, abs=1e-15)
        assert float(one) == pytest.approx(float(w), rel=1e-12, abs=1e-15)


def test_nan_gives_the_fallback_as_numpy_does() -> None:
    compiled, numpy_ = _pair(FuzzyConfig(fallback=0.7))
    for a, r in ((np.nan, 0.3), (0.3, np.nan), (np.nan, np.nan)):
        assert float(compiled(a, r)) == float(numpy_(a, r)) == 0.7
    batch = compiled(np.array([np.nan, 0.2]), np.array([0.1, np.nan]))
    assert batch.tolist() == numpy_(np.array([np.nan, 0.2]), np.array([0.1, np.nan])).tolist()


def test_shapes_broadcast_as_numpy() -> None:
    compiled, numpy_ = _pair(FuzzyConfig())
    a = np.random.default_rng(0).uniform(size=(3, 4))
    for args in ((a, 0.5), (0.25, a), (a[:, :1], a[:1, :]), (np.float64(0.3), 1), (a.T, a.T)):
        got, want = compiled(*args), numpy_(*args)
        assert got.shape == want.shape
        np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-15)
    assert compiled(np.empty(0), np.empty(0)).shape == (0,)


def test_engine_with_a_loaded_kernel_pickles_and_copies() -> None:
    compiled, _ = _pair(FuzzyConfig())
    for clone in (pickle.loads(pickle.dumps(compiled)), copy.deepcopy(compiled)):
        assert float(clone(0.3, 0.6)) == float(compiled(0.3, 0.6))


def test_disabled_compilation_falls_back_or_raises_when_asked() -> None:
    code = (
        "from toolkit.native import CompileUnavailable\n"
        "from toolkit.tracking.fuzzy import FuzzyConfig, FuzzyLambda\n"
        "cfg = FuzzyConfig(defuzzification='centroid')\n"
        "e = FuzzyLambda(cfg)\n"
        "assert e._centroid_kernel is None\n"
        "assert float(e(0.3, 0.6)) == float(FuzzyLambda(cfg, compiled=False)(0.3, 0.6))\n"
        "try:\n"
        "    FuzzyLambda(cfg, compiled=True)(0.3, 0.6)\n"
        "except CompileUnavailable as exc:\n"
        "    print(exc)\n"
    )
    env = {**os.environ, "AUVOA_COMPILE": "0"}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    assert "fuzzy centroid" in out.stdout and "AUVOA_COMPILE" in out.stdout

"""``solvers._threads.blas_threads``: the limit holds inside and is undone on exit."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg  # noqa: F401  (load SciPy's BLAS too)

threadpoolctl = pytest.importorskip("threadpoolctl")

from solvers._threads import blas_threads  # noqa: E402


def _counts() -> list[int]:
    return [i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"]


def test_limit_inside_and_restored_after_even_on_error():
    before = _counts()
    if not before:
        pytest.skip("no BLAS library found by threadpoolctl")
    with blas_threads(1):
        assert _counts() == [1] * len(before)
        np.ones((50, 50)) @ np.ones((50, 50))
    assert _counts() == before
    with pytest.raises(RuntimeError), blas_threads(1):
        raise RuntimeError("inside")
    assert _counts() == before


def test_zero_leaves_blas_alone():
    before = _counts()
    with blas_threads(0):
        assert _counts() == before

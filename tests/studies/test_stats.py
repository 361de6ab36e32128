"""Intervals respect their quantity: rates stay in [0, 1], non-negative means stay >= 0."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as sps

from studies.stats import METHODS, bootstrap_ci, mean_ci, method_for, metric_ci, wilson


def test_bootstrap_interval_of_two_non_negative_values_is_not_below_zero():
    m, lo, hi = bootstrap_ci([0.1, 5.0])
    assert m == pytest.approx(2.55)
    assert 0.0 <= lo <= m <= hi
    # The Student t interval of the same two values goes far below zero: the reason for it.
    assert mean_ci([0.1, 5.0])[1] < -20


def test_bootstrap_matches_scipy_and_is_deterministic():
    x = np.random.default_rng(3).exponential(2.0, size=12)
    a = bootstrap_ci(list(x))
    assert a == bootstrap_ci(list(x))
    ref = sps.bootstrap((x,), np.mean, n_resamples=9999, method="percentile",
                        rng=np.random.default_rng(20240101)).confidence_interval  # fmt: skip
    assert a[1] == pytest.approx(ref.low) and a[2] == pytest.approx(ref.high)
    assert x.min() <= a[1] < a[0] < a[2] <= x.max()


def test_bootstrap_degenerate_cases():
    assert bootstrap_ci([3.0]) == (3.0, 3.0, 3.0)
    assert bootstrap_ci([2.0, 2.0, 2.0]) == (2.0, 2.0, 2.0)
    assert all(math.isnan(v) for v in bootstrap_ci([float("nan"), None]))  # type: ignore[list-item]
    with pytest.raises(ValueError, match="level"):
        bootstrap_ci([1.0, 2.0], level=1.5)


@pytest.mark.parametrize(("k", "n"), [(0, 2), (2, 2), (1, 2), (0, 1), (7, 20)])
def test_wilson_stays_in_the_unit_interval(k, n):
    p, lo, hi = wilson(k, n)
    assert 0.0 <= lo <= p <= hi <= 1.0


def test_metric_ci_chooses_by_the_quantity_not_the_values():
    v = [0.1, 5.0]
    assert metric_ci("tracking_time_s", v) == bootstrap_ci(v)
    assert metric_ci("max_yaw_rate_radps", v)[1] >= 0.0
    assert metric_ci("min_clearance_m", v) == mean_ci(v)  # signed: negative in a collision
    assert METHODS[method_for("min_clearance_m")] == "Student t interval"
    assert METHODS[method_for("path_length_m")].startswith("percentile bootstrap")

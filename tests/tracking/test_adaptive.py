"""Eq. (14) and Eq. (15) variance laws."""

from __future__ import annotations

import numpy as np
import pytest

from toolkit.tracking.adaptive import variance_adaptive_gauss, variance_igauss


def test_eq14_values_and_floor() -> None:
    got = variance_adaptive_gauss(
        np.array([0.3, 0.1]), np.array([0.1, 0.1]), dt=0.5, b=2.0, floor=1e-3
    )
    np.testing.assert_allclose(got, [(0.2 / (0.5 * 2.0)) ** 2, 1e-3])


def test_eq15_values_and_floor() -> None:
    v, v1, v2 = np.array([1.0, 2.0]), np.array([0.9, 2.0]), np.array([0.7, 2.0])
    a, a1 = np.array([0.2, 0.0]), np.array([0.1, 0.0])
    got = variance_igauss(v, v1, v2, a, a1, dt=0.5, lam=np.array([0.4, 0.4]), floor=1e-4)
    jerk_v = (1.0 - 1.8 + 0.7) / 0.25
    jerk_a = 0.1 / 0.5
    np.testing.assert_allclose(got, [0.2 * (jerk_v**2 + jerk_a**2), 1e-4])


@pytest.mark.parametrize(
    ("kw", "name"), [({"dt": 0.0}, "dt"), ({"b": -1.0}, "b"), ({"floor": -1.0}, "floor")]
)
def test_eq14_bad_arguments(kw: dict[str, float], name: str) -> None:
    args = {"dt": 0.5, "b": 1.0, "floor": 0.0} | kw
    with pytest.raises(ValueError, match=name):
        variance_adaptive_gauss(np.zeros(2), np.zeros(2), **args)


def test_eq15_bad_lambda() -> None:
    z = np.zeros(2)
    with pytest.raises(ValueError, match="lam"):
        variance_igauss(z, z, z, z, z, dt=0.5, lam=np.array([0.1, -0.1]), floor=0.0)

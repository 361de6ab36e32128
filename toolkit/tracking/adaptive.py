"""Adaptive acceleration variance: Eq. (14) (adaptive Gauss) and Eq. (15) (I-Gauss).

Both laws set the next step's ``sigma_a^2`` (m^2/s^4) of the current-statistical model from
differences of the filtered estimates ``x(k|k)``. Both can be exactly zero (a track at
constant acceleration), and a zero process noise freezes the Kalman gain at zero, after
which the filter ignores every measurement; the result is therefore floored at a named
``floor`` (> 0 recommended).

Units: Eq. (15) adds a squared second difference of velocity over ``T^2`` (m^2/s^6) to a
squared first difference of acceleration over ``T`` (m^2/s^6) and calls the result an
acceleration variance; the coefficient ``lambda`` carries the missing ``s^2``. Eq. (14)
divides a squared acceleration difference by ``T^2 b^2``, so ``b`` carries ``1/s``.
Implemented literally; the docs list this under assumptions.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["variance_adaptive_gauss", "variance_igauss"]


def _check(name: str, value: Any, *, strict: bool) -> None:
    if type(value) is float or type(value) is int:  # the common case: no array round trip
        ok = math.isfinite(value) and (value > 0 if strict else value >= 0)
    else:
        v = np.asarray(value, dtype=float)
        # The methods: np.all() adds microseconds of dispatch a call.
        ok = bool(np.isfinite(v).all()) and bool((v > 0).all() if strict else (v >= 0).all())
    if not ok:
        raise ValueError(f"{name} must be finite and {'> 0' if strict else '>= 0'}, got {value!r}")


def variance_adaptive_gauss(
    acc: np.ndarray, acc_prev: np.ndarray, *, dt: float, b: float, floor: float
) -> np.ndarray:
    """Eq. (14): ``sigma_a^2 = (a(k) - a(k-1))^2 / (T^2 b^2)``, floored.

    Parameters
    ----------
    acc, acc_prev : numpy.ndarray
        Filtered accelerations ``a(k|k)`` and ``a(k-1|k-1)`` (m/s^2), any common shape
        (e.g. ``(M, 2)`` objects by axis).
    dt : float
        Sample time ``T`` (s), > 0.
    b : float
        Adaptive coefficient of the acceleration variance (Eq. 13), > 0.
    floor : float
        Variance floor (m^2/s^4), >= 0.

    Returns
    -------
    numpy.ndarray
        ``max(sigma_a^2, floor)``, same shape as ``acc``.
    """
    _check("dt", dt, strict=True)
    _check("b", b, strict=True)
    _check("floor", floor, strict=False)
    d = (np.asarray(acc, dtype=float) - np.asarray(acc_prev, dtype=float)) / (dt * b)
    return np.maximum(d * d, floor)


def variance_igauss(
    vel: np.ndarray,
    vel_prev: np.ndarray,
    vel_prev2: np.ndarray,
    acc: np.ndarray,
    acc_prev: np.ndarray,
    *,
    dt: float,
    lam: Any,
    floor: float,
) -> np.ndarray:
    """Eq. (15): ``sigma_a^2 = lambda / 2 [((v(k) - 2 v(k-1) + v(k-2)) / T^2)^2
    + ((a(k) - a(k-1)) / T)^2]``, floored.

    Parameters
    ----------
    vel, vel_prev, vel_prev2 : numpy.ndarray
        Filtered velocities at ``k``, ``k-1``, ``k-2`` (m/s), any common shape.
    acc, acc_prev : numpy.ndarray
        Filtered accelerations at ``k``, ``k-1`` (m/s^2), same shape.
    dt : float
        Sample time ``T`` (s), > 0.
    lam : float or numpy.ndarray
        Variance fuzzy adaptive coefficient ``lambda`` (>= 0), broadcastable to ``vel``
        (from :class:`toolkit.tracking.fuzzy.FuzzyLambda`, or a constant).
    floor : float
        Variance floor (m^2/s^4), >= 0.

    Returns
    -------
    numpy.ndarray
        ``max(sigma_a^2, floor)``, same shape as ``vel``.
    """
    _check("dt", dt, strict=True)
    _check("lam", lam, strict=False)
    _check("floor", floor, strict=False)
    return igauss_unchecked(
        np.asarray(vel, dtype=float),
        np.asarray(vel_prev, dtype=float),
        np.asarray(vel_prev2, dtype=float),
        np.asarray(acc, dtype=float),
        np.asarray(acc_prev, dtype=float),
        dt=dt,
        lam=np.asarray(lam, dtype=float),
        floor=floor,
    )


def igauss_unchecked(
    vel: np.ndarray,
    vel_prev: np.ndarray,
    vel_prev2: np.ndarray,
    acc: np.ndarray,
    acc_prev: np.ndarray,
    *,
    dt: float,
    lam: np.ndarray,
    floor: float,
) -> np.ndarray:
    """:func:`variance_igauss`'s arithmetic without its checks, for float arrays and a ``dt``,
    ``lam`` and ``floor`` already known valid (the tracker bank's per-sample step: its config
    is validated once, ``lam`` comes from the fuzzy engine)."""
    jerk_v = (vel - 2.0 * vel_prev + vel_prev2) / dt**2
    jerk_a = (acc - acc_prev) / dt
    return np.maximum(0.5 * lam * (jerk_v * jerk_v + jerk_a * jerk_a), floor)

"""Discrete per-axis motion models of Appendix A: CV, CA, Singer and current-statistical.

Every model is uncoupled across axes (Appendix A, first paragraph): a 2D track is two
independent 1D models. The per-axis state is ``[p, v, a]`` (m, m/s, m/s^2); the CV model's is
``[p, v]``. :func:`block_diag_2d` assembles the 2D matrices in the state order
``[x, vx, ax, y, vy, ay]`` (``[x, vx, y, vy]`` for CV).

A model is a :class:`DiscreteModel`: the transition matrix ``Phi``, the process-noise
covariance per unit variance parameter ``Q1`` (``Q = sigma2 * Q1``, exact because every
``Q`` here is linear in its variance parameter), the mean-acceleration input vector ``U`` of
the current-statistical model and the default ``sigma2``. ``alpha`` may be an array (one
maneuver frequency per IMM mode), and then ``phi``, ``q_unit`` and ``u`` carry its shape in
front.

The meaning of ``sigma2`` differs per model and is stated on each factory: CV and CA take
the power spectral density of the white driving noise (Eq. (A2)); Singer and the
current-statistical model take the acceleration variance ``sigma_a^2`` (Eq. (A13)-(A15)),
with the white-noise density ``2 alpha sigma_a^2`` folded into ``Q1``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from toolkit.tracking import _series as S

__all__ = [
    "DiscreteModel",
    "block_diag_2d",
    "constant_acceleration",
    "constant_velocity",
    "current_statistical",
    "position_measurement",
    "singer",
]


def _check_positive(name: str, value: Any) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.size == 0 or not np.all(np.isfinite(arr)) or not np.all(arr > 0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return arr


def _check_dt(dt: Any) -> float:
    if (
        not isinstance(dt, int | float | np.floating | np.integer)
        or not math.isfinite(dt)
        or dt <= 0
    ):
        raise ValueError(f"dt must be a finite float > 0, got {dt!r}")
    return float(dt)


def _check_sigma2(sigma2: Any) -> np.ndarray:
    arr = np.asarray(sigma2, dtype=float)
    # min >= 0 fails on NaN and -inf, max < inf on +inf (reductions: cheaper than np.all).
    if arr.size and not (arr.min() >= 0.0 and arr.max() < math.inf):
        raise ValueError(f"sigma2 must be finite and >= 0, got {sigma2!r}")
    return arr


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float, order="C")  # ascontiguousarray would make 0-d arrays 1-d
    a.setflags(write=False)
    return a


@dataclass(frozen=True, kw_only=True, eq=False)
class DiscreteModel:
    """One axis of a discrete linear model ``x(k+1) = Phi x(k) + U a_bar + w``, ``w ~ N(0, Q)``.

    Attributes
    ----------
    name : str
        ``"cv"``, ``"ca"``, ``"singer"`` or ``"current-statistical"``.
    dt : float
        Sample time ``T`` (s).
    alpha : numpy.ndarray or None
        Maneuver frequency (1/s), shape ``batch``; ``None`` for CV and CA.
    sigma2 : numpy.ndarray
        Default variance parameter (units on each factory), broadcastable to ``batch``.
    phi : numpy.ndarray, shape ``batch + (n, n)``
        Transition matrix ``Phi = e^{A T}``.
    q_unit : numpy.ndarray, shape ``batch + (n, n)``
        Process-noise covariance for ``sigma2 = 1``.
    u : numpy.ndarray or None, shape ``batch + (n,)``
        Mean-acceleration input vector ``U`` (current-statistical model only).
    """

    name: str
    dt: float
    alpha: np.ndarray | None
    sigma2: np.ndarray
    phi: np.ndarray
    q_unit: np.ndarray
    u: np.ndarray | None = None

    @property
    def n(self) -> int:
        """Per-axis state dimension (2 for CV, 3 otherwise)."""
        return int(self.phi.shape[-1])

    def noise(self, sigma2: Any = None) -> np.ndarray:
        """Process-noise covariance ``Q = sigma2 * Q1``.

        Parameters
        ----------
        sigma2 : array_like, optional
            Variance parameter, any shape broadcastable against the model's batch shape
            (e.g. ``(M, 2)`` for one value per object and axis); default :attr:`sigma2`.

        Returns
        -------
        numpy.ndarray, shape ``broadcast(sigma2.shape, batch) + (n, n)``
        """
        if sigma2 is None:
            return self.q
        return _check_sigma2(sigma2)[..., None, None] * self.q_unit

    @cached_property
    def q(self) -> np.ndarray:
        """``Q`` at the default :attr:`sigma2` (computed once)."""
        return _frozen(self.sigma2[..., None, None] * self.q_unit)


def constant_velocity(dt: float, sigma2: float = 1.0) -> DiscreteModel:
    """CV model, Eq. (A1)-(A7): ``x'' = w``, state ``[p, v]``.

    ``Phi = [[1, T], [0, 1]]`` (A5) and ``Q = sigma2 [[T^3/3, T^2/2], [T^2/2, T]]`` (A7).

    Parameters
    ----------
    dt : float
        Sample time ``T`` (s), > 0.
    sigma2 : float
        Power spectral density of the white acceleration noise (m^2/s^3), >= 0.
    """
    T = _check_dt(dt)
    phi = np.array([[1.0, T], [0.0, 1.0]])
    q1 = np.array([[T**3 / 3, T**2 / 2], [T**2 / 2, T]])
    return DiscreteModel(
        name="cv",
        dt=T,
        alpha=None,
        sigma2=_frozen(_check_sigma2(sigma2)),
        phi=_frozen(phi),
        q_unit=_frozen(q1),
    )


def constant_acceleration(dt: float, sigma2: float = 1.0) -> DiscreteModel:
    """CA model, Eq. (A8)-(A12): ``x''' = w``, state ``[p, v, a]``.

    ``Phi`` is (A11) and ``Q = sigma2 [[T^5/20, T^4/8, T^3/6], [T^4/8, T^3/3, T^2/2],
    [T^3/6, T^2/2, T]]`` (A12; the paper labels it ``Q_CV`` by a typo). Eq. (A8) prints
    ``x'' = w``; the state (A9) and the ``Q`` (A12) are those of a white *jerk*, which is what
    is implemented.

    Parameters
    ----------
    dt : float
        Sample time ``T`` (s), > 0.
    sigma2 : float
        Power spectral density of the white jerk noise (m^2/s^5), >= 0.
    """
    T = _check_dt(dt)
    phi = np.array([[1.0, T, T**2 / 2], [0.0, 1.0, T], [0.0, 0.0, 1.0]])
    q1 = np.array(
        [
            [T**5 / 20, T**4 / 8, T**3 / 6],
            [T**4 / 8, T**3 / 3, T**2 / 2],
            [T**3 / 6, T**2 / 2, T],
        ]
    )
    return DiscreteModel(
        name="ca",
        dt=T,
        alpha=None,
        sigma2=_frozen(_check_sigma2(sigma2)),
        phi=_frozen(phi),
        q_unit=_frozen(q1),
    )


def _singer_matrices(T: float, alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = alpha * T
    e = np.exp(-x)
    one = np.ones_like(x)
    zero = np.zeros_like(x)
    phi = np.stack(
        [
            np.stack([one, T * one, T**2 * S.PHI2(x)], axis=-1),
            np.stack([zero, one, T * S.PHI1(x)], axis=-1),
            np.stack([zero, zero, e], axis=-1),
        ],
        axis=-2,
    )
    # Q_ij = 2 alpha sigma_a^2 q_ij with q_ij = T^p N_ij(x) / (2 x^p) = T^p g_ij(x) / 2, so per
    # unit sigma_a^2, Q_ij = alpha T^p g_ij(x) = x T^(p-1) g_ij(x).
    q11 = x * T**4 * S.Q11(x)
    q12 = x * T**3 * S.Q12(x)
    q13 = x * T**2 * S.Q13(x)
    q22 = x * T**2 * S.Q22(x)
    q23 = x * T * S.Q23(x)
    q33 = x * S.Q33(x)
    q1 = np.stack(
        [
            np.stack([q11, q12, q13], axis=-1),
            np.stack([q12, q22, q23], axis=-1),
            np.stack([q13, q23, q33], axis=-1),
        ],
        axis=-2,
    )
    return phi, q1


def singer(dt: float, alpha: Any, sigma2: Any = 1.0) -> DiscreteModel:
    r"""Singer model, Eq. (A13)-(A20): ``a' = -alpha a + w``, ``E[w w] = 2 alpha sigma_a^2``.

    ``Phi`` is (A18). ``Q = 2 alpha sigma_a^2 [q_ij]`` (A19) with the entries of (A20) except
    ``q33``, which is ``(1 - e^{-2 alpha T}) / (2 alpha)``: the paper's ``/(2 alpha^2)`` is a
    typo (it is not even dimensionally consistent, and Van Loan's method disagrees; Singer
    1970 and Stone Soup have ``/(2 alpha)``). Small ``alpha T`` is evaluated by exact Taylor
    series instead of the cancelling closed forms (see :mod:`toolkit.tracking._series`).

    Parameters
    ----------
    dt : float
        Sample time ``T`` (s), > 0.
    alpha : float or array_like
        Maneuver frequency (1/s), > 0; an array gives a batch of models.
    sigma2 : float or array_like
        Acceleration variance ``sigma_a^2`` (m^2/s^4), >= 0.
    """
    T = _check_dt(dt)
    a = _check_positive("alpha", alpha)
    phi, q1 = _singer_matrices(T, a)
    return DiscreteModel(
        name="singer",
        dt=T,
        alpha=_frozen(a),
        sigma2=_frozen(_check_sigma2(sigma2)),
        phi=_frozen(phi),
        q_unit=_frozen(q1),
    )


def current_statistical(dt: float, alpha: Any, sigma2: Any = 1.0) -> DiscreteModel:
    r"""Current-statistical ("adaptive Gauss") model, Eq. (11)-(12) and (A21)-(A24).

    The acceleration is ``a_bar + a(t)`` with ``a' = -alpha a + w`` (Eq. 11); in state form
    the third state is the total acceleration and ``d/dt [p, v, a] = [v, a, -alpha a + alpha
    a_bar + w]``. ``Phi`` and ``Q`` are the Singer ones (A18)-(A20, corrected ``q33``) and
    the mean-acceleration input vector (A22, garbled in the paper; its first column's
    ``1 + e^{-alpha T}`` is a typo for ``1 - e^{-alpha T}``) is

    .. math::
        U = \left[\frac{-T + \alpha T^2/2 + (1 - e^{-\alpha T})/\alpha}{\alpha},\;
        T - \frac{1 - e^{-\alpha T}}{\alpha},\; 1 - e^{-\alpha T}\right]^T
        = \int_0^T e^{A t} [0, 0, \alpha]^T dt .

    With ``a_bar`` equal to the current acceleration estimate the mean prediction
    ``Phi x + U a_bar`` equals the CA prediction; only the covariance differs. The adaptive
    Gauss model (Eq. 14) and I-Gauss (Eq. 15) use this discretisation and differ only in
    how ``sigma_a^2`` is set each step (:mod:`toolkit.tracking.adaptive`).

    Parameters
    ----------
    dt : float
        Sample time ``T`` (s), > 0.
    alpha : float or array_like
        Maneuver frequency (1/s), > 0; an array gives a batch of models.
    sigma2 : float or array_like
        Acceleration variance ``sigma_a^2`` (m^2/s^4), >= 0.
    """
    T = _check_dt(dt)
    a = _check_positive("alpha", alpha)
    phi, q1 = _singer_matrices(T, a)
    x = a * T
    u = np.stack([T**2 * x * S.PHI3(x), T * x * S.PHI2(x), x * S.PHI1(x)], axis=-1)
    return DiscreteModel(
        name="current-statistical",
        dt=T,
        alpha=_frozen(a),
        sigma2=_frozen(_check_sigma2(sigma2)),
        phi=_frozen(phi),
        q_unit=_frozen(q1),
        u=_frozen(u),
    )


def block_diag_2d(m: np.ndarray) -> np.ndarray:
    """Two uncoupled axes: per-axis ``(..., n, n)`` -> block-diagonal ``(..., 2n, 2n)``.

    The 2D state order is ``[x, vx, ax, y, vy, ay]`` (``[x, vx, y, vy]`` for CV).

    Parameters
    ----------
    m : numpy.ndarray, shape ``(..., n, n)``
        Per-axis matrix; the same block serves both axes.
    """
    m = np.asarray(m, dtype=float)
    if m.ndim < 2 or m.shape[-1] != m.shape[-2]:
        raise ValueError(f"m must have shape (..., n, n), got {m.shape}")
    n = m.shape[-1]
    out = np.zeros((*m.shape[:-2], 2 * n, 2 * n))
    out[..., :n, :n] = m
    out[..., n:, n:] = m
    return out


def position_measurement(n: int) -> np.ndarray:
    """Per-axis position measurement matrix ``H = [[1, 0, ...]]``, shape ``(1, n)`` (Eq. (A25))."""
    if n not in (2, 3):
        raise ValueError(f"n must be 2 or 3, got {n!r}")
    h = np.zeros((1, n))
    h[0, 0] = 1.0
    return _frozen(h)

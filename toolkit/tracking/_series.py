"""Cancellation-free evaluation of the exponential-polynomial quotients in the discrete models.

The Singer and current-statistical discretisations (Appendix A, Eq. (A18)-(A22)) are written
as ``N(x) / x^p`` with ``x = alpha T`` and a numerator ``N`` that combines ``e^{-x}``,
``e^{-2x}`` and polynomials. For small ``x`` the numerator's leading ``p`` Taylor
coefficients cancel exactly and the naive formula loses all its digits (at ``x = 1e-4`` the
Singer ``q11`` numerator is ``~1e-21`` built from terms of size 1). Here each quotient is an
:class:`ExpPoly`: its Taylor coefficients are derived once, in exact rational arithmetic,
from the same numerator that is evaluated directly for large ``x``, so the two branches
cannot drift apart, and the construction checks that the cancelled coefficients really are
zero (a typo in a numerator fails at import time, not silently).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction
from math import factorial

import numpy as np

# Below this x the Taylor series is used: its terms fall like 2^k / k!, so 40 terms leave a
# remainder below 1e-30 at x = 1; above it the direct formula loses at most ~2 digits.
SERIES_THRESHOLD = 1.0
N_TERMS = 40


@dataclass(frozen=True)
class ExpPoly:
    """``g(x) = N(x) / x^p`` with ``N(x) = sum_i c_i x^{j_i} e^{-m_i x}``.

    Parameters
    ----------
    terms : tuple of (c, j, m)
        Numerator terms: rational or integer coefficient ``c``, power ``j >= 0`` of ``x``
        and exponential rate ``m >= 0``.
    p : int
        Power of ``x`` in the denominator; the numerator's Taylor coefficients of order
        ``< p`` must vanish (checked).
    """

    terms: tuple[tuple[Fraction | int, int, int], ...]
    p: int
    coeffs: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        def taylor(order: int) -> Fraction:
            total = Fraction(0)
            for c, j, m in self.terms:
                k = order - j
                if k < 0:
                    continue
                total += Fraction(c) * Fraction((-m) ** k, factorial(k))
            return total

        for order in range(self.p):
            if taylor(order) != 0:
                raise ValueError(
                    f"numerator has a nonzero Taylor coefficient of order {order} < p = {self.p}"
                )
        coeffs = np.array([float(taylor(k + self.p)) for k in range(N_TERMS)])
        coeffs.setflags(write=False)
        object.__setattr__(self, "coeffs", coeffs)

    def __call__(self, x: np.ndarray | float) -> np.ndarray:
        """Evaluate ``g`` at ``x >= 0`` (any shape), accurate to a few ulp everywhere."""
        x = np.asarray(x, dtype=float)
        small = x < SERIES_THRESHOLD
        xs = np.where(small, x, 0.0)
        series = np.zeros_like(x)
        for c in self.coeffs[::-1]:
            series = series * xs + c
        if np.all(small):
            return series
        xl = np.where(small, 1.0, x)
        num = np.zeros_like(x)
        for c, j, m in self.terms:
            num = num + float(c) * xl**j * np.exp(-m * xl)
        return np.where(small, series, num / xl**self.p)


def _e(c: int | Fraction, j: int, m: int) -> tuple[Fraction | int, int, int]:
    return (c, j, m)


# phi-functions of -x: phi_1(-x) = (1 - e^{-x}) / x, phi_2(-x) = (x - 1 + e^{-x}) / x^2,
# phi_3(-x) = (1 - x + x^2/2 - e^{-x}) / x^3.
PHI1 = ExpPoly((_e(1, 0, 0), _e(-1, 0, 1)), 1)
PHI2 = ExpPoly((_e(1, 1, 0), _e(-1, 0, 0), _e(1, 0, 1)), 2)
PHI3 = ExpPoly((_e(1, 0, 0), _e(-1, 1, 0), _e(Fraction(1, 2), 2, 0), _e(-1, 0, 1)), 3)
PHI1_2X = ExpPoly((_e(1, 0, 0), _e(-1, 0, 2)), 1)  # (1 - e^{-2x}) / x

# Singer process-noise numerators of Eq. (A20) (q13, q22 and q11 have no product form):
# q_ij = T^p N_ij(x) / (2 x^p), Q = 2 alpha sigma_a^2 q.
Q11 = ExpPoly(
    (
        _e(1, 0, 0),
        _e(-1, 0, 2),
        _e(2, 1, 0),
        _e(Fraction(2, 3), 3, 0),
        _e(-2, 2, 0),
        _e(-4, 1, 1),
    ),
    5,
)
Q12 = ExpPoly((_e(1, 0, 2), _e(1, 0, 0), _e(-2, 0, 1), _e(2, 1, 1), _e(-2, 1, 0), _e(1, 2, 0)), 4)
Q13 = ExpPoly((_e(1, 0, 0), _e(-1, 0, 2), _e(-2, 1, 1)), 3)
Q22 = ExpPoly((_e(4, 0, 1), _e(-3, 0, 0), _e(-1, 0, 2), _e(2, 1, 0)), 3)
Q23 = ExpPoly((_e(1, 0, 2), _e(1, 0, 0), _e(-2, 0, 1)), 2)
Q33 = ExpPoly((_e(1, 0, 0), _e(-1, 0, 2)), 1)

"""High-precision references for the discretisation tests (test helpers, not toolkit code).

Van Loan's method needs the matrix exponential of an augmented matrix. ``scipy.linalg.expm``
is accurate relative to the matrix norm, not entrywise, so for entries that are many orders
smaller than the norm (``e^{-50}``, ``T^5/20`` at ``T = 0.01``) it cannot arbitrate 1e-10
agreement. These helpers evaluate the same exponential in 160-digit decimal arithmetic by
scaling and squaring a Taylor series; scipy's expm is used alongside where it is accurate.
"""

from __future__ import annotations

from decimal import Decimal, localcontext

import numpy as np

_PREC = 160  # Van Loan at alpha T = 250 cancels terms of size e^{250} ~ 1e108


def _matmul(a: list[list[Decimal]], b: list[list[Decimal]]) -> list[list[Decimal]]:
    n, k, m = len(a), len(b), len(b[0])
    return [
        [sum((a[i][t] * b[t][j] for t in range(k)), Decimal(0)) for j in range(m)] for i in range(n)
    ]


def expm_decimal(c: list[list[Decimal]]) -> list[list[Decimal]]:
    """``e^C`` for a small square matrix of Decimals, to ~140 significant digits (normwise)."""
    n = len(c)
    with localcontext() as ctx:
        ctx.prec = _PREC
        norm = max(sum(abs(x) for x in row) for row in c)
        s = 0
        while norm > Decimal("0.5"):
            norm /= 2
            s += 1
        scale = Decimal(2) ** s
        cs = [[x / scale for x in row] for row in c]
        result = [[Decimal(int(i == j)) for j in range(n)] for i in range(n)]
        term = [row[:] for row in result]
        for k in range(1, 80):
            term = [[x / k for x in row] for row in _matmul(term, cs)]
            result = [[result[i][j] + term[i][j] for j in range(n)] for i in range(n)]
        for _ in range(s):
            result = _matmul(result, result)
        return result


def _dec(x: float) -> Decimal:
    return Decimal(repr(float(x)))


def van_loan_exact(a: np.ndarray, gqg: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Van Loan (1978): ``Phi`` and ``Q = int_0^T e^{A s} G q G^T e^{A^T s} ds`` in high precision.

    ``expm(T [[-A, GqG^T], [0, A^T]]) = [[., M12], [0, M22]]``, ``Phi = M22^T``, ``Q = Phi M12``.
    """
    n = a.shape[0]
    with localcontext() as ctx:
        ctx.prec = _PREC
        T = _dec(dt)
        c = [[Decimal(0)] * (2 * n) for _ in range(2 * n)]
        for i in range(n):
            for j in range(n):
                c[i][j] = -_dec(a[i, j]) * T
                c[i][n + j] = _dec(gqg[i, j]) * T
                c[n + i][n + j] = _dec(a[j, i]) * T
        f = expm_decimal(c)
        m22t = [[f[n + j][n + i] for j in range(n)] for i in range(n)]
        m12 = [[f[i][n + j] for j in range(n)] for i in range(n)]
        q = _matmul(m22t, m12)
        return (
            np.array([[float(x) for x in row] for row in m22t]),
            np.array([[float(x) for x in row] for row in q]),
        )


def input_integral_exact(a: np.ndarray, b: np.ndarray, dt: float) -> np.ndarray:
    """``int_0^T e^{A t} B dt`` from ``expm(T [[A, B], [0, 0]])`` in high precision."""
    n = a.shape[0]
    with localcontext() as ctx:
        ctx.prec = _PREC
        T = _dec(dt)
        c = [[Decimal(0)] * (n + 1) for _ in range(n + 1)]
        for i in range(n):
            for j in range(n):
                c[i][j] = _dec(a[i, j]) * T
            c[i][n] = _dec(b[i]) * T
        f = expm_decimal(c)
        return np.array([float(f[i][n]) for i in range(n)])

"""Test problems with known minima, implementing ``toolkit.optim.Problem`` (bounds + batch evaluate).

Every problem carries ``capabilities`` (a frozenset of strings) so that the contract suite can
skip solvers that need more than ``bounds``/``evaluate``: smooth problems also offer an exact
batch ``gradient(X) -> (B, d)`` and advertise ``"gradient"``.

Also here: problems that misbehave (NaN on part of the domain, NaN everywhere, an ``evaluate``
that raises, one that starts raising after some calls, one that returns the wrong shape) and
:class:`Counting`, a wrapper that records every batch a solver passes to ``evaluate``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

F = NDArray[np.float64]

SMOOTH = frozenset({"gradient"})
NONE: frozenset[str] = frozenset()


def _box(d: int, lo: float, hi: float) -> tuple[F, F]:
    return np.full(d, lo), np.full(d, hi)


@dataclass(frozen=True)
class ShiftedSphere:
    """``f(x) = f0 + |x - c|^2`` on ``[-5, 5]^d``; minimum ``f0`` at ``c``."""

    c: tuple[float, ...] = (1.5, -2.0, 0.5, 3.0)
    f0: float = 0.7
    capabilities: frozenset[str] = SMOOTH

    @property
    def bounds(self) -> tuple[F, F]:
        return _box(len(self.c), -5.0, 5.0)

    @property
    def minimizers(self) -> F:
        return np.array([self.c])

    @property
    def f_min(self) -> float:
        return self.f0

    def evaluate(self, X: F) -> F:
        return self.f0 + ((X - np.asarray(self.c)) ** 2).sum(axis=1)

    def gradient(self, X: F) -> F:
        return 2.0 * (X - np.asarray(self.c))


@dataclass(frozen=True)
class Rosenbrock:
    """Rosenbrock's valley on ``[-2, 2]^d``; minimum 0 at ``(1, ..., 1)``."""

    d: int = 4
    capabilities: frozenset[str] = SMOOTH

    @property
    def bounds(self) -> tuple[F, F]:
        return _box(self.d, -2.0, 2.0)

    @property
    def minimizers(self) -> F:
        return np.ones((1, self.d))

    f_min: float = 0.0

    def evaluate(self, X: F) -> F:
        a, b = X[:, :-1], X[:, 1:]
        return (100.0 * (b - a**2) ** 2 + (1.0 - a) ** 2).sum(axis=1)

    def gradient(self, X: F) -> F:
        a, b = X[:, :-1], X[:, 1:]
        g = np.zeros_like(X)
        g[:, :-1] += -400.0 * a * (b - a**2) - 2.0 * (1.0 - a)
        g[:, 1:] += 200.0 * (b - a**2)
        return g


@dataclass(frozen=True)
class Rastrigin:
    """Shifted Rastrigin ``10 d + sum(z^2 - 10 cos(2 pi z))``, ``z = x - s``, on ``[-5.12, 5.12]^d``.

    Global minimum 0 at ``s``; a local minimum near every integer offset from ``s``.
    """

    s: tuple[float, ...] = (1.3, -0.7)
    capabilities: frozenset[str] = SMOOTH

    @property
    def bounds(self) -> tuple[F, F]:
        return _box(len(self.s), -5.12, 5.12)

    @property
    def minimizers(self) -> F:
        return np.array([self.s])

    f_min: float = 0.0

    def evaluate(self, X: F) -> F:
        Z = X - np.asarray(self.s)
        return 10.0 * Z.shape[1] + (Z**2 - 10.0 * np.cos(2.0 * np.pi * Z)).sum(axis=1)

    def gradient(self, X: F) -> F:
        Z = X - np.asarray(self.s)
        return 2.0 * Z + 20.0 * np.pi * np.sin(2.0 * np.pi * Z)


@dataclass(frozen=True)
class Himmelblau:
    """``(x^2 + y - 11)^2 + (x + y^2 - 7)^2`` on ``[-5, 5]^2``: four global minima, value 0."""

    capabilities: frozenset[str] = SMOOTH
    f_min: float = 0.0

    @property
    def bounds(self) -> tuple[F, F]:
        return _box(2, -5.0, 5.0)

    @property
    def minimizers(self) -> F:
        return np.array(
            [
                [3.0, 2.0],
                [-2.805118, 3.131312],
                [-3.779310, -3.283186],
                [3.584428, -1.848127],
            ]
        )

    def evaluate(self, X: F) -> F:
        x, y = X[:, 0], X[:, 1]
        return (x**2 + y - 11.0) ** 2 + (x + y**2 - 7.0) ** 2

    def gradient(self, X: F) -> F:
        x, y = X[:, 0], X[:, 1]
        a, b = x**2 + y - 11.0, x + y**2 - 7.0
        return np.stack([4.0 * x * a + 2.0 * b, 2.0 * a + 4.0 * y * b], axis=1)


@dataclass(frozen=True)
class PartlyNaN:
    """Sphere around ``c = (-1.5, 1)`` on ``[-4, 4]^2`` that is NaN for ``x > 0``, -inf for ``y < -3``.

    The -inf region checks that solvers count every non-finite value as ``+inf`` (a -inf taken
    at face value would "win"). Minimum 0.25 at ``c`` (feasible).
    """

    capabilities: frozenset[str] = NONE
    f_min: float = 0.25

    @property
    def bounds(self) -> tuple[F, F]:
        return _box(2, -4.0, 4.0)

    @property
    def minimizers(self) -> F:
        return np.array([[-1.5, 1.0]])

    def evaluate(self, X: F) -> F:
        f = 0.25 + (X[:, 0] + 1.5) ** 2 + (X[:, 1] - 1.0) ** 2
        f = np.where(X[:, 0] > 0.0, np.nan, f)
        return np.where(X[:, 1] < -3.0, -np.inf, f)


@dataclass(frozen=True)
class AllNaN:
    """NaN everywhere on ``[-1, 1]^3``: nothing finite to find."""

    capabilities: frozenset[str] = NONE

    @property
    def bounds(self) -> tuple[F, F]:
        return _box(3, -1.0, 1.0)

    def evaluate(self, X: F) -> F:
        return np.full(X.shape[0], np.nan)


class BoomError(RuntimeError):
    """Raised by the misbehaving problems below."""


@dataclass(frozen=True)
class Raising:
    """``evaluate`` always raises :class:`BoomError`."""

    capabilities: frozenset[str] = NONE

    @property
    def bounds(self) -> tuple[F, F]:
        return _box(2, -1.0, 1.0)

    def evaluate(self, X: F) -> F:
        raise BoomError("boom: the cost blew up")


@dataclass
class RaisesAfter:
    """A shifted sphere on ``[-5, 5]^2`` whose ``evaluate`` raises from call ``n_ok + 1`` on."""

    n_ok: int
    calls: int = 0
    capabilities: frozenset[str] = NONE

    @property
    def bounds(self) -> tuple[F, F]:
        return _box(2, -5.0, 5.0)

    @staticmethod
    def value(X: F) -> F:
        return ((X - np.array([1.0, -1.0])) ** 2).sum(axis=1)

    def evaluate(self, X: F) -> F:
        self.calls += 1
        if self.calls > self.n_ok:
            raise BoomError(f"boom at call {self.calls}")
        return self.value(X)


@dataclass(frozen=True)
class WrongShape:
    """``evaluate`` returns shape ``(B, 1)`` instead of ``(B,)``."""

    capabilities: frozenset[str] = NONE

    @property
    def bounds(self) -> tuple[F, F]:
        return _box(2, -1.0, 1.0)

    def evaluate(self, X: F) -> F:
        return (X**2).sum(axis=1, keepdims=True)


@dataclass(frozen=True)
class FixedCoordinate:
    """Sphere around ``(0.5, 2, -1)`` with the middle coordinate fixed by ``lower == upper == 2``."""

    capabilities: frozenset[str] = SMOOTH
    f_min: float = 0.0

    @property
    def bounds(self) -> tuple[F, F]:
        return np.array([-3.0, 2.0, -3.0]), np.array([3.0, 2.0, 3.0])

    @property
    def minimizers(self) -> F:
        return np.array([[0.5, 2.0, -1.0]])

    def evaluate(self, X: F) -> F:
        return ((X - np.array([0.5, 2.0, -1.0])) ** 2).sum(axis=1)

    def gradient(self, X: F) -> F:
        return 2.0 * (X - np.array([0.5, 2.0, -1.0]))


@dataclass
class Counting:
    """Wraps a problem and records every batch passed to ``evaluate``.

    Attributes
    ----------
    batches : list of ndarray
        Copies of every ``X`` passed, in order.
    bad : list of str
        Contract violations seen: wrong dtype/shape, rows outside the bounds.
    """

    inner: object
    batches: list[F] = field(default_factory=list)
    bad: list[str] = field(default_factory=list)

    @property
    def capabilities(self) -> frozenset[str]:
        return getattr(self.inner, "capabilities", NONE)

    @property
    def bounds(self) -> tuple[F, F]:
        return self.inner.bounds  # type: ignore[attr-defined, no-any-return]

    @property
    def rows(self) -> int:
        return sum(b.shape[0] for b in self.batches)

    def evaluate(self, X: F) -> F:
        lo, hi = self.bounds
        if not isinstance(X, np.ndarray) or X.dtype != np.float64:
            self.bad.append(f"X is not a float64 array: {type(X)} {getattr(X, 'dtype', None)}")
        elif X.ndim != 2 or X.shape[1] != lo.shape[0] or X.shape[0] < 1:
            self.bad.append(f"X has shape {X.shape}")
        elif not ((lo <= X) & (hi >= X)).all():
            self.bad.append(f"rows outside the bounds in batch {len(self.batches)}")
        self.batches.append(np.array(X, copy=True))
        return self.inner.evaluate(X)  # type: ignore[attr-defined, no-any-return]

    def gradient(self, X: F) -> F:
        return self.inner.gradient(X)  # type: ignore[attr-defined, no-any-return]


#: Well-behaved problems with known minima, by name.
KNOWN = {
    "sphere": ShiftedSphere(),
    "rosenbrock": Rosenbrock(),
    "rastrigin": Rastrigin(),
    "himmelblau": Himmelblau(),
    "partly_nan": PartlyNaN(),
    "fixed_coordinate": FixedCoordinate(),
}

#: A start point for each known problem, away from its minima.
STARTS = {
    "sphere": np.zeros(4),
    "rosenbrock": np.array([-1.5, 1.5, -1.5, 1.5]),
    "rastrigin": np.array([-4.0, 4.5]),
    "himmelblau": np.array([0.0, 0.0]),
    "partly_nan": np.array([-3.5, -2.5]),
    "fixed_coordinate": np.array([-2.0, 2.0, 2.5]),
}

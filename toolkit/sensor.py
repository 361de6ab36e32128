"""Position sensor: independent zero-mean Gaussian noise on each measured coordinate.

The noise generator is an explicit ``numpy.random.Generator`` (seeded by the episode), so the
same seed gives the same measurements on any machine and executor.
"""

from __future__ import annotations

import numpy as np


def measure(true_xy: np.ndarray, std: float, rng: np.random.Generator) -> np.ndarray:
    """Measured positions ``z = p + v``, ``v ~ N(0, std^2 I)``.

    Parameters
    ----------
    true_xy : ndarray, shape (M, 2)
        True positions, m.
    std : float
        Standard deviation of each coordinate, m (>= 0). With ``std == 0`` no random numbers
        are drawn, so a noiseless run does not depend on the generator.
    rng : numpy.random.Generator
        Source of the noise.
    """
    true_xy = np.asarray(true_xy, dtype=float)
    if not (np.isfinite(std) and std >= 0):
        raise ValueError(f"measure: std must be finite and >= 0, got {std!r}")
    if std == 0.0:
        return true_xy.copy()
    return true_xy + rng.normal(0.0, std, size=true_xy.shape)

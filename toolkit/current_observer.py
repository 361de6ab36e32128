"""A current observer: the AUV's estimate of the ocean current from its own navigation.

An AUV knows where it is over ground (its navigation: GNSS at the surface, USBL, or a
DVL-aided inertial solution) and how fast it moves through the water (its DVL water track or
its own model's surge and sway). The difference of the two is the current. This module
estimates it with a linear Kalman filter in position-residual form (one filter for both
horizontal axes):

.. math::

    s_k = [p_x, p_y, c_x, c_y]^T, \\qquad
    s_{k+1} = F s_k + d_k + w_k, \\qquad
    F = \\begin{bmatrix} I & \\Delta t\\, I \\\\ 0 & I \\end{bmatrix}, \\qquad
    z_k = [I \\; 0]\\, s_k + e_k

with ``d_k = [Delta t (w_k + w_{k+1}) / 2, 0]`` the dead-reckoned displacement through the
water over the step (the trapezoid of the water-relative velocities ``w = R(psi) [u, v]``
measured at the two ends of the step), the current a random walk of spectral density
``q = process_std^2`` (m^2/s^3) and a position fix ``z_k`` every planner step. The process
noise is the exact discretisation of that random walk plus the dead-reckoning error of the
noisy water-velocity samples: ``Delta t^2 sigma_w^2`` per axis and step (each sample is shared
by two consecutive trapezoids, so over many steps the dead-reckoned path accumulates one
sample's variance per step; the filter treats the steps' errors as independent):

.. math::

    Q = \\begin{bmatrix} (\\Delta t^2 \\sigma_w^2 + q \\Delta t^3 / 3) I &
        q \\Delta t^2 / 2\\, I \\\\ q \\Delta t^2 / 2\\, I & q \\Delta t\\, I \\end{bmatrix},
    \\qquad R = \\sigma_p^2 I.

The filter starts at the first fix with the current 0 and standard deviation ``prior_std``.
The navigation is simulated: each fix is the true position plus ``N(0, sigma_p^2 I)`` and each
water-velocity sample the true one plus ``N(0, sigma_w^2 I)``, drawn from the generator the
observer is given (the simulator seeds it from the episode seed), so an episode is
reproducible bit for bit. The estimate is the current's mean, shown to the planners at each
step as ``Observation.current`` (``current.estimate = "observer"``, :class:`toolkit.plant.CurrentSpec`).

This is not in the paper (its AUV knows no current); it is the standard navigation-filter
reading of "the AUV estimates the current", checked against ``filterpy.kalman.KalmanFilter``
in ``tests/test_current_observer.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["CurrentObserver", "ObserverNoise", "matrices", "water_velocity"]


@dataclass(frozen=True)
class ObserverNoise:
    """The observer's noise model (and the simulated navigation's).

    Attributes
    ----------
    position_std : float
        Standard deviation of a position fix per axis, m (> 0).
    velocity_std : float
        Standard deviation of a water-relative velocity sample per axis, m/s (>= 0).
    process_std : float
        Random-walk intensity of the current, m/s per sqrt(s) (>= 0).
    prior_std : float
        Standard deviation of the current at the start (mean 0), m/s (> 0).
    """

    position_std: float = 0.1
    velocity_std: float = 0.02
    process_std: float = 0.01
    prior_std: float = 1.0

    def __post_init__(self) -> None:
        for name, low, strict in (
            ("position_std", 0.0, True),
            ("velocity_std", 0.0, False),
            ("process_std", 0.0, False),
            ("prior_std", 0.0, True),
        ):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value)) or (
                value <= low if strict else value < low
            ):
                bound = "> 0" if strict else ">= 0"
                raise ValueError(f"ObserverNoise.{name} must be finite and {bound}, got {value!r}")


def matrices(
    noise: ObserverNoise, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``F, Q, H, R`` of the filter (module docstring) for a step ``dt`` (s)."""
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"current observer: dt must be finite and > 0, got {dt!r}")
    i2 = np.eye(2)
    z2 = np.zeros((2, 2))
    F = np.block([[i2, dt * i2], [z2, i2]])
    q = noise.process_std**2
    qpp = dt * dt * noise.velocity_std**2 + q * dt**3 / 3.0
    qpc = q * dt * dt / 2.0
    Q = np.block([[qpp * i2, qpc * i2], [qpc * i2, q * dt * i2]])
    H = np.hstack([i2, z2])
    R = noise.position_std**2 * i2
    return F, Q, H, R


def water_velocity(psi: float, u: float, v: float = 0.0) -> np.ndarray:
    """The water-relative velocity in the earth frame, ``R(psi) [u, v]`` (m/s), shape (2,)."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([u * c - v * s, u * s + v * c])


class CurrentObserver:
    """The Kalman filter of the module docstring, one planner step at a time.

    Parameters
    ----------
    noise : ObserverNoise
        Noise model of the filter and of the simulated navigation.
    dt : float
        Planner step (one fix per step), s.
    rng : numpy.random.Generator
        The navigation noise's generator.

    Attributes
    ----------
    x : ndarray, shape (4,)
        ``[p_x, p_y, c_x, c_y]`` after the last fix (m, m/s).
    P : ndarray, shape (4, 4)
        Its covariance.
    """

    def __init__(self, noise: ObserverNoise, dt: float, rng: np.random.Generator) -> None:
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"CurrentObserver: rng must be a numpy Generator, got {rng!r}")
        self.noise = noise
        self.dt = float(dt)
        self.F, self.Q, self.H, self.R = matrices(noise, self.dt)
        self._rng = rng
        self.x = np.zeros(4)
        self.P = np.eye(4)
        self._w_prev: np.ndarray | None = None
        self.history: list[np.ndarray] = []

    @property
    def estimate(self) -> np.ndarray:
        """The current's estimate, m/s, shape (2,)."""
        return self.x[2:].copy()

    def _navigation(self, position: np.ndarray, water: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A simulated fix and water-velocity sample (the truth plus the stated noise)."""
        n = self.noise
        fix = np.asarray(position, dtype=float) + self._rng.normal(0.0, n.position_std, 2)
        w = np.asarray(water, dtype=float)
        if n.velocity_std > 0.0:
            w = w + self._rng.normal(0.0, n.velocity_std, 2)
        return fix, w

    def start(self, position: np.ndarray, water: np.ndarray) -> np.ndarray:
        """The first fix: position from it, current 0 with ``prior_std``; returns the estimate."""
        fix, w = self._navigation(position, water)
        n = self.noise
        self.x = np.concatenate([fix, np.zeros(2)])
        self.P = np.diag([n.position_std**2] * 2 + [n.prior_std**2] * 2)
        self._w_prev = w
        self.history = [self.estimate]
        return self.estimate

    def step(self, position: np.ndarray, water: np.ndarray) -> np.ndarray:
        """One planner step later: predict with the dead-reckoned displacement, update with the
        new fix. ``position`` (m) and ``water`` (m/s, earth frame) are the true values now."""
        if self._w_prev is None:
            return self.start(position, water)
        fix, w = self._navigation(position, water)
        u = np.concatenate([0.5 * self.dt * (self._w_prev + w), np.zeros(2)])
        self.kalman(fix, u)
        self._w_prev = w
        self.history.append(self.estimate)
        return self.estimate

    def kalman(self, z: np.ndarray, u: np.ndarray) -> None:
        """Predict ``x = F x + u, P = F P F' + Q``, then update with the fix ``z`` (Joseph form)."""
        F, Q, H, R = self.F, self.Q, self.H, self.R
        x = F @ self.x + u
        P = F @ self.P @ F.T + Q
        y = z - H @ x
        S = H @ P @ H.T + R
        K = np.linalg.solve(S, H @ P).T  # P H' S^-1 (S, P symmetric)
        self.x = x + K @ y
        ikh = np.eye(4) - K @ H
        self.P = ikh @ P @ ikh.T + K @ R @ K.T

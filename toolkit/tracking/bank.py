"""Tracker bank for the episode runner: one batched filter per set of tracked objects.

``make_tracker(config, n_objects=M, dt=T, noise_std=s)`` builds a :class:`TrackerBank` that
the simulator feeds with measured positions ``z (M, 2)`` once per sample time
(:meth:`TrackerBank.step`), and reads the filtered estimate (:meth:`TrackerBank.estimate`)
and the N-step prediction of Eq. (16) (:meth:`TrackerBank.predict`). All objects are
filtered in one vectorised call; each axis is an independent 1D model (Appendix A).

Conventions (documented defaults, every one a field of :class:`TrackerConfig`):

- measurement noise: ``R = max(noise_std, min_measurement_std)^2`` per axis (a noiseless
  sensor would give ``R = 0`` and a filter that trusts one sample absolutely);
- initialisation (one-point): position = first measurement, velocity = acceleration = 0,
  covariance ``diag(R, init_velocity_std^2, init_acceleration_std^2)`` per axis;
- full-state outputs use the order ``[x, vx, ax, y, vy, ay]``; CV and "raw" report zero
  acceleration with zero variance;
- "raw" is no filter: position = measurement, velocity = finite difference of successive
  measurements (0 at the first), acceleration 0, position covariance ``R I`` constant;
  its prediction is the constant-velocity extrapolation with that same covariance at every
  step, and zero velocity/acceleration variance in the full-state covariance;
- "agauss"/"igauss": the current-statistical model with ``sigma_a^2`` set after each update
  by Eq. (14) / Eq. (15) (:mod:`toolkit.tracking.adaptive`), floored at ``sigma2_floor``,
  and ``sigma2_init`` until the law has the history it needs (one previous estimate for
  Eq. 14, two for Eq. 15). Eq. (15)'s ``lambda`` comes from the fuzzy engine on the
  predicted acceleration and the innovation of that step;
- "imm-igauss": an IMM (Blom & Bar-Shalom) over three I-Gauss filters with maneuver
  frequencies ``imm_alphas``; each mode adapts its own ``sigma_a^2`` from its own
  mode-conditioned estimates and innovation.
"""

from __future__ import annotations

import itertools
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import FrozenInstanceError, dataclass
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from toolkit.limits import MAX_HORIZON, MAX_NOISE_STD, MAX_RATE, MAX_TRACKER_VARIANCE
from toolkit.tracking import kalman as K
from toolkit.tracking import models as M
from toolkit.tracking.adaptive import igauss_unchecked, variance_adaptive_gauss
from toolkit.tracking.fuzzy import FuzzyConfig, FuzzyLambda, normalise_inputs

__all__ = [
    "Estimate",
    "Prediction",
    "TrackerBank",
    "TrackerConfig",
    "TrackerGroup",
    "TrackerView",
    "make_tracker",
]

ModelName = Literal["raw", "cv", "ca", "singer", "agauss", "igauss", "imm-igauss"]


class TrackerConfig(BaseModel):
    """Tracker choice and every model parameter (frozen; ``extra="forbid"``).

    Upper bounds (:mod:`toolkit.limits`: stds 1e4, variances 1e8, frequencies 1e4 1/s) only
    refuse absurd values (a squared 1e300 overflows). Units: m, s. ``*_sigma2`` of CV and CA are white-noise power spectral densities
    (acceleration m^2/s^3, jerk m^2/s^5); the others are acceleration variances
    ``sigma_a^2`` (m^2/s^4). Defaults suit slow underwater obstacles (< ~2 m/s, maneuvers
    of ~0.1 m/s^2, a 0.1-1 s sample time); the paper gives none of these values.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    model: ModelName = "igauss"
    min_measurement_std: float = Field(default=0.05, gt=0.0, le=MAX_NOISE_STD)
    """Floor (m) on the measurement std used by the filter when the sensor is noiseless."""
    init_velocity_std: float = Field(default=1.0, gt=0.0, le=MAX_NOISE_STD)
    """Initial velocity std (m/s) of the one-point initialisation."""
    init_acceleration_std: float = Field(default=0.5, gt=0.0, le=MAX_NOISE_STD)
    """Initial acceleration std (m/s^2)."""
    cv_sigma2: float = Field(default=0.01, ge=0.0, le=MAX_TRACKER_VARIANCE)
    """CV white-acceleration PSD (m^2/s^3), Eq. (A2)."""
    ca_sigma2: float = Field(default=0.001, ge=0.0, le=MAX_TRACKER_VARIANCE)
    """CA white-jerk PSD (m^2/s^5), Eq. (A12)."""
    singer_alpha: float = Field(default=0.1, gt=0.0, le=MAX_RATE)
    """Singer maneuver frequency (1/s): a 10 s maneuver time constant."""
    singer_sigma2: float = Field(default=0.01, ge=0.0, le=MAX_TRACKER_VARIANCE)
    """Singer acceleration variance (m^2/s^4): sigma_a = 0.1 m/s^2."""
    agauss_alpha: float = Field(default=0.1, gt=0.0, le=MAX_RATE)
    """Adaptive-Gauss maneuver frequency (1/s)."""
    agauss_b: float = Field(default=1.0, gt=0.0, le=MAX_RATE)
    """Eq. (13)-(14) adaptive coefficient b (1/s in Eq. 14's units)."""
    igauss_alpha: float = Field(default=0.1, gt=0.0, le=MAX_RATE)
    """I-Gauss maneuver frequency (1/s) of the single-model tracker."""
    sigma2_init: float = Field(default=0.01, gt=0.0, le=MAX_TRACKER_VARIANCE)
    """Acceleration variance (m^2/s^4) before Eq. (14)/(15) has its history."""
    sigma2_floor: float = Field(default=1e-4, ge=0.0, le=MAX_TRACKER_VARIANCE)
    """Variance floor (m^2/s^4) of Eq. (14)/(15); 0 lets the filter freeze."""
    mean_acceleration: Literal["filtered", "predicted"] = "filtered"
    """Current-statistical a_bar: the filtered a(k|k) (mean prediction = CA) or the
    one-step-predicted a(k|k-1) of the previous cycle (Zhou's original formulation)."""
    fuzzy: FuzzyConfig = FuzzyConfig()
    """Fuzzy lambda engine of Eq. (15)."""
    imm_alphas: tuple[float, float, float] = (0.05, 0.5, 2.0)
    """IMM maneuver frequencies (1/s): slow (20 s), medium (2 s) and fast (0.5 s) maneuvers."""
    imm_transition: tuple[tuple[float, float, float], ...] = (
        (0.90, 0.05, 0.05),
        (0.05, 0.90, 0.05),
        (0.05, 0.05, 0.90),
    )
    """Markov mode-transition matrix, rows sum to 1: p_ij = P(mode j at k | mode i at k-1)."""
    imm_initial_probabilities: tuple[float, float, float] = (1 / 3, 1 / 3, 1 / 3)
    """Initial mode probabilities (sum to 1)."""

    @field_validator("imm_alphas")
    @classmethod
    def _alphas_positive(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if any(not 0 < a <= MAX_RATE for a in v):
            raise ValueError(f"imm_alphas must be > 0 and <= {MAX_RATE:g} (1/s), got {v}")
        return v

    @model_validator(mode="after")
    def _stochastic(self) -> TrackerConfig:
        p = np.asarray(self.imm_transition, dtype=float)
        if p.shape != (3, 3) or np.any(p < 0) or not np.allclose(p.sum(axis=1), 1.0, atol=1e-9):
            raise ValueError(
                f"imm_transition must be 3 x 3, >= 0, rows summing to 1, got {self.imm_transition}"
            )
        mu = np.asarray(self.imm_initial_probabilities, dtype=float)
        if np.any(mu < 0) or not math.isclose(float(mu.sum()), 1.0, abs_tol=1e-9):
            raise ValueError(
                f"imm_initial_probabilities must be >= 0 and sum to 1, got {self.imm_initial_probabilities}"
            )
        return self


class Estimate:
    """Filtered estimate of ``M`` objects at the last sample time.

    Read-only. ``position_cov`` may be given as a zero-argument callable, called once, on
    first access (most planners read positions and velocities only).

    Attributes
    ----------
    position : numpy.ndarray, shape ``(M, 2)``, m
    velocity : numpy.ndarray, shape ``(M, 2)``, m/s
    acceleration : numpy.ndarray, shape ``(M, 2)``, m/s^2 (zeros for "raw" and "cv")
    position_cov : numpy.ndarray, shape ``(M, 2, 2)``, m^2
    """

    __slots__ = ("_position_cov", "acceleration", "position", "velocity")

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    _position_cov: np.ndarray | Callable[[], np.ndarray]

    def __init__(
        self,
        *,
        position: np.ndarray,
        velocity: np.ndarray,
        acceleration: np.ndarray,
        position_cov: np.ndarray | Callable[[], np.ndarray],
    ) -> None:
        setattr_ = object.__setattr__
        setattr_(self, "position", position)
        setattr_(self, "velocity", velocity)
        setattr_(self, "acceleration", acceleration)
        setattr_(self, "_position_cov", position_cov)

    @property
    def position_cov(self) -> np.ndarray:
        v = self._position_cov
        if callable(v):
            v = v()
            object.__setattr__(self, "_position_cov", v)
        return v

    def __setattr__(self, name: str, value: Any) -> None:
        # FrozenInstanceError (an AttributeError), as when Estimate was a frozen dataclass.
        raise FrozenInstanceError(f"Estimate is read-only: cannot set {name!r}")

    def __repr__(self) -> str:
        return f"Estimate(M={self.position.shape[0]})"


class Prediction:
    """N-step prediction of Eq. (16) for ``M`` objects, steps ``0..n`` (0 = current estimate).

    Read-only. ``position_cov`` and ``cov`` may be given as zero-argument callables, called
    once, on first access: a planner that reads only positions (the target's prediction) or
    only the position covariances (SCD's default risk radius) does not pay for the rest.

    Attributes
    ----------
    position : numpy.ndarray, shape ``(M, n + 1, 2)``, m
    position_cov : numpy.ndarray, shape ``(M, n + 1, 2, 2)``, m^2
    mean : numpy.ndarray, shape ``(M, n + 1, 6)``
        Full state ``[x, vx, ax, y, vy, ay]`` (m, m/s, m/s^2).
    cov : numpy.ndarray, shape ``(M, n + 1, 6, 6)``
        Full-state covariance, same order (``P <- Phi P Phi^T + Q`` per step).
    """

    __slots__ = ("_cov", "_position_cov", "mean", "position")

    position: np.ndarray
    mean: np.ndarray
    _position_cov: np.ndarray | Callable[[], np.ndarray]
    _cov: np.ndarray | Callable[[], np.ndarray]

    def __init__(
        self,
        *,
        position: np.ndarray,
        position_cov: np.ndarray | Callable[[], np.ndarray],
        mean: np.ndarray,
        cov: np.ndarray | Callable[[], np.ndarray],
    ) -> None:
        setattr_ = object.__setattr__
        setattr_(self, "position", position)
        setattr_(self, "mean", mean)
        setattr_(self, "_position_cov", position_cov)
        setattr_(self, "_cov", cov)

    def _resolved(self, slot: str) -> np.ndarray:
        """The array in ``slot``, computed (once) if it holds a callable."""
        v = getattr(self, slot)
        if callable(v):
            v = v()
            object.__setattr__(self, slot, v)
        return v

    @property
    def position_cov(self) -> np.ndarray:
        return self._resolved("_position_cov")

    @property
    def cov(self) -> np.ndarray:
        return self._resolved("_cov")

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"Prediction is read-only: cannot set {name!r}")

    def __repr__(self) -> str:
        m, k = self.position.shape[:2]
        return f"Prediction(M={m}, steps 0..{k - 1})"


def _readonly(*arrays: np.ndarray) -> None:
    for a in arrays:
        a.setflags(write=False)


def _pad3_axes(means: np.ndarray, covs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis ``(M, 2, K, n)`` / ``(M, 2, K, n, n)`` with n in {2, 3} (axis before the
    steps, as :func:`toolkit.tracking.kalman.predict_n` returns them) -> joint 6-state arrays
    ``(M, K, 6)`` / ``(M, K, 6, 6)``, zero-padded, block-diagonal across the axes."""
    m, _, k, n = means.shape
    m6 = np.zeros((m, k, 2, 3))
    m6[..., :n] = means.transpose(0, 2, 1, 3)
    c6 = np.zeros((m, k, 2, 3, 2, 3))
    for axis in (0, 1):
        c6[:, :, axis, :n, axis, :n] = covs[:, axis]
    return m6.reshape(m, k, 6), c6.reshape(m, k, 6, 6)


@dataclass(frozen=True, eq=False)
class _HorizonMaps:
    """Eq. (16) over ``N`` steps in closed form: matrices from the per-axis state of ``M``
    objects to the joint 6-state outputs (:func:`_horizon_maps`); ``K = N + 1`` steps,
    per-axis dimension ``n``, ``U = n (n + 1) / 2`` distinct entries of a per-axis covariance.

    Attributes
    ----------
    mean : ndarray, shape (2 n, K 6)
        ``mean.reshape(M, 2 n) @ mean`` is ``m6 (M, K, 6)`` without the drift: ``Phi^j x_0``.
    drift : ndarray, shape (2, K 6) or None
        ``a_bar (M, 2) @ drift`` adds ``sum_{i<j} Phi^i U a_bar`` (current-statistical model).
    cov : ndarray, shape (2 n^2, 2 K U + 1)
        ``cov.reshape(M, 2 n^2) @ cov``: the distinct entries ``(a <= a')`` of
        ``Phi^j P_0 Phi^jT`` per axis and step, then a zero.
    noise : ndarray, shape (2, 2 K U + 1) or (2 K U + 1,)
        Added as ``sigma2 (M, 2) @ noise`` (adaptive models, ``Q = sigma2 Q1``) or ``noise``
        (a fixed ``Q``): the same entries of ``sum_{i<j} Phi^i Q Phi^iT``.
    full, position : ndarray of int, shapes (K, 6, 6) and (K, 2, 2)
        Columns of those entries that make ``c6 (M, K, 6, 6)`` and the position covariance
        (the zero column off the axis blocks): symmetric by construction.
    """

    mean: np.ndarray
    drift: np.ndarray | None
    cov: np.ndarray
    noise: np.ndarray
    full: np.ndarray
    position: np.ndarray


def _horizon_maps(model: M.DiscreteModel, n_steps: int, adaptive: bool) -> _HorizonMaps:
    """The closed-form Eq. (16) maps of ``model`` over ``n_steps`` (a bank builds them once per
    horizon): ``x_j = Phi^j x_0 + sum_{i<j} Phi^i U a_bar`` and
    ``P_j = Phi^j P_0 Phi^jT + sum_{i<j} Phi^i Q Phi^iT``, the recursion of
    :func:`toolkit.tracking.kalman.predict_n` unrolled (equal to it to rounding, tested)."""
    phi = model.phi
    n, k = phi.shape[-1], n_steps + 1
    q1 = model.q_unit if adaptive else model.q
    power = np.empty((k, n, n))  # Phi^j
    s_u = np.zeros((k, n))  # sum_{i<j} Phi^i U
    s_q = np.zeros((k, n, n))  # sum_{i<j} Phi^i Q1 Phi^iT
    power[0] = np.eye(n)
    for j in range(1, k):
        prev = power[j - 1]
        power[j] = phi @ prev
        if model.u is not None:
            s_u[j] = s_u[j - 1] + prev @ model.u
        s_q[j] = s_q[j - 1] + prev @ q1 @ prev.T
    rows, cols = np.triu_indices(n)
    nu = rows.shape[0]
    mean = np.zeros((2, n, k, 2, 3))
    drift = np.zeros((2, k, 2, 3))
    cov = np.zeros((2, n, n, 2 * k * nu + 1))
    noise = np.zeros((2, 2 * k * nu + 1))
    # cov[ax, c, c', (ax, j, u)] = Phi^j[a_u, c] Phi^j[a'_u, c']
    pp = np.einsum("juc,jud->cdju", power[:, rows, :], power[:, cols, :]).reshape(n, n, k * nu)
    for ax in (0, 1):
        mean[ax, :, :, ax, :n] = power.transpose(2, 0, 1)  # [c, j, a] = Phi^j[a, c]
        drift[ax, :, ax, :n] = s_u
        cov[ax, :, :, ax * k * nu : (ax + 1) * k * nu] = pp
        noise[ax, ax * k * nu : (ax + 1) * k * nu] = s_q[:, rows, cols].reshape(-1)
    # Column of each joint entry: the distinct entry of its axis block, or the zero column.
    where = np.full((n, n), -1)
    where[rows, cols] = where[cols, rows] = np.arange(nu)
    full = np.full((k, 6, 6), 2 * k * nu)
    for ax in (0, 1):
        for a in range(n):
            for b in range(n):
                full[:, 3 * ax + a, 3 * ax + b] = ax * k * nu + np.arange(k) * nu + where[a, b]
    out = _HorizonMaps(
        mean=mean.reshape(2 * n, k * 6),
        drift=None if model.u is None else drift.reshape(2, k * 6),
        cov=cov.reshape(2 * n * n, -1),
        noise=noise if adaptive else noise.sum(axis=0),
        full=full,
        position=full[:, ::3, ::3].copy(),
    )
    for arr in (out.mean, out.drift, out.cov, out.noise, out.full, out.position):
        if arr is not None:
            arr.setflags(write=False)
    return out


class TrackerBank(ABC):
    """Batched tracker over ``M`` objects; built by :func:`make_tracker`.

    Attributes
    ----------
    config : TrackerConfig
    n_objects : int
    dt : float
        Sample time (s) between successive :meth:`step` calls.
    measurement_std : float
        ``max(noise_std, config.min_measurement_std)`` (m), the filter's ``sqrt(R)``.
    """

    def __init__(
        self, config: TrackerConfig, *, n_objects: int, dt: float, noise_std: float
    ) -> None:
        self.config = config
        self.n_objects = n_objects
        self.dt = dt
        self.measurement_std = max(noise_std, config.min_measurement_std)
        self.n_steps = 0
        # estimate() / predict(n) results of the current state (see _cached).
        self._cache_key: tuple[Any, ...] = ()
        self._cache: dict[Any, Any] = {}

    def _check_z(self, z: Any) -> np.ndarray:
        arr = np.asarray(z, dtype=float)
        if arr.shape != (self.n_objects, 2):
            raise ValueError(f"z must have shape ({self.n_objects}, 2), got {arr.shape}")
        if not np.isfinite(arr).all():  # the method: np.all() adds ~1 us of dispatch
            raise ValueError(f"z must be finite, got {arr!r}")
        return arr

    def _check_started(self) -> None:
        if self.n_steps == 0:
            raise RuntimeError("the tracker has no measurement yet: call step(z) first")

    def _state_key(self) -> tuple[Any, ...]:
        """The objects the outputs depend on; :meth:`step` replaces at least one of them."""
        return (self.n_steps, self.config)

    def _cached(self, key: Any, compute: Any) -> Any:
        """``compute()`` once per bank state and ``key``: a planner step asks for the same
        read-only estimate and predictions several times between two :meth:`step` calls.

        The state key is ``n_steps`` (compared by value) and the objects the outputs depend on
        (compared by identity: the bank replaces, never mutates, its state arrays).
        """
        skey = self._state_key()
        ck = self._cache_key
        if (
            len(ck) != len(skey)
            or ck[0] != skey[0]
            or any(a is not b for a, b in zip(ck[1:], skey[1:], strict=True))
        ):
            self._cache_key = skey
            self._cache = {}
        try:
            return self._cache[key]
        except KeyError:
            out = self._cache[key] = compute()
            return out

    @staticmethod
    def _check_n(n: Any) -> int:
        if not isinstance(n, int | np.integer) or isinstance(n, bool) or n < 0:
            raise ValueError(f"n must be an int >= 0, got {n!r}")
        if n > MAX_HORIZON:  # the CLI's bound, here too: 10**7 steps ran for minutes
            raise ValueError(f"n must be at most {MAX_HORIZON} steps, got {n!r}")
        return int(n)

    @abstractmethod
    def step(self, z: np.ndarray) -> None:
        """Feed the measured positions ``z (M, 2)`` (m) of the next sample time; the first call
        initialises."""

    @abstractmethod
    def estimate(self) -> Estimate:
        """The filtered estimate at the last sample time."""

    @abstractmethod
    def predict(self, n: int) -> Prediction:
        """Predictions for steps ``0..n`` ahead of the last sample time, Eq. (16)."""


class _RawBank(TrackerBank):
    def __init__(
        self, config: TrackerConfig, *, n_objects: int, dt: float, noise_std: float
    ) -> None:
        super().__init__(config, n_objects=n_objects, dt=dt, noise_std=noise_std)
        self._z = np.zeros((n_objects, 2))
        self._v = np.zeros((n_objects, 2))

    def step(self, z: np.ndarray) -> None:
        arr = self._check_z(z)
        self._v = (arr - self._z) / self.dt if self.n_steps else np.zeros_like(arr)
        self._z = arr.copy()
        self.n_steps += 1

    def _state_key(self) -> tuple[Any, ...]:
        return (self.n_steps, self.config, self._z, self._v)

    def estimate(self) -> Estimate:
        self._check_started()
        return self._cached("estimate", self._estimate)

    def _estimate(self) -> Estimate:
        m = self.n_objects
        cov = np.broadcast_to(self.measurement_std**2 * np.eye(2), (m, 2, 2)).copy()
        out = (self._z.copy(), self._v.copy(), np.zeros((m, 2)), cov)
        _readonly(*out)
        return Estimate(position=out[0], velocity=out[1], acceleration=out[2], position_cov=out[3])

    def predict(self, n: int) -> Prediction:
        self._check_started()
        n = self._check_n(n)
        return self._cached(n, lambda: self._predict(n))

    def _predict(self, n: int) -> Prediction:
        t = self.dt * np.arange(n + 1)[None, :, None]
        pos = self._z[:, None, :] + self._v[:, None, :] * t
        r2 = self.measurement_std**2
        pcov = np.broadcast_to(r2 * np.eye(2), (*pos.shape[:2], 2, 2)).copy()
        mean = np.zeros((*pos.shape[:2], 6))
        mean[..., 0], mean[..., 3] = pos[..., 0], pos[..., 1]
        mean[..., 1], mean[..., 4] = self._v[:, None, 0], self._v[:, None, 1]
        cov = np.zeros((*pos.shape[:2], 6, 6))
        cov[..., 0, 0] = cov[..., 3, 3] = r2
        _readonly(pos, pcov, mean, cov)
        return Prediction(position=pos, position_cov=pcov, mean=mean, cov=cov)


def _model_for(config: TrackerConfig, dt: float) -> M.DiscreteModel:
    c = config
    if c.model == "cv":
        return M.constant_velocity(dt, c.cv_sigma2)
    if c.model == "ca":
        return M.constant_acceleration(dt, c.ca_sigma2)
    if c.model == "singer":
        return M.singer(dt, c.singer_alpha, c.singer_sigma2)
    if c.model == "agauss":
        return M.current_statistical(dt, c.agauss_alpha, c.sigma2_init)
    if c.model == "igauss":
        return M.current_statistical(dt, c.igauss_alpha, c.sigma2_init)
    raise ValueError(f"config.model {c.model!r} is not a single-model Kalman tracker")


class _KalmanBank(TrackerBank):
    """CV, CA, Singer, adaptive Gauss and I-Gauss: per-axis batched Kalman filters."""

    def __init__(
        self, config: TrackerConfig, *, n_objects: int, dt: float, noise_std: float
    ) -> None:
        super().__init__(config, n_objects=n_objects, dt=dt, noise_std=noise_std)
        self.model = _model_for(config, dt)
        n = self.model.n
        self._h = M.position_measurement(n)
        self._r = np.full((1, 1), self.measurement_std**2)
        self._adaptive = config.model in ("agauss", "igauss")
        self._fuzzy = FuzzyLambda(config.fuzzy) if config.model == "igauss" else None
        self.sigma2 = np.full((n_objects, 2), config.sigma2_init) if self._adaptive else None
        self.state: K.GaussianState | None = None
        self._history: list[np.ndarray] = []  # posterior means, newest last (at most 3)
        self._prior_acc: np.ndarray | None = None
        self.last_innovation = np.zeros((n_objects, 2))
        self.last_innovation_var = np.zeros((n_objects, 2))
        self.last_lambda: np.ndarray | None = None
        self._maps: dict[tuple[int, M.DiscreteModel], _HorizonMaps] = {}  # per horizon, model

    def _initial_state(self, z: np.ndarray) -> K.GaussianState:
        n, m, c = self.model.n, self.n_objects, self.config
        mean = np.zeros((m, 2, n))
        mean[..., 0] = z
        var = [self.measurement_std**2, c.init_velocity_std**2, c.init_acceleration_std**2][:n]
        cov = np.broadcast_to(np.diag(var), (m, 2, n, n)).copy()
        return K.GaussianState.trusted(mean, cov)

    def _a_bar(self, state: K.GaussianState) -> np.ndarray | None:
        if self.model.u is None:
            return None
        if self.config.mean_acceleration == "predicted" and self._prior_acc is not None:
            return self._prior_acc
        return state.mean[..., 2]

    def step(self, z: np.ndarray) -> None:
        arr = self._check_z(z)
        if self.state is None:
            self.state = self._initial_state(arr)
            self._history = [self.state.mean]
            self.n_steps = 1
            return
        prior, res = K.predict_update(
            self.state,
            self.model,
            arr[..., None],
            self._h,
            self._r,
            sigma2=self.sigma2,
            a_bar=self._a_bar(self.state),
        )
        self.state = res.state
        self.last_innovation = res.innovation[..., 0]
        self.last_innovation_var = res.innovation_cov[..., 0, 0]
        if self.model.u is not None:
            self._prior_acc = prior.mean[..., 2]
        self._history = [*self._history[-2:], res.state.mean]
        if self._adaptive:
            self._adapt(prior)
        self.n_steps += 1

    def _adapt(self, prior: K.GaussianState) -> None:
        c, h = self.config, self._history
        if c.model == "agauss":
            self.sigma2 = variance_adaptive_gauss(
                h[-1][..., 2], h[-2][..., 2], dt=self.dt, b=c.agauss_b, floor=c.sigma2_floor
            )
            return
        assert self._fuzzy is not None
        a_n, r_n = normalise_inputs(
            prior.mean[..., 2], self.last_innovation, self.last_innovation_var, c.fuzzy
        )
        self.last_lambda = self._fuzzy(a_n, r_n)
        if len(h) >= 3:
            # Eq. (15) without re-checking dt, floor (the validated config) and lambda (the
            # engine's output, between its output levels) at every sample.
            self.sigma2 = igauss_unchecked(
                h[-1][..., 1],
                h[-2][..., 1],
                h[-3][..., 1],
                h[-1][..., 2],
                h[-2][..., 2],
                dt=self.dt,
                lam=self.last_lambda,
                floor=c.sigma2_floor,
            )

    def _state_key(self) -> tuple[Any, ...]:
        return (
            self.n_steps, self.config, self.model, self.state, self.sigma2, self._prior_acc,
        )  # fmt: skip

    def estimate(self) -> Estimate:
        self._check_started()
        return self._cached("estimate", self._estimate)

    def _estimate(self) -> Estimate:
        assert self.state is not None
        mean, cov = self.state.mean, self.state.cov
        m = self.n_objects
        acc = mean[..., 2].copy() if self.model.n == 3 else np.zeros((m, 2))
        pcov = np.zeros((m, 2, 2))
        pcov[:, 0, 0], pcov[:, 1, 1] = cov[:, 0, 0, 0], cov[:, 1, 0, 0]
        out = (mean[..., 0].copy(), mean[..., 1].copy(), acc, pcov)
        _readonly(*out)
        return Estimate(position=out[0], velocity=out[1], acceleration=out[2], position_cov=out[3])

    def predict(self, n: int) -> Prediction:
        self._check_started()
        n = self._check_n(n)
        return self._cached(n, lambda: self._predict(n))

    def _predict(self, n: int) -> Prediction:
        """Eq. (16) in closed form: each output is one product with the horizon's maps
        (:func:`_horizon_maps`, built once per model and horizon), instead of ``n`` steps of
        the recursion and a re-assembly of its per-axis layout; equal to
        :meth:`_predict_recursive` to rounding (``tests/tracking/test_predict_fast.py``)."""
        state = self.state
        assert state is not None
        model = self.model
        if model.phi.ndim != 2 or (model.u is not None and model.u.ndim != 1):
            return self._predict_recursive(n)
        maps = self._maps.get((n, model))
        if maps is None:
            maps = self._maps[n, model] = _horizon_maps(model, n, self.sigma2 is not None)
        m, k = self.n_objects, n + 1
        mean, cov = state.mean, state.cov
        nx = mean.shape[-1]
        m6 = mean.reshape(m, 2 * nx) @ maps.mean
        a_bar = self._a_bar(state)
        if maps.drift is not None and a_bar is not None:
            m6 += a_bar @ maps.drift
        sigma2 = self.sigma2  # the bank replaces it at its next step, never mutates it
        memo: list[np.ndarray] = []

        def propagated() -> np.ndarray:  # both covariances are slices of this one product
            if not memo:
                u = cov.reshape(m, 2 * nx * nx) @ maps.cov
                if sigma2 is None:
                    u += maps.noise
                else:
                    u += M._check_sigma2(sigma2) @ maps.noise
                memo.append(u)
            return memo[0]

        def position_cov() -> np.ndarray:
            pcov = propagated()[:, maps.position]
            pcov.setflags(write=False)
            return pcov

        def full_cov() -> np.ndarray:
            c6 = propagated()[:, maps.full]  # (M, K, 6, 6): symmetric and zero-padded
            c6.setflags(write=False)
            return c6

        m6 = m6.reshape(m, k, 6)
        pos = m6[:, :, ::3].copy()
        _readonly(pos, m6)
        return Prediction(position=pos, position_cov=position_cov, mean=m6, cov=full_cov)

    def _predict_recursive(self, n: int) -> Prediction:
        """Eq. (16) by :func:`toolkit.tracking.kalman.predict_n`'s recursion (the reference of
        :meth:`_predict`, and its path for a batched model)."""
        assert self.state is not None
        q = self.model.q if self.sigma2 is None else self.model.noise(self.sigma2)
        a_bar = self._a_bar(self.state)
        drift = None if a_bar is None or self.model.u is None else self.model.u * a_bar[..., None]
        means, covs = K.predict_n(self.state, self.model.phi, q, n, drift)  # (M, 2, n+1, k)
        # Copies out of the per-axis layout: no arithmetic, so bitwise what the layout holds.
        pos = means[..., 0].transpose(0, 2, 1).copy()  # (M, n+1, 2)
        pcov = np.zeros((*pos.shape, 2))
        pcov[..., 0, 0], pcov[..., 1, 1] = covs[:, 0, :, 0, 0], covs[:, 1, :, 0, 0]
        m6, c6 = _pad3_axes(means, covs)
        _readonly(pos, pcov, m6, c6)
        return Prediction(position=pos, position_cov=pcov, mean=m6, cov=c6)


def make_tracker(
    config: TrackerConfig, *, n_objects: int, dt: float, noise_std: float
) -> TrackerBank:
    """Build the tracker bank for ``n_objects`` objects sampled every ``dt`` seconds.

    Parameters
    ----------
    config : TrackerConfig
    n_objects : int
        Number of tracked objects ``M >= 0`` (all obstacles, or the target).
    dt : float
        Sample time (s), > 0.
    noise_std : float
        Standard deviation (m) of the position measurement noise per axis, >= 0.
    """
    if not isinstance(config, TrackerConfig):
        raise ValueError(f"config must be a TrackerConfig, got {type(config).__name__}")
    if not isinstance(n_objects, int | np.integer) or isinstance(n_objects, bool) or n_objects < 0:
        raise ValueError(f"n_objects must be an int >= 0, got {n_objects!r}")
    if not isinstance(dt, int | float) or not math.isfinite(dt) or dt <= 0:
        raise ValueError(f"dt must be a finite number > 0, got {dt!r}")
    if not isinstance(noise_std, int | float) or not math.isfinite(noise_std) or noise_std < 0:
        raise ValueError(f"noise_std must be a finite number >= 0, got {noise_std!r}")
    kw: dict[str, Any] = {
        "n_objects": int(n_objects),
        "dt": float(dt),
        "noise_std": float(noise_std),
    }
    if config.model == "raw":
        return _RawBank(config, **kw)
    if config.model == "imm-igauss":
        from toolkit.tracking.imm_bank import IMMBank  # imports bank: kept out of module scope

        return IMMBank(config, **kw)
    return _KalmanBank(config, **kw)


class TrackerView:
    """Objects ``start:stop`` of a shared bank, read like a bank of their own.

    :meth:`estimate` and :meth:`predict` return the shared bank's outputs sliced to these
    objects (read-only views, cached per bank state); the shared bank is stepped by its
    :class:`TrackerGroup`.
    """

    __slots__ = ("_bank", "_slice", "n_objects")

    def __init__(self, bank: TrackerBank, start: int, stop: int) -> None:
        self._bank = bank
        self._slice = slice(start, stop)
        self.n_objects = stop - start

    @property
    def config(self) -> TrackerConfig:
        return self._bank.config

    @property
    def dt(self) -> float:
        return self._bank.dt

    def estimate(self) -> Estimate:
        """The shared bank's :meth:`TrackerBank.estimate`, these objects only."""
        return self._bank._cached(("view-estimate", self._slice.start), self._estimate)

    def _estimate(self) -> Estimate:
        e, sl = self._bank.estimate(), self._slice
        return Estimate(
            position=e.position[sl],
            velocity=e.velocity[sl],
            acceleration=e.acceleration[sl],
            position_cov=lambda: e.position_cov[sl],
        )

    def predict(self, n: int) -> Prediction:
        """The shared bank's :meth:`TrackerBank.predict`, these objects only."""
        n = TrackerBank._check_n(n)
        self._bank._check_started()
        return self._bank._cached(("view-predict", self._slice.start, n), lambda: self._predict(n))

    def _predict(self, n: int) -> Prediction:
        p, sl = self._bank.predict(n), self._slice
        return Prediction(
            position=p.position[sl],
            position_cov=lambda: p.position_cov[sl],
            mean=p.mean[sl],
            cov=lambda: p.cov[sl],
        )


class TrackerGroup:
    """The trackers of an episode's object groups (the target, the obstacles) from one config.

    The "imm-igauss" bank filters every object of every group in one batched bank (one
    numpy pass per sample time instead of one per group), each object with its own group's
    measurement noise; its outputs are bit-identical to one bank per group
    (``tests/tracking/test_imm_fast.py``: the bank's arithmetic does not depend on the batch).
    The other trackers' small-batch paths depend on the batch size, so they keep one bank
    per group.

    Parameters
    ----------
    config : TrackerConfig
    sizes : sequence of int
        Objects per group (each >= 1).
    dt : float
        Sample time (s).
    noise_stds : sequence of float
        Each group's measurement noise std (m).

    Attributes
    ----------
    views : tuple
        Per group, a :class:`TrackerView` of the shared bank or the group's own bank.
    """

    def __init__(
        self,
        config: TrackerConfig,
        *,
        sizes: Sequence[int],
        dt: float,
        noise_stds: Sequence[float],
    ) -> None:
        if len(sizes) != len(noise_stds) or any(int(k) < 1 for k in sizes):
            raise ValueError(
                f"sizes (each >= 1) and noise_stds must have equal lengths, got {sizes}, {noise_stds}"
            )
        self._shared: TrackerBank | None = None
        if config.model == "imm-igauss":
            from toolkit.tracking.imm_bank import IMMBank  # imports bank: kept out of module scope

            total = int(sum(sizes))
            per_object = tuple(
                float(sd) for k, sd in zip(sizes, noise_stds, strict=True) for _ in range(k)
            )
            if not isinstance(dt, int | float) or not math.isfinite(dt) or dt <= 0:
                raise ValueError(f"dt must be a finite number > 0, got {dt!r}")
            if not all(math.isfinite(sd) and sd >= 0 for sd in per_object):
                raise ValueError(f"noise_stds must be finite numbers >= 0, got {noise_stds}")
            self._shared = IMMBank(
                config,
                n_objects=total,
                dt=float(dt),
                noise_std=float(noise_stds[0]),
                object_noise_std=per_object,
            )
            starts = np.concatenate([[0], np.cumsum(sizes)]).tolist()
            self.views: tuple[Any, ...] = tuple(
                TrackerView(self._shared, a, b) for a, b in itertools.pairwise(starts)
            )
        else:
            self.views = tuple(
                make_tracker(config, n_objects=int(k), dt=dt, noise_std=float(sd))
                for k, sd in zip(sizes, noise_stds, strict=True)
            )

    def step(self, zs: Sequence[np.ndarray]) -> None:
        """Feed each group's measured positions ``(size, 2)`` of the next sample time."""
        if self._shared is not None:
            self._shared.step(np.concatenate(zs))
        else:
            for bank, z in zip(self.views, zs, strict=True):
                bank.step(z)

"""Section 4.2: prediction error of a tracker on one moving point (motion states, Tables 5-8).

:func:`track_motion` simulates noisy position measurements of a ``toolkit.motion`` moving
point, runs one tracker bank over them and scores its ``horizon``-step-ahead predicted
positions against the true positions. Definitions (also in docs/tracking.md):

- times ``t_k = k dt`` for ``k = 0 .. K-1``, ``K = floor(duration / dt) + 1``;
- measurements ``z_k = p(t_k) + v_k``, ``v_k ~ N(0, noise_std^2 I_2)`` drawn from
  ``numpy.random.default_rng(seed)`` (one ``(K, 2)`` draw);
- after the tracker has processed ``z_0 .. z_k``, its prediction ``h = horizon`` steps ahead
  is ``p_hat(k+h | k) = tracker.predict(h).position[:, h]`` with covariance
  ``P(k+h | k)`` (position block); the error is ``e_k = p_hat(k+h | k) - p(t_{k+h})`` for
  every ``k`` with ``k + h <= K - 1`` (no warm-up is discarded);
- ``rmse_x = sqrt(mean_k e_{k,x}^2)``, ``me_x = mean_k e_{k,x}`` (likewise for y);
- ``nees_mean = mean_k e_k^T P(k+h | k)^-1 e_k`` (2 degrees of freedom for a consistent
  tracker);
- ``nis_mean = mean_k r_k^T S_k^-1 r_k`` over ``k = 0 .. K-2``, with the one-step innovation
  ``r_k = z_{k+1} - p_hat(k+1 | k)`` and ``S_k = P(k+1 | k) + R``, ``R`` the tracker's own
  measurement covariance ``max(noise_std, min_measurement_std)^2 I_2`` (2 dof).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from toolkit.motion import Circular, ConstantAcceleration, Piecewise
from toolkit.tracking import TrackerConfig, make_tracker

__all__ = ["track_motion"]


def track_motion(
    motion: ConstantAcceleration | Piecewise | Circular,
    *,
    model: str,
    seed: int,
    noise_std: float,
    dt: float,
    horizon: int,
    tracker_overrides: dict[str, Any] | None = None,
    duration: float = 300.0,
) -> dict[str, Any]:
    """Track one moving point and score the ``horizon``-step prediction (module docstring).

    Parameters
    ----------
    motion : ConstantAcceleration, Piecewise or Circular
        The true motion (``toolkit.motion``), e.g. one of the paper's motion states 1-4.
    model : str
        ``TrackerConfig.model``: "raw", "cv", "ca", "singer", "agauss", "igauss" or
        "imm-igauss".
    seed : int
        Seed of the measurement noise.
    noise_std : float
        Measurement noise std per axis (m), >= 0.
    dt : float
        Sample time (s), > 0.
    horizon : int
        Prediction horizon ``h`` in steps, >= 1.
    tracker_overrides : dict, optional
        Further ``TrackerConfig`` fields (validated; unknown names raise).
    duration : float
        Simulated time span (s), >= ``horizon * dt``. Default 300 s (Tables 5-7); Table 8
        runs 62 s.

    Returns
    -------
    dict
        ``{motion, model, seed, rmse_x, rmse_y, me_x, me_y, nees_mean, nis_mean}``; errors
        in m, ``motion`` the motion's ``kind``.
    """
    if not isinstance(horizon, int) or isinstance(horizon, bool) or horizon < 1:
        raise ValueError(f"horizon must be an int >= 1, got {horizon!r}")
    if not isinstance(dt, int | float) or not math.isfinite(dt) or dt <= 0:
        raise ValueError(f"dt must be a finite number > 0, got {dt!r}")
    if (
        not isinstance(duration, int | float)
        or not math.isfinite(duration)
        or duration < horizon * dt
    ):
        raise ValueError(f"duration must be >= horizon * dt = {horizon * dt}, got {duration!r}")
    overrides = dict(tracker_overrides or {})
    if "model" in overrides:
        raise ValueError(
            f"tracker_overrides must not set 'model' (got {overrides['model']!r}); use model="
        )
    config = TrackerConfig(model=model, **overrides)  # type: ignore[arg-type]
    n = math.floor(duration / dt + 1e-9) + 1
    t = dt * np.arange(n)
    truth, _, _ = motion.state(t)
    rng = np.random.default_rng(seed)
    z = truth + rng.normal(0.0, 1.0, size=(n, 2)) * noise_std
    tracker = make_tracker(config, n_objects=1, dt=float(dt), noise_std=float(noise_std))
    r_meas = tracker.measurement_std**2 * np.eye(2)
    errors, nees, nis = [], [], []
    for k in range(n):
        tracker.step(z[k : k + 1])
        if k + 1 >= n:
            break
        pred = tracker.predict(horizon)
        r1 = z[k + 1] - pred.position[0, 1]
        s1 = pred.position_cov[0, 1] + r_meas
        nis.append(float(r1 @ np.linalg.solve(s1, r1)))
        if k + horizon <= n - 1:
            e = pred.position[0, horizon] - truth[k + horizon]
            errors.append(e)
            nees.append(float(e @ np.linalg.solve(pred.position_cov[0, horizon], e)))
    err = np.asarray(errors)
    return {
        "motion": motion.kind,
        "model": model,
        "seed": seed,
        "rmse_x": float(np.sqrt(np.mean(err[:, 0] ** 2))),
        "rmse_y": float(np.sqrt(np.mean(err[:, 1] ** 2))),
        "me_x": float(np.mean(err[:, 0])),
        "me_y": float(np.mean(err[:, 1])),
        "nees_mean": float(np.mean(nees)),
        "nis_mean": float(np.mean(nis)),
    }

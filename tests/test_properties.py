"""Property tests (hypothesis) of invariants the vehicle and the Kalman filter must keep.

Derandomised: hypothesis draws the same examples on every run, so a failure recurs.

* Vehicle, Eq. (1) with the yaw-rate limit: over one step the speed moves toward the clipped
  command without overshoot, the heading turns toward the command by no more than the wrapped
  error and no faster than ``max_yaw_rate``, and the distance covered is bounded by the
  larger of the two speeds.
* Kalman filter: a prediction keeps the covariance symmetric positive semi-definite and adds
  at least ``Q``; a measurement update keeps it symmetric PSD and never increases it
  (``P_prior - P_post`` is PSD, in the Loewner order) for any PSD prior and ``R > 0``.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from toolkit.ops import NUMPY, wrap_angle
from toolkit.tracking import kalman as K
from toolkit.tracking import models as M
from toolkit.vehicle import VehicleParams, VehicleState, step

PROPERTY = settings(max_examples=40, deadline=None, derandomize=True)
TOL = 1e-9

angle = st.floats(-math.pi, math.pi, allow_nan=False)
params = st.builds(
    VehicleParams,
    cruise_speed=st.just(0.5),
    max_speed=st.floats(0.5, 3.0),
    tau_v=st.floats(0.2, 5.0),
    tau_psi=st.floats(0.2, 5.0),
    max_yaw_rate=st.floats(0.05, 3.0),
)


@PROPERTY
@given(
    p=params, psi=angle, v=st.floats(0.0, 3.0), psi_c=angle, v_c=st.floats(-1.0, 4.0),
    dt=st.floats(0.05, 2.0), substeps=st.integers(1, 8),
)  # fmt: skip
def test_one_vehicle_step_respects_the_lags_and_limits(p, psi, v, psi_c, v_c, dt, substeps):
    s0 = VehicleState(x=0.0, y=0.0, psi=psi, v=v)
    s1 = step(s0, psi_c, v_c, dt, p, substeps)
    target = min(max(v_c, 0.0), p.max_speed)
    lo, hi = min(v, target), max(v, target)
    assert lo - TOL <= s1.v <= hi + TOL  # toward the command, no overshoot
    err = float(wrap_angle(NUMPY, psi_c - psi))
    turn = float(wrap_angle(NUMPY, s1.psi - psi))
    assert abs(turn) <= min(abs(err), p.max_yaw_rate * dt) + 1e-9
    assert turn * err >= -1e-12  # never away from the command
    assert math.hypot(s1.x, s1.y) <= max(v, target) * dt * (1 + 1e-9) + 1e-12


def _psd(n: int) -> st.SearchStrategy[np.ndarray]:
    """A random symmetric PSD matrix ``A A^T + eps I`` with entries of moderate size."""
    entries = st.lists(st.floats(-2.0, 2.0), min_size=n * n, max_size=n * n)
    return entries.map(lambda e: (lambda a: a @ a.T + 1e-6 * np.eye(n))(np.reshape(e, (n, n))))


def _is_psd(a: np.ndarray, scale: float) -> bool:
    return bool(
        np.allclose(a, a.T, atol=1e-12 * scale) and np.linalg.eigvalsh(a).min() >= -1e-9 * scale
    )


models = st.one_of(
    st.builds(M.constant_velocity, st.floats(0.05, 2.0), st.floats(0.01, 5.0)),
    st.builds(M.constant_acceleration, st.floats(0.05, 2.0), st.floats(0.01, 5.0)),
    st.builds(M.singer, st.floats(0.05, 2.0), st.floats(0.01, 5.0), st.floats(0.01, 5.0)),
)


@PROPERTY
@given(model=models, data=st.data())
def test_prediction_keeps_the_covariance_psd_and_adds_the_process_noise(model, data):
    n = model.n
    P = data.draw(_psd(n))
    x = np.asarray(data.draw(st.lists(st.floats(-10.0, 10.0), min_size=n, max_size=n)))
    out = K.predict(K.GaussianState(x, P), model)
    scale = max(1.0, float(np.abs(out.cov).max()))
    assert _is_psd(out.cov, scale)
    Q = out.cov - model.phi @ P @ model.phi.T
    assert _is_psd(Q, scale)  # P' - Phi P Phi^T is the (PSD) process noise


@PROPERTY
@given(n=st.sampled_from([2, 3]), r=st.floats(1e-4, 10.0), z=st.floats(-20.0, 20.0), data=st.data())
def test_an_update_never_increases_the_covariance(n, r, z, data):
    P = data.draw(_psd(n))
    x = np.asarray(data.draw(st.lists(st.floats(-10.0, 10.0), min_size=n, max_size=n)))
    H = M.position_measurement(n)
    post = K.update(K.GaussianState(x, P), np.array([z]), H, np.array([[r]])).state
    scale = max(1.0, float(np.abs(P).max()))
    assert _is_psd(post.cov, scale)
    assert _is_psd(P - post.cov, scale)  # Loewner order: information never lost
    # the position variance shrinks exactly as the scalar Kalman formula says
    assert math.isclose(post.cov[0, 0], P[0, 0] * r / (P[0, 0] + r), rel_tol=1e-9, abs_tol=1e-12)

"""The AUV model of the paper's Section 2: Eq. (1) lags and the Eq. (3) field-of-view bound.

Eq. (1), with the heading error wrapped and a physical yaw-rate limit ``r_max``::

    dx/dt   = V cos(psi)             dy/dt = V sin(psi)
    dV/dt   = (V_c - V) / tau_v
    dpsi/dt = clip(wrap(psi_c - psi) / tau_psi, -r_max, r_max)

Integration scheme (stated once, used by the simulator *and* by the planners' predictions):
with the commands held constant over a step, the speed and heading lags have exact closed-form
solutions (the saturated heading lag is a ramp followed by an exponential, see
:func:`heading_error`). Position is the integral of ``V(t) [cos psi(t), sin psi(t)]`` and is
computed by composite Simpson quadrature with ``substeps`` panels per step, on those exact
``V(t)``, ``psi(t)``. The simulator uses many panels; the planners' N-step predictions use a
few (a named parameter). The formulas are written against :mod:`toolkit.ops`, so the same
code builds CasADi graphs for MPC.

The vehicle's own state is known exactly (no navigation error).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np

from toolkit.ops import NUMPY, all_true, wrap_angle


@dataclass(frozen=True, kw_only=True)
class VehicleParams:
    """Parameters of the Eq. (1) vehicle. SI units, radians.

    Parameters
    ----------
    cruise_speed : float
        Nominal commanded speed, m/s.
    max_speed : float
        Commanded speeds are clipped to ``[0, max_speed]``, m/s.
    tau_v, tau_psi : float
        Time constants of the speed and heading lags, s (> 0).
    max_yaw_rate : float
        Physical yaw-rate limit ``r_max``, rad/s (> 0).
    fov : float
        Sonar horizontal field of view (Eq. 3), rad, in (0, 2 pi].
    """

    cruise_speed: float = 1.0
    max_speed: float = 2.0
    tau_v: float = 1.0
    tau_psi: float = 1.0
    max_yaw_rate: float = np.deg2rad(30.0)
    fov: float = np.deg2rad(120.0)

    def __post_init__(self) -> None:
        for name in ("max_speed", "tau_v", "tau_psi", "max_yaw_rate", "fov"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"VehicleParams.{name}: must be finite and > 0, got {v!r}")
        if not (np.isfinite(self.cruise_speed) and 0 <= self.cruise_speed <= self.max_speed):
            raise ValueError(
                f"VehicleParams.cruise_speed: must be in [0, max_speed={self.max_speed}], "
                f"got {self.cruise_speed!r}"
            )
        if self.fov > 2 * np.pi + 1e-12:
            raise ValueError(f"VehicleParams.fov: must be <= 2 pi rad, got {self.fov!r}")


@dataclass(frozen=True, kw_only=True)
class VehicleState:
    """Planar AUV state: position (m, earth frame), heading (rad from +x, CCW), speed (m/s)."""

    x: float
    y: float
    psi: float
    v: float

    @property
    def position(self) -> np.ndarray:
        return np.array([self.x, self.y])


def heading_error(xp: Any, e0: Any, t: Any, tau: float, rate_max: float) -> Any:
    """Remaining heading error ``e(t) = psi_c - psi(t)`` of the saturated Eq. (1) lag.

    Solves ``de/dt = -clip(e / tau, -r, r)`` exactly: a ramp at the rate limit until
    ``|e| = r tau`` (time ``t1 = max(0, (|e0| - r tau) / r)``), then exponential decay::

        e(t) = (e0 - sign(e0) r min(t, t1)) * exp(-max(t - t1, 0) / tau)

    Branch-free (only ``fmin``/``fmax``), so it is smooth enough for CasADi except at the
    switching time.

    Parameters
    ----------
    e0 : array_like
        Initial wrapped heading error, rad; broadcasts with ``t``.
    t : array_like
        Times since the command was applied, s (>= 0).
    tau : float
        Heading time constant, s.
    rate_max : float
        Yaw-rate limit, rad/s.
    """
    t1 = xp.fmax((xp.fabs(e0) - rate_max * tau) / rate_max, 0.0)
    return (e0 - xp.sign(e0) * rate_max * xp.fmin(t, t1)) * xp.exp(-xp.fmax(t - t1, 0.0) / tau)


@cache
def _simpson_weights(n_steps: int, substeps: int) -> tuple[np.ndarray, np.ndarray]:
    """Node times (in units of the step) and the cumulative Simpson weight matrix.

    Returns ``tn`` of shape ``(n_nodes,)`` with ``n_nodes = 2 n_steps substeps + 1`` and ``W`` of
    shape ``(n_steps, n_nodes)`` such that ``(W @ f) * dt`` integrates ``f`` from 0 to each step
    end.
    """
    if n_steps < 1 or substeps < 1:
        raise ValueError(f"n_steps and substeps must be >= 1, got {n_steps}, {substeps}")
    n_nodes = 2 * n_steps * substeps + 1
    tn = np.arange(n_nodes) / (2.0 * substeps)
    W = np.zeros((n_steps, n_nodes))
    panel = np.array([1.0, 4.0, 1.0]) / (6.0 * substeps)
    for j in range(n_steps):
        for p in range((j + 1) * substeps):
            W[j, 2 * p : 2 * p + 3] += panel
    tn.setflags(write=False)
    W.setflags(write=False)
    return tn, W


@cache
def _numpy_tables(
    n_steps: int, substeps: int, dt: float, tau_v: float, tau_psi: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Node times ``t``, ``dt W``, ``exp(-t/tau_v)`` and ``exp(-t/tau_psi)``."""
    tn, W = _simpson_weights(n_steps, substeps)
    t = tn * dt
    out = (t, W * dt, np.exp(-t / tau_v), np.exp(-t / tau_psi))
    for a in out:
        a.setflags(write=False)
    return out


@cache
def _numpy_tables_nd(
    n_steps: int, substeps: int, dt: float, tau_v: float, tau_psi: float, nd: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_numpy_tables` with ``t`` and the two decays shaped ``(n_nodes,) + (1,) * nd``."""
    t, wdt, ev, epsi = _numpy_tables(n_steps, substeps, dt, tau_v, tau_psi)
    if nd == 0:
        return t, wdt, ev, epsi
    shape = (-1,) + (1,) * nd
    return t.reshape(shape), wdt, ev.reshape(shape), epsi.reshape(shape)


def _rollout_numpy(
    x: Any, y: Any, psi: Any, v: Any, v_c: Any, e0: Any,
    dt: float, n_steps: int, substeps: int, params: VehicleParams,
) -> tuple[Any, Any, Any, Any]:  # fmt: skip
    """The numpy branch of :func:`rollout`: the same formulas, laid out for speed.

    The quadrature nodes are put on the *first* axis (``(n_nodes, *S)`` for inputs that
    broadcast to shape ``S``), so every elementwise pass runs over long contiguous rows; the
    outputs are returned as views with the step axis last, as documented. The per-call
    constants are cached, and when no heading error reaches the yaw-rate limit
    (``|e0| <= r_max tau_psi``, so ``t1 = 0``) :func:`heading_error` reduces exactly to
    ``e0 exp(-t/tau_psi)``. This path is the inner loop of the planners' batched costs
    (``toolkit.cost``), hence the in-place passes; ``tests/cost/test_rollout_numpy.py`` checks
    it against the reference formulas.
    """
    tau, r = params.tau_psi, params.max_yaw_rate
    x, y, psi, v, v_c, e0 = (
        np.asarray(x, dtype=float), np.asarray(y, dtype=float), np.asarray(psi, dtype=float),
        np.asarray(v, dtype=float), np.asarray(v_c, dtype=float), np.asarray(e0, dtype=float),
    )  # fmt: skip
    nd = max(x.ndim, y.ndim, psi.ndim, v.ndim, v_c.ndim, e0.ndim)
    # Node axis first, broadcasting against inputs of any rank.
    t, wdt, ev, epsi = _numpy_tables_nd(
        n_steps, substeps, float(dt), params.tau_v, params.tau_psi, nd
    )
    # "not all within": a NaN row must not switch the saturated branch off for the others.
    if e0.size and not (abs(float(e0)) <= r * tau if nd == 0 else (np.abs(e0) <= r * tau).all()):
        # heading_error(), evaluated with in-place passes (same operations, same rounding).
        t1 = np.maximum((np.abs(e0) - r * tau) / r, 0.0)
        err = np.minimum(t, t1)
        err *= np.sign(e0) * r
        np.subtract(e0, err, out=err)
        decay = np.subtract(t, t1)
        np.maximum(decay, 0.0, out=decay)
        np.divide(decay, -tau, out=decay)
        err *= np.exp(decay, out=decay)
    else:
        err = epsi * e0
    psi_t = (psi + e0) - err
    v_t = ev * (v - v_c)
    v_t += v_c
    fx = v_t * np.cos(psi_t)
    fy = v_t * np.sin(psi_t)
    k = 2 * substeps
    if nd <= 1:
        px, py = x + wdt @ fx, y + wdt @ fy
    else:
        shape = fx.shape
        px = x + (wdt @ fx.reshape(shape[0], -1)).reshape((n_steps, *shape[1:]))
        py = y + (wdt @ fy.reshape(shape[0], -1)).reshape((n_steps, *shape[1:]))
    # Each output keeps the broadcast shape of its own inputs (as with a trailing node axis):
    # drop the leading unit axes the node-first layout padded it with, then move steps last.
    nat_psi, nat_v = max(psi.ndim, e0.ndim), max(v.ndim, v_c.ndim)
    nat_f = max(nat_psi, nat_v)
    outs = []
    for a, nat in (
        (px, max(x.ndim, nat_f)),
        (py, max(y.ndim, nat_f)),
        (psi_t[k::k], nat_psi),
        (v_t[k::k], nat_v),
    ):
        if nat < a.ndim - 1:
            a = a.reshape(a.shape[:1] + a.shape[a.ndim - nat :])
        outs.append(a.T if a.ndim <= 2 else np.moveaxis(a, 0, -1))
    return outs[0], outs[1], outs[2], outs[3]


@cache
def _speed_lag(n: int, c: float) -> tuple[np.ndarray, np.ndarray]:
    """``L`` (n, n) and ``c^j`` (n, 1) with ``v_s = L vc + c^j v``: the speed lag's step starts."""
    j = np.arange(n)
    p = j[:, None] - 1 - j[None, :]
    lag = np.where(p >= 0, (1.0 - c) * c ** np.maximum(p, 0), 0.0)
    decay = (c**j)[:, None]
    lag.setflags(write=False)
    decay.setflags(write=False)
    return lag, decay


def rollout_sequence_numpy(
    x: Any,
    y: Any,
    psi: Any,
    v: Any,
    psi_c: np.ndarray,
    v_c: np.ndarray,
    *,
    dt: float,
    params: VehicleParams,
    substeps: int = 1,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Eq. (1) under a *sequence* of commands, one per step, for a batch (numpy).

    The same vehicle as ``N`` chained one-step :func:`rollout` calls, each step starting where
    the last ended, but laid out for speed: only the step-end heading and speed, which the
    next step needs, are advanced in a loop over steps (a few operations on ``(B,)`` arrays
    each; the linear speed lag in closed form); the quadrature nodes of all steps are then
    evaluated together and the position increments summed in order (``x_{j+1} = x_j +
    dx_j``, the chained calls' additions). Equal to the chained calls to rounding
    (``tests/cost/test_rollout_numpy.py``).

    Parameters
    ----------
    x, y, psi, v : float or ndarray, shape (B,)
        Initial position (m), heading (rad) and speed (m/s).
    psi_c, v_c : ndarray, shape (N, B)
        Commanded heading (rad) and speed (m/s) of step ``j`` (``v_c`` clipped to
        ``[0, max_speed]``).
    dt : float
        Step, s (> 0).
    params : VehicleParams
    substeps : int
        Simpson panels per step.

    Returns
    -------
    px, py, psi_n, v_n : ndarray, shape (N, B)
        Positions (m), headings (rad, unwrapped continuation of ``psi``) and speeds (m/s) at
        the ends of steps ``1..N``.
    """
    if not dt > 0:
        raise ValueError(f"rollout_sequence_numpy: dt must be > 0, got {dt!r}")
    pc = np.asarray(psi_c, dtype=float)
    vc = np.asarray(v_c, dtype=float)
    if pc.ndim != 2 or vc.shape != pc.shape:
        raise ValueError(
            f"rollout_sequence_numpy: psi_c and v_c must both have shape (N, B), got "
            f"{pc.shape} and {vc.shape}"
        )
    n, b = pc.shape
    t, wdt, ev, epsi = _numpy_tables(1, substeps, float(dt), params.tau_v, params.tau_psi)
    tau, r = params.tau_psi, params.max_yaw_rate
    vc = np.fmin(np.fmax(vc, 0.0), params.max_speed)  # as rollout(): a NaN command reads 0
    # Step starts: heading and wrapped heading error of every step, advanced in order (the
    # yaw-rate saturation makes this recursion nonlinear); the speed lag is linear, so its step
    # starts come from one matrix product: v_s[j] = c^j v + sum_{i<j} c^(j-1-i) (1 - c) vc_i.
    psi_s = np.empty((n, b))
    e0 = np.empty((n, b))
    ps0 = np.broadcast_to(np.asarray(psi, dtype=float), (b,))
    epsi1, t1_end, rt = float(epsi[-1]), float(t[-1]), r * tau
    # First optimistically: every step unsaturated (the usual case), without a check per
    # step; if some |e| then exceeds r tau (or is NaN), the exact loop below redoes it all.
    # The unsaturated steps do the same operations in both loops, so the result is bitwise
    # the one of the exact loop.
    ps = ps0
    for j in range(n):
        psi_s[j] = ps
        d = pc[j] - ps
        e = np.arctan2(np.sin(d), np.cos(d), out=e0[j])
        ps = (ps + e) - epsi1 * e
    unsaturated = bool(all_true(np.abs(e0) <= rt, axis=None))
    if not unsaturated:
        ps = ps0
        for j in range(n):
            psi_s[j] = ps
            d = pc[j] - ps
            e = np.arctan2(np.sin(d), np.cos(d))
            e0[j] = e
            # Unsaturated unless some |e| exceeds r tau ("not all within": a NaN row counts).
            within = all_true(np.abs(e) <= rt)
            err = epsi1 * e if within else heading_error(NUMPY, e, t1_end, tau, r)
            ps = (ps + e) - err
    lag, decay = _speed_lag(n, float(ev[-1]))
    v_s = lag @ vc
    v_s += decay * np.asarray(v, dtype=float)
    # All nodes of all steps at once, node axis first: (n_nodes, N, B).
    # (When the exact loop ran, some step is saturated or NaN: no need to check again.)
    tn = t.reshape(-1, 1, 1)
    err_t = epsi.reshape(-1, 1, 1) * e0 if unsaturated else heading_error(NUMPY, e0, tn, tau, r)
    psi_t = (psi_s + e0) - err_t
    v_t = ev.reshape(-1, 1, 1) * (v_s - vc)
    v_t += vc
    k = psi_t.shape[0]
    dx = (wdt @ (v_t * np.cos(psi_t)).reshape(k, -1)).reshape(n, b)
    dy = (wdt @ (v_t * np.sin(psi_t)).reshape(k, -1)).reshape(n, b)
    dx[0] += x  # x_{j+1} = x_j + dx_j, summed in order
    dy[0] += y
    return np.cumsum(dx, axis=0), np.cumsum(dy, axis=0), psi_t[-1], v_t[-1]


def rollout(
    xp: Any,
    x: Any,
    y: Any,
    psi: Any,
    v: Any,
    psi_c: Any,
    v_c: Any,
    *,
    dt: float,
    n_steps: int,
    params: VehicleParams,
    substeps: int = 1,
) -> tuple[Any, Any, Any, Any]:
    """Predict the Eq. (1) vehicle ``n_steps`` steps ahead under constant commands.

    With the numpy backend every argument broadcasts; the output gains a trailing axis of
    length ``n_steps`` (the states at ``t = dt, 2 dt, ..., n_steps dt``). With the CasADi backend
    pass scalar symbols; the outputs are ``(n_steps, 1)`` column expressions.

    Parameters
    ----------
    x, y : array_like
        Current position, m.
    psi, v : array_like
        Current heading (rad) and speed (m/s).
    psi_c, v_c : array_like
        Commanded heading (rad) and speed (m/s); ``v_c`` is clipped to ``[0, max_speed]``.
    dt : float
        Step, s (> 0).
    n_steps : int
        Number of steps to predict (>= 1).
    params : VehicleParams
        Vehicle parameters.
    substeps : int
        Simpson panels per step for the position quadrature.

    Returns
    -------
    px, py, psi_n, v_n
        Positions (m), headings (rad, unwrapped continuation of ``psi``) and speeds (m/s) at
        the step ends.
    """
    if not dt > 0:
        raise ValueError(f"rollout: dt must be > 0, got {dt!r}")
    tn, W = _simpson_weights(n_steps, substeps)
    v_c = xp.fmin(xp.fmax(v_c, 0.0), params.max_speed)
    e0 = wrap_angle(xp, psi_c - psi)
    if xp is NUMPY:
        return _rollout_numpy(x, y, psi, v, v_c, e0, dt, n_steps, substeps, params)
    import casadi as ca

    t = ca.DM(tn * dt)
    psi_t = psi + e0 - heading_error(xp, e0, t, params.tau_psi, params.max_yaw_rate)
    v_t = v_c + (v - v_c) * ca.exp(-t / params.tau_v)
    Wd = ca.DM(W) * dt
    px = x + ca.mtimes(Wd, v_t * ca.cos(psi_t))
    py = y + ca.mtimes(Wd, v_t * ca.sin(psi_t))
    ends = [int(i) for i in 2 * substeps * np.arange(1, n_steps + 1)]
    return px, py, psi_t[ends], v_t[ends]


def step(
    state: VehicleState, psi_c: float, v_c: float, dt: float, params: VehicleParams, substeps: int
) -> VehicleState:
    """Advance the true vehicle one step ``dt`` under constant commands (Eq. 1)."""
    px, py, ps, vv = rollout(
        NUMPY,
        state.x,
        state.y,
        state.psi,
        state.v,
        psi_c,
        v_c,
        dt=dt,
        n_steps=1,
        params=params,
        substeps=substeps,
    )
    return VehicleState(
        x=float(px[0]), y=float(py[0]), psi=float(wrap_angle(NUMPY, ps[0])), v=float(vv[0])
    )


def initial_rates(state: VehicleState, psi_c: float, v_c: float, params: VehicleParams) -> tuple:
    """Yaw rate (rad/s) and acceleration (m/s^2) right after the commands are applied.

    Both lags decay monotonically within a step, so these are the step's largest magnitudes.
    """
    e0 = float(wrap_angle(NUMPY, psi_c - state.psi))
    r = float(np.clip(e0 / params.tau_psi, -params.max_yaw_rate, params.max_yaw_rate))
    a = (float(np.clip(v_c, 0.0, params.max_speed)) - state.v) / params.tau_v
    return r, a


def fov_heading_window(
    auv_xy: np.ndarray, target_xy: np.ndarray, fov: float
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (3) read as a heading window: headings that keep the target inside the sonar's FOV.

    The paper's Eq. (3) bounds the yaw rate so that the tracked target stays within the
    sonar's horizontal field of view ``alpha``. We state it on the heading itself: the heading
    at the next step must lie within ``alpha / 2`` of the bearing to the target's (predicted)
    position, i.e. ``psi in [beta - alpha/2, beta + alpha/2]``. Dividing the distance from the
    current heading to that window by the step gives the paper's yaw-rate bounds.

    Parameters
    ----------
    auv_xy : ndarray, shape (..., 2)
        AUV position, m.
    target_xy : ndarray, shape (..., 2)
        Target position (predicted for the next step), m.
    fov : float
        Field of view ``alpha``, rad.

    Returns
    -------
    lo, hi : ndarray
        Window bounds, rad (``hi - lo = fov``; not wrapped).
    """
    d = np.asarray(target_xy, dtype=float) - np.asarray(auv_xy, dtype=float)
    beta = np.arctan2(d[..., 1], d[..., 0])
    return beta - fov / 2.0, beta + fov / 2.0


def clamp_to_fov(psi_c: float, lo: float, hi: float) -> float:
    """Project a commanded heading into the FOV window ``[lo, hi]`` (angles compared wrapped)."""
    centre = 0.5 * (lo + hi)
    half = 0.5 * (hi - lo)
    off = float(wrap_angle(NUMPY, psi_c - centre))
    return float(wrap_angle(NUMPY, centre + np.clip(off, -half, half)))

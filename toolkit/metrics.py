"""Episode metrics, with the JSON names of the command-line contract.

Definitions (``docs/metrics.md`` has the full table):

* ``captured``: the AUV came within ``capture_radius`` of the true target before ``t_max``;
  ``tracking_time_s`` is the first such sub-sample time (``null`` if never).
* ``diverged``: the Eq. (2) plant's integration left every physical bound
  (:class:`toolkit.plant.PlantDiverged`); the episode ends there, as its own outcome (neither a
  capture nor a collision; ``success`` is false), and every metric is computed on the finite
  sub-samples before it.
* ``collision``: at some sub-sample the AUV's distance to an obstacle's true centre was below
  that obstacle's safety radius. ``success = captured and not collision``.
* ``min_clearance_m``: minimum over sub-samples and obstacles of centre distance minus radius
  (``null`` without obstacles).
* ``deadlock``: before capture, the AUV's best distance to the target did not improve by
  ``deadlock_min_progress_m`` over some window of ``deadlock_window_s`` seconds.
* ``max_accel_mps2``, ``max_yaw_rate_radps``: largest ``|dV/dt|``, ``|dpsi/dt|`` of the
  vehicle (reached right after each command, since both lags decay within a step).
* ``path_length_m``: length of the sub-sampled true path.
* ``lateral_offset_m``: the signed largest distance of the path from the line through the
  start along the initial heading, positive to starboard (right of the initial heading); the
  side on which the AUV went round (Section 4.1, scenario 2: "to the right").
* ``local_minimum_s``: the first time, before capture and before any collision, at which a
  potential-field planner's net force had no component along its attraction left
  (``Command.info["f_share"]`` reaches 0, :func:`toolkit.planners.tapf.force_share`; located
  between the two planner steps that bracket the sign change by linear interpolation, since
  capture and collision are located at sub-samples too): Section 4.1's local minimum, where
  "the net force ... is zero" (``null`` if never, or for a planner that reports no
  ``f_share``). At constant speed the AUV cannot stop there; it turns back.
* ``step_time_ms_median`` / ``_max``: planner compute time per step (wall clock; excluded from
  determinism checks).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from toolkit.scenarios.spec import ScenarioSpec

#: Fields that vary from run to run on the same inputs (wall-clock timings).
TIMING_FIELDS = ("step_time_ms_median", "step_time_ms_max", "step_time_ms_p95")


@dataclass(frozen=True, kw_only=True)
class EpisodeMetrics:
    """The metrics of one episode; the module docstring defines each field."""

    scenario: str
    planner: str
    solver: str | None
    seed: int
    success: bool
    captured: bool
    collision: bool
    deadlock: bool
    tracking_time_s: float | None
    min_clearance_m: float | None
    max_accel_mps2: float
    max_yaw_rate_radps: float
    path_length_m: float
    lateral_offset_m: float
    local_minimum_s: float | None
    steps: int
    final_time_s: float
    solver_failures: int
    solver_max_consecutive_failures: int
    step_time_ms_median: float
    step_time_ms_p95: float
    step_time_ms_max: float
    diverged: bool = False

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def with_solver(self, solver: str | None) -> EpisodeMetrics:
        d = self.to_dict()
        d["solver"] = solver
        return EpisodeMetrics(**d)


def detect_deadlock(
    t: np.ndarray, dist: np.ndarray, *, window_s: float, min_progress_m: float
) -> bool:
    """True if the running-best distance ``dist`` failed to improve by ``min_progress_m``
    within some window of ``window_s`` seconds (``t``, ``dist``: sub-sampled, shape (n,))."""
    if t.size == 0 or t[-1] - t[0] < window_s:
        return False
    best = np.minimum.accumulate(dist)
    idx = np.searchsorted(t, t - window_s, side="left")
    valid = t - t[0] >= window_s
    return bool(np.any(valid & (best[idx] - best < min_progress_m)))


def _local_minimum(
    share: np.ndarray | None,
    step_t: np.ndarray | None,
    sub_t: np.ndarray,
    sub_clearance: np.ndarray,
    captured_at: float | None,
) -> float | None:
    """The first zero of ``share`` before capture and the first collision (or ``None``).

    ``share`` is sampled at the planner steps ``step_t``, while capture and collision are
    located at the simulation's sub-samples. The zero is located the same way: between the
    last step with ``share > 0`` and the first with ``share <= 0``, by linear interpolation
    (event location, as an ODE solver locates an event between two steps); a first sample
    already ``<= 0`` is its own time. Taking the first sample past the zero instead would
    report it up to one step late and could put it after a collision that happened later than
    the balance itself.
    """
    if share is None or step_t is None:
        return None
    share = np.asarray(share, dtype=float)
    step_t = np.asarray(step_t, dtype=float)
    end = math.inf if captured_at is None else captured_at
    if sub_clearance.size:
        hit = np.nonzero(np.min(sub_clearance, axis=1) < 0)[0]
        if hit.size:
            end = min(end, float(sub_t[hit[0]]))
    idx = np.nonzero(share <= 0.0)[0]  # NaN compares False
    if not idx.size:
        return None
    k = int(idx[0])
    t_zero = float(step_t[k])
    if k > 0 and share[k - 1] > 0.0:  # bracketed by a positive sample: interpolate
        s0, s1 = float(share[k - 1]), float(share[k])
        t_zero = float(step_t[k - 1]) + (t_zero - float(step_t[k - 1])) * s0 / (s0 - s1)
    return t_zero if t_zero < end else None


def compute_metrics(
    *,
    scenario: ScenarioSpec,
    planner: str,
    seed: int,
    sub_t: np.ndarray,
    sub_xy: np.ndarray,
    sub_dist_target: np.ndarray,
    sub_clearance: np.ndarray,
    captured_at: float | None,
    collided: bool,
    yaw_rates: np.ndarray,
    accels: np.ndarray,
    step_ms: np.ndarray,
    steps: int,
    diverged: str | None = None,
    solver_failures: int = 0,
    max_consecutive_solver_failures: int = 0,
    solver: str | None = None,
    force_share: np.ndarray | None = None,
    step_t: np.ndarray | None = None,
) -> EpisodeMetrics:
    """Metrics of one episode from its sub-sampled series (shapes: ``(n,)``, ``(n, 2)``,
    ``(n,)``, ``(n, M)``) and per-step rates (``(steps,)``); ``force_share`` and ``step_t``:
    the planner's ``f_share`` and the time of each step (``(steps,)``; NaN where not
    reported); ``diverged``: why the plant diverged (None if it did not)."""
    captured = captured_at is not None and diverged is None
    seg = np.diff(sub_xy, axis=0)
    path = float(np.hypot(seg[:, 0], seg[:, 1]).sum()) if len(seg) else 0.0
    clear = float(sub_clearance.min()) if sub_clearance.size else None
    psi0 = float(np.deg2rad(scenario.auv.heading_deg))
    rel = sub_xy - sub_xy[0]
    # Cross product with the initial heading: > 0 to port (left), so starboard is its negative.
    side = rel[:, 1] * np.cos(psi0) - rel[:, 0] * np.sin(psi0)
    lateral = float(-side[np.argmax(np.abs(side))]) if side.size else 0.0
    dl = detect_deadlock(
        sub_t,
        sub_dist_target,
        window_s=scenario.deadlock_window_s,
        min_progress_m=scenario.deadlock_min_progress_m,
    )
    step_ms = np.asarray(step_ms, dtype=float)
    local_min = _local_minimum(force_share, step_t, sub_t, sub_clearance, captured_at)
    return EpisodeMetrics(
        scenario=scenario.id,
        planner=planner,
        solver=solver,
        seed=seed,
        success=bool(captured and not collided and diverged is None),
        captured=captured,
        collision=bool(collided),
        deadlock=dl,
        tracking_time_s=captured_at,
        min_clearance_m=clear,
        max_accel_mps2=float(np.max(accels)) if accels.size else 0.0,
        max_yaw_rate_radps=float(np.max(yaw_rates)) if yaw_rates.size else 0.0,
        path_length_m=path,
        lateral_offset_m=lateral,
        local_minimum_s=local_min,
        steps=int(steps),
        final_time_s=float(sub_t[-1]),
        solver_failures=int(solver_failures),
        solver_max_consecutive_failures=int(max_consecutive_solver_failures),
        step_time_ms_median=float(np.median(step_ms)) if step_ms.size else 0.0,
        step_time_ms_p95=float(np.percentile(step_ms, 95)) if step_ms.size else 0.0,
        step_time_ms_max=float(np.max(step_ms)) if step_ms.size else 0.0,
        diverged=diverged is not None,
    )

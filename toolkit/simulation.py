"""The episode loop: scenario -> sensor -> trackers -> planner -> vehicle -> metrics.

One planner step every ``dt``. Within a step the true vehicle is integrated on
``SimConfig.substeps`` sub-intervals by the scenario's plant (:mod:`toolkit.plant`): the
paper's Eq. (1) with its closed-form lags and a Simpson panel (:func:`toolkit.vehicle.rollout`,
the default), or the Eq. (2) 3-DOF dynamics under a speed and heading controller; collisions, capture, clearance and path length are evaluated
on those sub-samples, so a fast crossing between two planner steps is not missed.

Randomness: one ``numpy.random.SeedSequence(seed)`` is split into independent streams for the
obstacle sensor, the target sensor, the planner and the obstacles' path noise, so the same seed
gives bit-identical trajectories, and a noiseless sensor draws nothing.

Path noise (``ScenarioSpec.obstacle_path_noise = q``, m^2/s) moves the obstacles themselves:
a random walk ``W_{k+1} = W_k + N(0, q dt I)`` (``W_0 = 0``, one per obstacle, at the planner
steps, linear between them) is added to each obstacle's scripted path, and the sensor, the
collision check and the recorded rows all see the walked path. This is one reading of the
paper's "noise ... introduced along the obstacle's path" (Section 4.3, scenario 5); the
sensor's ``noise_std`` is the other.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from toolkit.current_observer import CurrentObserver, water_velocity
from toolkit.identification import planner_params, planner_schedule
from toolkit.limits import MAX_SUBSTEPS
from toolkit.metrics import EpisodeMetrics, compute_metrics
from toolkit.motion import ConstantAcceleration, _vectors
from toolkit.ops import NUMPY, wrap_angle
from toolkit.planners.base import Command, Observation, Planner
from toolkit.plant import Eq2Plant, PlantDiverged, crab_command, make_plant, step_error
from toolkit.scenarios.spec import ScenarioSpec
from toolkit.sensor import measure
from toolkit.vehicle import VehicleState


class SimConfig(BaseModel):
    """Simulator settings (not part of a scenario)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    substeps: int = Field(
        default=10, ge=1, le=MAX_SUBSTEPS, description="true-vehicle sub-intervals per dt"
    )
    stop_on_collision: bool | None = Field(
        default=None, description="override the scenario's stop_on_collision"
    )


@dataclass(frozen=True)
class _EmptyTrack:
    """The view of zero tracked objects (a scenario without obstacles)."""

    @dataclass(frozen=True)
    class _Arrays:
        position: np.ndarray
        position_cov: np.ndarray
        velocity: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
        acceleration: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    def step(self, z: np.ndarray) -> None:
        del z

    def estimate(self) -> Any:
        return self._Arrays(np.zeros((0, 2)), np.zeros((0, 2, 2)))

    def predict(self, n: int) -> Any:
        return self._Arrays(np.zeros((0, n + 1, 2)), np.zeros((0, n + 1, 2, 2)))


@dataclass
class Episode:
    """Everything an episode produced: per-step rows, per-step planner infos and metrics."""

    scenario: ScenarioSpec
    planner: str
    seed: int
    rows: dict[str, list[float]]
    infos: list[dict[str, Any]]
    metrics: EpisodeMetrics
    #: Why the Eq. (2) plant diverged (``metrics.diverged``), or None.
    diverged: str | None = None


class _Motions:
    """Moving points read together at each step. When every one is a
    :class:`~toolkit.motion.ConstantAcceleration` (the families' obstacles and targets) their
    positions come from one numpy pass over stacked vectors: per element the arithmetic of
    ``position_at`` (``p0 + v0 t + (a / 2) t^2``), so the same numbers, without a call a point."""

    __slots__ = ("_vec", "points")

    def __init__(self, points: list[Any]) -> None:
        self.points = points
        self._vec: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        if points and all(type(p) is ConstantAcceleration for p in points):
            vs = [_vectors(p.position, p.velocity, p.acceleration) for p in points]
            p0, v0, half = (np.stack([v[i] for v in vs])[:, None, :] for i in (0, 1, 3))
            self._vec = (p0, v0, half)

    def __len__(self) -> int:
        return len(self.points)

    def positions(self, t: np.ndarray) -> np.ndarray:
        """Positions at times ``t``: shape ``(len(points), len(t), 2)``."""
        if self._vec is None:
            return np.array([p.position_at(t) for p in self.points])  # np.stack checks more
        p0, v0, half = self._vec
        tt = np.asarray(t, dtype=float)[None, :, None]
        return p0 + v0 * tt + half * tt**2


def _true_positions(
    points: list[Any] | _Motions,
    t: np.ndarray,
    drift: Any = None,
    walk: np.ndarray | None = None,
    dt: float = 1.0,
) -> np.ndarray:
    """True positions of moving points at times ``t``: shape (len(points), len(t), 2).

    ``drift``, if given, is a :class:`toolkit.plant.CurrentSpec` whose uniform part carries the
    points along (``current.drifts_obstacles``). ``walk`` (shape ``(n_steps + 1, len(points),
    2)``, m) is a path-noise offset at the planner steps ``k dt``, interpolated linearly
    between them.
    """
    if not len(points):
        return np.zeros((0, t.size, 2))
    pos = (points if isinstance(points, _Motions) else _Motions(list(points))).positions(t)
    if drift is not None:
        pos = pos + drift.uniform_displacement(t)[None]
    if walk is None:
        return pos
    s = np.clip(np.asarray(t, dtype=float) / dt, 0.0, walk.shape[0] - 1)
    i = np.minimum(np.floor(s + 1e-9).astype(int), walk.shape[0] - 1)
    j = np.minimum(i + 1, walk.shape[0] - 1)
    frac = (s - i)[:, None, None]
    w = walk[i] + (walk[j] - walk[i]) * frac  # (len(t), M, 2)
    return pos + w.transpose(1, 0, 2)


def over_ground(auv: VehicleState, body: tuple | None, current: np.ndarray | None) -> VehicleState:
    """The AUV state a planner is shown (:class:`toolkit.planners.base.Observation`).

    Without a known current: the plant's state as it is (heading and surge speed through the
    water). With a known current ``c`` (``current.estimate = "true-mean"``): the course and
    speed over ground the AUV computes from its water-relative velocity and ``c``
    (``R(psi) [u, v] + c``; ``v = 0`` for the Eq. 1 plant), the frame in which the simulator
    then reads the planner's command (:func:`toolkit.plant.crab_command`).
    """
    if current is None:
        return auv
    if body is not None:
        _, _, psi, u, v, _ = body
        c, s = math.cos(psi), math.sin(psi)
        gx, gy = u * c - v * s + float(current[0]), u * s + v * c + float(current[1])
    else:
        gx = auv.v * math.cos(auv.psi) + float(current[0])
        gy = auv.v * math.sin(auv.psi) + float(current[1])
    speed = math.hypot(gx, gy)
    course = math.atan2(gy, gx) if speed > 0.0 else auv.psi
    return VehicleState(x=auv.x, y=auv.y, psi=course, v=speed)


def current_observer(scenario: ScenarioSpec, seed: int) -> CurrentObserver | None:
    """The AUV's current observer (``current.estimate = "observer"``), or None.

    Its navigation noise is drawn from its own stream, the fifth child of the episode's
    ``SeedSequence(seed)`` (children depend only on their index, so the other four streams are
    untouched).
    """
    cur = scenario.current
    if cur.estimate != "observer":
        return None
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(4,)))
    return CurrentObserver(cur.observer_noise(), scenario.dt, rng)


def observe_current(observer: CurrentObserver, auv: VehicleState, body: tuple | None) -> np.ndarray:
    """One step of the observer on the plant's state now: its position over ground and its
    velocity through the water (``R(psi) [u, v]`` of the Eq. 2 state; ``v [cos psi, sin psi]``
    for the Eq. 1 plant). Returns the estimate the planner is given."""
    if body is not None:
        position, water = np.array(body[:2]), water_velocity(body[2], body[3], body[4])
    else:
        position, water = np.array([auv.x, auv.y]), water_velocity(auv.psi, auv.v)
    return observer.step(position, water)


def run_episode(
    scenario: ScenarioSpec,
    planner: Planner,
    *,
    tracker_config: Any = None,
    seed: int = 0,
    sim: SimConfig | None = None,
) -> Episode:
    """Simulate one episode.

    Parameters
    ----------
    scenario : ScenarioSpec
        The validated scenario.
    planner : Planner
        Any object with ``reset(rng=...)`` and ``plan(obs) -> Command``; if it has a
        ``solver`` attribute (a name), the metrics record it.
    tracker_config : toolkit.tracking.TrackerConfig, optional
        How target and obstacles are tracked (the planner sees only tracked estimates);
        default ``TrackerConfig()``.
    seed : int
        Episode seed (>= 0).
    sim : SimConfig, optional
        Simulator settings.
    """
    from toolkit.tracking import TrackerConfig
    from toolkit.tracking.bank import TrackerGroup

    if not isinstance(scenario, ScenarioSpec):
        raise TypeError(
            "run_episode: scenario must be a ScenarioSpec (toolkit.scenarios.make(...)), "
            f"got {type(scenario).__name__}"
        )
    if not (callable(getattr(planner, "plan", None)) and callable(getattr(planner, "reset", None))):
        raise TypeError(
            "run_episode: planner must have reset(rng=...) and plan(obs) "
            f"(toolkit.planners), got {type(planner).__name__}"
        )
    if sim is not None and not isinstance(sim, SimConfig):
        raise TypeError(
            f"run_episode: sim must be a SimConfig (SimConfig(**{{...}})), got {type(sim).__name__}"
        )
    if tracker_config is not None and not isinstance(tracker_config, TrackerConfig):
        raise TypeError(
            "run_episode: tracker_config must be a TrackerConfig, "
            f"got {type(tracker_config).__name__}"
        )
    if not (isinstance(seed, int | np.integer) and seed >= 0):
        raise ValueError(f"run_episode: seed must be a non-negative integer, got {seed!r}")
    if not isinstance(scenario, ScenarioSpec):
        raise TypeError(f"run_episode: scenario must be a ScenarioSpec, got {scenario!r}")
    why = scenario.episode_error()
    if why:
        raise ValueError(f"run_episode: scenario {scenario.id!r}: {why}")
    if not (callable(getattr(planner, "plan", None)) and callable(getattr(planner, "reset", None))):
        raise TypeError(
            f"run_episode: planner must have reset(rng=...) and plan(obs), got {planner!r}"
        )
    sim = sim or SimConfig()
    if not isinstance(sim, SimConfig):
        raise TypeError(f"run_episode: sim must be a SimConfig, got {type(sim).__name__}")
    # A step too coarse for the hull is refused before the run (toolkit.plant.stable_step).
    too_coarse = step_error(scenario.vehicle, scenario.auv.params, scenario.dt, sim.substeps)
    if too_coarse:
        raise ValueError(f"scenario {scenario.id!r}: {too_coarse}")
    tracker_config = tracker_config or TrackerConfig()
    stop_on_collision = (
        scenario.stop_on_collision if sim.stop_on_collision is None else sim.stop_on_collision
    )
    dt, n_steps, K = scenario.dt, scenario.n_steps, sim.substeps
    true_params = scenario.auv.params
    # What the planners predict with: the scenario's Eq. (1) parameters, or (Eq. 2 plant) the
    # Eq. (1) fit to the plant's step responses.
    params = planner_params(scenario.vehicle, true_params)
    # planner_model = "scheduled": the fit at the node nearest the speed through the water.
    schedule = planner_schedule(scenario.vehicle, true_params)
    current = scenario.current if scenario.current.active else None
    plant = make_plant(scenario.vehicle, true_params, current)
    current_est = current.estimate_vector() if current is not None else None
    if current_est is not None and not current_est.any():
        current_est = None
    # The plant the planners may predict with (an Eq. 2 planner needs its hull and limits).
    plant_spec = scenario.vehicle if scenario.vehicle.plant == "eq2" else None
    observer = current_observer(scenario, int(seed))
    drift = current if current is not None and current.drifts_obstacles else None
    obstacles = _Motions([o.motion for o in scenario.obstacles])
    target_motion = _Motions([scenario.target])
    radii = np.array([o.radius for o in scenario.obstacles], dtype=float)
    M = len(obstacles)

    # Spawned children depend only on their index, so the fourth stream leaves the other
    # three (and every run without path noise) exactly as they were.
    ss_obs, ss_tgt, ss_plan, ss_walk = np.random.SeedSequence(int(seed)).spawn(4)
    rng_obs, rng_tgt = np.random.default_rng(ss_obs), np.random.default_rng(ss_tgt)
    planner.reset(rng=np.random.default_rng(ss_plan))
    walk: np.ndarray | None = None
    if M and scenario.obstacle_path_noise > 0.0:
        steps_ = np.random.default_rng(ss_walk).normal(
            0.0, np.sqrt(scenario.obstacle_path_noise * dt), size=(n_steps, M, 2)
        )
        walk = np.concatenate([np.zeros((1, M, 2)), np.cumsum(steps_, axis=0)])

    noise = scenario.sensor
    # One group: the "imm-igauss" bank tracks the target and the obstacles in one batched
    # bank (bit-identical to a bank each, toolkit.tracking.TrackerGroup).
    tracks = TrackerGroup(
        tracker_config,
        sizes=(1, M) if M else (1,),
        dt=dt,
        noise_stds=(noise.target_std, noise.noise_std) if M else (noise.target_std,),
    )
    target_track = tracks.views[0]
    obs_track: Any = tracks.views[1] if M else _EmptyTrack()

    auv = scenario.auv.initial_state
    plant.reset(auv)
    rows: dict[str, list[float]] = {}
    infos: list[dict[str, Any]] = []

    def add(name: str, value: float) -> None:
        rows.setdefault(name, []).append(float(value))

    # Sub-sampled time series for the metrics (times, AUV xy, distances).
    sub_t = [0.0]
    sub_xy = [auv.position]
    tgt0 = _true_positions(target_motion, np.array([0.0]), drift)[:, 0]
    obs0 = _true_positions(obstacles, np.array([0.0]), drift, walk, dt)[:, 0]
    sub_dist_tgt = [float(np.hypot(*(auv.position - tgt0[0])))]
    sub_clear = [np.hypot(*(auv.position - obs0).T) - radii if M else np.zeros(0)]
    yaw_rates: list[float] = []
    accels: list[float] = []
    step_ms: list[float] = []
    solver_failures = 0
    max_consecutive_failures = 0

    t = 0.0
    tgt_now, obs_now = tgt0, obs0
    z_tgt = measure(tgt0, noise.target_std, rng_tgt)
    z_obs = measure(obs0, noise.noise_std, rng_obs)
    tracks.step((z_tgt, z_obs) if M else (z_tgt,))
    captured_at: float | None = None
    collided = False
    diverged: str | None = None
    steps = 0
    for k in range(n_steps):
        body = plant.body_state if isinstance(plant, Eq2Plant) else None
        if observer is not None:
            current_est = observe_current(observer, auv, body)
        obs = Observation(
            t=t,
            dt=dt,
            auv=over_ground(auv, body, current_est),
            vehicle=params if schedule is None or body is None else schedule.at(body[3]),
            target=target_track,
            obstacles=obs_track,
            obstacle_radii=radii,
            current=current_est,
            body=body,
            plant=plant_spec,
        )
        t0 = time.perf_counter()
        cmd: Command = planner.plan(obs)
        step_ms.append((time.perf_counter() - t0) * 1e3)
        psi_c, v_c = float(cmd.psi_c), float(cmd.v_c)
        actuators = getattr(cmd, "actuators", None)
        if actuators is not None and not all(np.isfinite(a) for a in actuators):
            actuators = None
        if not (np.isfinite(psi_c) and np.isfinite(v_c)):
            # A planner that returns NaN must not crash the episode: hold heading and speed.
            psi_c, v_c = auv.psi, auv.v
        elif current_est is not None:
            # The planner commands in the frame it is shown (`obs.auv`: over ground when the
            # current is known); the AUV steers through the water to make it good (crab angle).
            psi_c, v_c = crab_command(psi_c, v_c, current_est, true_params.max_speed)
        info = dict(cmd.info)
        # Optimising planners report `solver_failures` (cumulative) and
        # `solver_consecutive_failures`; the metrics keep the total and the longest run.
        if "solver_failures" in info:
            solver_failures = max(solver_failures, int(info["solver_failures"]))
        if "solver_consecutive_failures" in info:
            max_consecutive_failures = max(
                max_consecutive_failures, int(info["solver_consecutive_failures"])
            )
        infos.append(info)

        est_t = target_track.estimate()
        est_o = obs_track.estimate()
        add("t", t)
        add("auv_x", auv.x)
        add("auv_y", auv.y)
        add("auv_heading_deg", np.rad2deg(auv.psi))
        add("auv_speed", auv.v)
        add("cmd_heading_deg", np.rad2deg(float(wrap_angle(NUMPY, psi_c))))
        add("cmd_speed", v_c)
        tp = tgt_now[0]  # the true positions at t, computed once (the measurement's)
        add("target_x", tp[0])
        add("target_y", tp[1])
        add("target_meas_x", z_tgt[0, 0])
        add("target_meas_y", z_tgt[0, 1])
        add("target_est_x", est_t.position[0, 0])
        add("target_est_y", est_t.position[0, 1])
        op = obs_now
        for i in range(M):
            add(f"obs{i}_x", op[i, 0])
            add(f"obs{i}_y", op[i, 1])
            add(f"obs{i}_meas_x", z_obs[i, 0])
            add(f"obs{i}_meas_y", z_obs[i, 1])
            add(f"obs{i}_est_x", est_o.position[i, 0])
            add(f"obs{i}_est_y", est_o.position[i, 1])

        # True vehicle over the step, sampled at K sub-times.
        try:
            if actuators is not None and isinstance(plant, Eq2Plant):
                ps_step = plant.advance(psi_c, v_c, t, dt, K, actuators=actuators)
            else:
                ps_step = plant.advance(psi_c, v_c, t, dt, K)
        except PlantDiverged as exc:
            # Its own outcome: not a collision, and no non-finite number reaches a metric.
            diverged = str(exc)
            steps = k + 1
            break
        for name, value in ps_step.extra.items():
            add(name, value)
        yaw_rates.append(ps_step.max_yaw_rate)
        accels.append(ps_step.max_accel)
        ts = t + dt * np.arange(1, K + 1) / K
        xy = ps_step.xy
        d_tgt = np.hypot(*(xy - _true_positions(target_motion, ts, drift)[0]).T)
        if M:
            rel = xy[None, :, :] - _true_positions(obstacles, ts, drift, walk, dt)
            clear = np.hypot(rel[..., 0], rel[..., 1]) - radii[:, None]
        else:
            clear = np.zeros((0, K))
        steps = k + 1
        sub_t.extend(ts.tolist())
        sub_xy.extend(xy)
        sub_dist_tgt.extend(d_tgt.tolist())
        sub_clear.extend(clear.T)
        if M and np.any(clear < 0):
            collided = True
        hit = np.nonzero(d_tgt <= scenario.capture_radius)[0]
        if hit.size:
            captured_at = float(ts[hit[0]])
        auv = ps_step.state
        t = (k + 1) * dt
        if captured_at is not None or (collided and stop_on_collision):
            break
        tgt_now = _true_positions(target_motion, np.array([t]), drift)[:, 0]
        obs_now = _true_positions(obstacles, np.array([t]), drift, walk, dt)[:, 0]
        z_tgt = measure(tgt_now, noise.target_std, rng_tgt)
        z_obs = measure(obs_now, noise.noise_std, rng_obs)
        tracks.step((z_tgt, z_obs) if M else (z_tgt,))

    if observer is not None:  # the estimate the planner was given at each step
        est = np.asarray(observer.history[: len(rows.get("t", []))]).reshape(-1, 2)
        rows["current_est_x"], rows["current_est_y"] = est[:, 0].tolist(), est[:, 1].tolist()
    metrics = compute_metrics(
        scenario=scenario,
        planner=planner.name,
        seed=int(seed),
        sub_t=np.asarray(sub_t),
        sub_xy=np.asarray(sub_xy),
        sub_dist_target=np.asarray(sub_dist_tgt),
        sub_clearance=np.asarray(sub_clear).reshape(len(sub_t), M),
        captured_at=captured_at,
        collided=collided,
        yaw_rates=np.asarray(yaw_rates),
        accels=np.asarray(accels),
        step_ms=np.asarray(step_ms),
        steps=steps,
        diverged=diverged,
        solver_failures=solver_failures,
        max_consecutive_solver_failures=max_consecutive_failures,
        # Optional on the Planner protocol: an optimising planner names its solver.
        solver=getattr(planner, "solver", None),
        force_share=np.array([float(i.get("f_share", np.nan)) for i in infos]),
        step_t=np.asarray(rows.get("t", []), dtype=float),
    )
    return Episode(
        scenario=scenario,
        planner=planner.name,
        seed=int(seed),
        rows=rows,
        infos=infos,
        metrics=metrics,
        diverged=diverged,
    )

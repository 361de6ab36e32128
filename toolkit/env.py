"""An episode as a Gymnasium environment: a policy drives the AUV one planner step at a time.

``AvoidanceEnv`` (registered as ``auvoa/Avoidance-v0``; ``pip install 'auvoa[gym]'``) runs
the toolkit's own episode loop, :func:`toolkit.simulation.run_episode`, with the policy in
the planner's seat: every ``dt`` the policy sees what a planner sees and returns the command.
Sensor, trackers, plant, path noise, capture and collision are those of ``run_episode``, not a
copy, so a planner wrapped as a policy (:class:`PlannerPolicy`) gives the same episode as
``run_episode`` with the same seed.

Observation (a ``Dict`` of float64 boxes; SI units, radians):

* ``own``: the AUV's own state ``(x, y, psi, v)`` (known exactly, as the planners know it);
* ``target``: the tracked target's estimate ``(x, y, vx, vy, ax, ay)``;
* ``obstacles``: one row per obstacle, the tracker's estimate and the obstacle's safety
  radius ``(x, y, vx, vy, ax, ay, radius)``, shape ``(M, 7)``;
* ``time``: ``(t,)``.

Action: the commanded heading (rad, from +x, counter-clockwise, in ``[-pi, pi]``) and speed
(m/s, ``[0, max_speed]``), as a planner's :class:`~toolkit.planners.base.Command`. A
non-finite action is held at the current heading and speed, as ``run_episode`` does.

Reward (:class:`Reward`, weights adjustable), from the quantities the metrics are built on:

* ``progress`` x (decrease of the distance to the *tracked* target over the step) / (the
  initial distance): the whole approach sums to about ``progress``;
* ``- time`` / ``n_steps`` per step: taking the whole episode costs ``time``;
* at the end, from the episode's :class:`~toolkit.metrics.EpisodeMetrics`: ``+ success`` if
  the target was captured without a collision, ``- collision`` if the AUV entered an
  obstacle's safety radius.

The episode *terminates* on capture, or on a collision when the scenario stops on one; it is
*truncated* when the scenario's ``duration`` runs out. The observation returned with the end
is the last one the policy acted on (the loop measures nothing after the end). ``info`` is
``{"seed": ...}`` after ``reset`` and holds the whole :class:`~toolkit.simulation.Episode`
(``info["episode"]``, with its metrics) at the end. The planner's own view of the current
step (a :class:`~toolkit.planners.base.Observation` with the trackers) is
:attr:`AvoidanceEnv.planner_observation`.

Randomness comes only from ``reset(seed=...)``: the seed is the episode seed of
``run_episode`` (``reset()`` without one draws it from the environment's generator). The
planner stream ``run_episode`` splits off that seed is :attr:`AvoidanceEnv.planner_rng`.

How it runs: ``run_episode`` runs in a helper thread and hands each observation over a queue;
the two sides strictly alternate (one of them always waits), so nothing runs concurrently and
the result is deterministic. ``close()`` or a new ``reset()`` ends an unfinished episode.
"""

from __future__ import annotations

import contextlib
import queue
import threading
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from toolkit.ops import NUMPY, wrap_angle
from toolkit.planners.base import Command, Observation, Planner
from toolkit.scenarios.spec import ScenarioSpec

ENV_ID = "auvoa/Avoidance-v0"
#: Largest episode seed ``reset()`` draws when it is given none.
_MAX_SEED = 2**63 - 1


@dataclass(frozen=True)
class Reward:
    """Weights of the reward's four parts (see the module docstring); each >= 0."""

    progress: float = 1.0
    time: float = 0.1
    success: float = 1.0
    collision: float = 1.0

    def __post_init__(self) -> None:
        for k in ("progress", "time", "success", "collision"):
            v = getattr(self, k)
            if not (isinstance(v, int | float) and np.isfinite(v) and v >= 0):
                raise ValueError(f"Reward: {k} must be a finite number >= 0, got {v!r}")


class _Aborted(Exception):
    """Raised inside the episode thread to end an unfinished episode."""


_ABORT = object()


class _Seat:
    """The planner ``run_episode`` calls: hands each observation to the environment and
    returns the action the environment sends back."""

    name = "gym-policy"

    def __init__(self) -> None:
        self.to_env: queue.Queue[tuple[str, Any]] = queue.Queue(maxsize=1)
        self.from_env: queue.Queue[Any] = queue.Queue(maxsize=1)
        self.rng: np.random.Generator | None = None

    def reset(self, *, rng: np.random.Generator) -> None:
        self.rng = rng

    def plan(self, obs: Observation) -> Command:
        self.to_env.put(("obs", obs))
        action = self.from_env.get()
        if action is _ABORT:
            raise _Aborted
        return Command(psi_c=float(action[0]), v_c=float(action[1]))


def _rows(view: Any, m: int) -> np.ndarray:
    e = view.estimate()
    out = np.concatenate(
        [np.asarray(e.position), np.asarray(e.velocity), np.asarray(e.acceleration)], axis=1
    )
    return out.reshape(m, 6).astype(np.float64)


def _gym() -> Any:
    try:
        import gymnasium
    except ModuleNotFoundError as exc:  # pragma: no cover - depends on the install
        raise ModuleNotFoundError(
            "toolkit.env needs gymnasium: pip install 'auvoa[gym]'", name="gymnasium"
        ) from exc
    return gymnasium


def _env_base() -> type:
    return _gym().Env


class AvoidanceEnv(_env_base()):  # type: ignore[misc]
    """One avoidance episode of ``scenario`` as a Gymnasium ``Env``.

    Parameters
    ----------
    scenario : str or ScenarioSpec
        A registered scenario id (``toolkit.scenarios.make``) or a validated scenario.
    tracker_config : toolkit.tracking.TrackerConfig, optional
        How target and obstacles are tracked (default ``TrackerConfig()``, as ``run_episode``).
    sim : toolkit.simulation.SimConfig, optional
        Simulator settings (default ``SimConfig()``).
    reward : Reward, optional
        Reward weights (default ``Reward()``).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(
        self,
        scenario: str | ScenarioSpec = "paper-s1",
        *,
        tracker_config: Any = None,
        sim: Any = None,
        reward: Reward | None = None,
    ) -> None:
        gym = _gym()
        from toolkit.scenarios import make

        spec = make(scenario) if isinstance(scenario, str) else scenario
        if not isinstance(spec, ScenarioSpec):
            raise ValueError(
                f"AvoidanceEnv: scenario must be an id or a ScenarioSpec, got {spec!r}"
            )
        why = spec.episode_error()
        if why:
            raise ValueError(f"AvoidanceEnv: scenario {spec.id!r}: {why}")
        self.scenario = spec
        self.tracker_config = tracker_config
        self.sim = sim
        self.reward_weights = reward or Reward()
        m = len(spec.obstacles)
        self._radii = np.array([o.radius for o in spec.obstacles], dtype=np.float64)
        box = gym.spaces.Box
        inf = np.inf
        self.observation_space = gym.spaces.Dict(
            {
                "own": box(-inf, inf, shape=(4,), dtype=np.float64),
                "target": box(-inf, inf, shape=(6,), dtype=np.float64),
                "obstacles": box(-inf, inf, shape=(m, 7), dtype=np.float64),
                "time": box(0.0, inf, shape=(1,), dtype=np.float64),
            }
        )
        vmax = float(spec.auv.params.max_speed)
        self.action_space = box(
            low=np.array([-np.pi, 0.0]), high=np.array([np.pi, vmax]), dtype=np.float64
        )
        self._seat: _Seat | None = None
        self._thread: threading.Thread | None = None
        self._last: dict[str, np.ndarray] | None = None
        #: The planner's view of the current step (trackers included); None between episodes.
        self.planner_observation: Observation | None = None
        #: The planner stream ``run_episode`` split off this episode's seed.
        self.planner_rng: np.random.Generator | None = None
        self._d0 = 1.0
        self._d_prev = 0.0

    # ------------------------------------------------------------------ the episode thread
    def _stop(self) -> None:
        if self._thread is not None and self._thread.is_alive() and self._seat is not None:
            # The thread waits on an empty queue whenever the environment runs.
            with contextlib.suppress(queue.Full):
                self._seat.from_env.put_nowait(_ABORT)
            self._thread.join()
        self._thread = None
        self._seat = None
        self._last = None
        self.planner_observation = None

    def _start(self, seed: int) -> None:
        from toolkit.simulation import run_episode

        seat = _Seat()

        def run() -> None:
            try:
                ep = run_episode(
                    self.scenario,
                    seat,
                    tracker_config=self.tracker_config,
                    seed=seed,
                    sim=self.sim,
                )
            except _Aborted:
                return
            except BaseException as exc:  # handed to the caller of step/reset
                seat.to_env.put(("error", exc))
                return
            seat.to_env.put(("done", ep))

        self._seat = seat
        self._thread = threading.Thread(target=run, name="auvoa-env-episode", daemon=True)
        self._thread.start()

    def _receive(self) -> tuple[str, Any]:
        assert self._seat is not None
        kind, value = self._seat.to_env.get()
        if kind == "error":
            self._thread = None
            self._seat = None
            raise value
        return kind, value

    # ------------------------------------------------------------------ observations
    def _observe(self, obs: Observation) -> dict[str, np.ndarray]:
        m = len(self._radii)
        obstacles = np.concatenate([_rows(obs.obstacles, m), self._radii[:, None]], axis=1)
        a = obs.auv
        return {
            "own": np.array([a.x, a.y, a.psi, a.v], dtype=np.float64),
            "target": _rows(obs.target, 1)[0],
            "obstacles": obstacles.reshape(m, 7),
            "time": np.array([obs.t], dtype=np.float64),
        }

    @staticmethod
    def _target_distance(o: dict[str, np.ndarray]) -> float:
        return float(np.hypot(*(o["own"][:2] - o["target"][:2])))

    # ------------------------------------------------------------------ the Env interface
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start an episode with episode seed ``seed`` (drawn from the environment's generator
        when None); returns the first observation and ``{"seed": episode seed}``."""
        super().reset(seed=seed)
        self._stop()
        ep_seed = int(seed) if seed is not None else int(self.np_random.integers(_MAX_SEED))
        self._start(ep_seed)
        kind, value = self._receive()
        assert kind == "obs", kind  # a valid scenario has at least one step
        o = self._observe(value)
        self._d0 = max(self._target_distance(o), 1e-9)
        self._d_prev = self._target_distance(o)
        assert self._seat is not None
        self.planner_observation, self.planner_rng = value, self._seat.rng
        self._last = o
        return o, {"seed": ep_seed}

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Apply the command ``(psi_c, v_c)`` for one planner step ``dt``."""
        if self._seat is None or self._last is None:
            raise RuntimeError("AvoidanceEnv.step: call reset() first (the episode has ended)")
        a = np.asarray(action, dtype=np.float64).reshape(2)
        w = self.reward_weights
        self._seat.from_env.put(a)
        kind, value = self._receive()
        r = -w.time / self.scenario.n_steps
        if kind == "obs":
            o = self._observe(value)
            d = self._target_distance(o)
            r += w.progress * (self._d_prev - d) / self._d0
            self._d_prev = d
            self.planner_observation = value
            self._last = o
            return o, float(r), False, False, {}
        # The episode ended within this step.
        ep = value
        met = ep.metrics
        self._thread = None
        self._seat = None
        o = self._last
        self._last = None
        self.planner_observation = None
        r += w.success * float(met.success) - w.collision * float(met.collision)
        stop_on_collision = (
            self.scenario.stop_on_collision
            if self.sim is None or self.sim.stop_on_collision is None
            else self.sim.stop_on_collision
        )
        terminated = bool(met.captured or (met.collision and stop_on_collision))
        return o, float(r), terminated, not terminated, {"episode": ep}

    def close(self) -> None:
        self._stop()
        super().close()


class PlannerPolicy:
    """Any toolkit planner as a policy of an :class:`AvoidanceEnv`.

    ``policy.reset()`` after ``env.reset`` hands the planner the episode's planner stream
    (:attr:`AvoidanceEnv.planner_rng`, the generator ``run_episode`` would give it), and
    ``policy(obs)`` returns the planner's command for the step
    (:attr:`AvoidanceEnv.planner_observation`: the planner reads the trackers themselves, not
    the flattened ``obs``) as an action. The planner then drives the same episode as
    ``run_episode(scenario, planner, seed=seed)``; only the diagnostics a planner reports
    about itself (``Command.info``: solver failures, force share) do not pass through the
    action, so the metrics built on them stay at zero. The last command's ``info`` is kept in
    :attr:`last_info`.

    Parameters
    ----------
    planner : Planner
        Any object with ``reset(rng=...)`` and ``plan(obs) -> Command``.
    env : AvoidanceEnv or a wrapper of one
        The environment it acts in (``env.unwrapped`` is used).
    """

    def __init__(self, planner: Planner, env: Any) -> None:
        ok = callable(getattr(planner, "plan", None)) and callable(getattr(planner, "reset", None))
        if not ok:
            raise ValueError(f"PlannerPolicy: not a planner (reset/plan): {planner!r}")
        inner = getattr(env, "unwrapped", env)
        if not isinstance(inner, AvoidanceEnv):
            raise ValueError(f"PlannerPolicy: env must be an AvoidanceEnv, got {env!r}")
        self.planner = planner
        self.env = inner
        self.last_info: dict[str, Any] = {}

    def reset(self) -> None:
        """Reset the planner with this episode's planner stream (after ``env.reset``)."""
        if self.env.planner_rng is None:
            raise RuntimeError("PlannerPolicy.reset: reset the environment first")
        self.planner.reset(rng=self.env.planner_rng)

    def __call__(self, obs: Any) -> np.ndarray:
        del obs  # the planner reads the trackers themselves
        view = self.env.planner_observation
        if view is None:
            raise RuntimeError("PlannerPolicy: no episode running (reset the environment)")
        cmd = self.planner.plan(view)
        self.last_info = dict(cmd.info)
        psi = float(cmd.psi_c)
        if not -np.pi <= psi <= np.pi:  # into the action space; in range, the same bits
            psi = float(wrap_angle(NUMPY, psi))
        return np.array([psi, float(cmd.v_c)], dtype=np.float64)


def register_env() -> None:
    """Register :class:`AvoidanceEnv` with Gymnasium as ``auvoa/Avoidance-v0`` (idempotent;
    done when this module is imported, so ``gymnasium.make("toolkit.env:auvoa/Avoidance-v0",
    scenario=...)`` works in a fresh interpreter)."""
    gym = _gym()
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="toolkit.env:AvoidanceEnv")


register_env()

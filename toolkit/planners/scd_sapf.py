"""The SCD-SAPF planner (the paper's Fig. 9): collision detection, then annealed potential field.

Each step:

1. predict the target and the obstacles ``N`` steps ahead (``obs.target.predict(N)``,
   ``obs.obstacles.predict(N)``, Eq. 16);
2. run SCD (Algorithm 1, :func:`toolkit.collision.detect`) on the AUV's nominal prediction;
3. no risk flagged: follow the attraction at cruise speed (the paper: "the system maintains
   its current state"; here the tracking task continues);
4. risk flagged: build the Eq. (20)-(22) problem (:func:`toolkit.cost.build_problem`) and
   minimise it with the injected :class:`toolkit.optim.Minimizer` (the paper: SA,
   Algorithm 2), warm-started from the previous solution; issue the first command of the
   solution. A failed solve (``success`` false or non-finite ``x``) falls back to a stated safe
   action and is counted.

The planner never imports :mod:`solvers`: the studies layer passes the minimiser in.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from toolkit.collision.scd import ScdConfig, ScdResult, detect
from toolkit.cost.config import CostConfig, DecisionConfig
from toolkit.cost.context import attraction_vector
from toolkit.cost.problem import AvoidanceProblem, build_problem
from toolkit.limits import MAX_EVALS, MAX_HORIZON, MAX_STEP_TIME_S, MAX_SUBSTEPS
from toolkit.optim import Budget, Minimizer, OptimizeResult
from toolkit.planners.base import Command, Observation
from toolkit.vehicle import VehicleParams, clamp_to_fov, fov_heading_window

__all__ = ["MODE_AVOID", "MODE_CRUISE", "MODE_FALLBACK", "ScdSapfConfig", "ScdSapfPlanner"]

#: ``Command.info["mode"]`` values.
MODE_CRUISE = 0  #: no risk flagged: attraction at cruise speed
MODE_AVOID = 1  #: risk flagged, solver succeeded
MODE_FALLBACK = 2  #: risk flagged, solver failed: fallback command


#: ``auvoa tune``'s space for SCD-SAPF: the fuzzy lambda's input scales (Table 2; the tracker
#: the planner predicts with) and the Eq. (20) cost weights. The solver's space is its own.
SEARCH_SPACE: tuple[dict[str, Any], ...] = (
    {"name": "tracker.fuzzy.acceleration_scale", "low": 0.2, "high": 5.0, "log": True},
    {"name": "tracker.fuzzy.innovation_scale", "low": 1.0, "high": 6.0},
    {"name": "planner.cost.weights.risk", "low": 1.0, "high": 100.0, "log": True},
    {"name": "planner.cost.weights.heading", "low": 0.01, "high": 10.0, "log": True},
    {"name": "planner.cost.weights.speed", "low": 0.05, "high": 5.0, "log": True},
    {"name": "planner.cost.weights.goal", "low": 0.05, "high": 5.0, "log": True},
    {"name": "planner.cost.weights.approach", "low": 0.0, "high": 30.0},
)


class ScdSapfConfig(BaseModel):
    """Parameters of the SCD-SAPF planner. Defaults: the paper where it says, else documented.

    Attributes
    ----------
    n_steps : int
        Prediction horizon ``N`` (the paper: 5).
    substeps : int
        Simpson panels per step of the AUV predictions (SCD and cost).
    scd : ScdConfig
        SCD model: risk-radius variant and parameters, ``d_min``, tie-break, ...
    cost : CostConfig
        Objective terms, weights and variants (``toolkit.cost.cost_preset("paper")`` for the
        literal Eq. 20).
    decision : DecisionConfig
        Parameterisation (the paper's SCD-SAPF: ``"potential-field"``), attraction form,
        ``k_max``, ``v_min``.
    nominal : {"attraction", "hold"}
        Nominal AUV prediction of SCD: the attraction-only command at cruise speed (what the
        planner would do without avoidance), or the current heading and speed held.
    cruise_speed : float or None
        Speed without risk, m/s; ``None`` = ``VehicleParams.cruise_speed``.
    avoid_speed_factor : float or None
        Speed policy of avoidance: the solver's speed bound is
        ``min(max_speed, avoid_speed_factor * cruise)``; ``None`` (default) = the vehicle's
        ``max_speed``. A factor of 1 lets the AUV slow down or turn to avoid, never speed up.
        The default leaves the range open and makes sprinting unattractive through the cost
        instead (``Weights.speed``): a hard ceiling of 1 or 1.25 times cruise loses 7 or 4 of
        32 family encounters that the open range wins (``docs/scd-sapf.md``, "Speed
        policy").
    max_evals, max_iters, max_time_s
        Solver budget per step (:class:`toolkit.optim.Budget`); 1760 evaluations is the SA's
        default schedule (16 levels of 110 proposals).
    warm_start : bool
        Start the solver from the previous step's solution (shifted by one step for the
        ``"sequence"`` parameterisation) when the previous step also solved.
    fallback : {"attraction-slow", "hold"}
        Safe action after a failed solve: the attraction heading at ``fallback_speed_factor``
        times cruise speed, or the current heading and speed held.
    fallback_speed_factor : float
        Speed factor of ``"attraction-slow"``.
    fov_clamp : bool
        Project every commanded heading into the Eq. (3) window
        (:func:`toolkit.vehicle.clamp_to_fov`).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    n_steps: int = Field(default=5, ge=1, le=MAX_HORIZON)
    substeps: int = Field(default=1, ge=1, le=MAX_SUBSTEPS)
    scd: ScdConfig = Field(default_factory=ScdConfig)
    cost: CostConfig = Field(default_factory=CostConfig)
    decision: DecisionConfig = Field(default_factory=DecisionConfig)
    nominal: Literal["attraction", "hold"] = "attraction"
    cruise_speed: float | None = Field(default=None, ge=0.0)
    avoid_speed_factor: float | None = Field(default=None, ge=1.0)
    max_evals: int | None = Field(default=1760, ge=1, le=MAX_EVALS)
    max_iters: int | None = Field(default=None, ge=1, le=MAX_EVALS)
    max_time_s: float | None = Field(default=None, gt=0.0, le=MAX_STEP_TIME_S)
    warm_start: bool = True
    fallback: Literal["attraction-slow", "hold"] = "attraction-slow"
    fallback_speed_factor: float = Field(default=0.5, ge=0.0, le=1.0)
    fov_clamp: bool = False

    @property
    def budget(self) -> Budget:
        """The per-step solver budget."""
        return Budget(
            max_evals=self.max_evals, max_iters=self.max_iters, max_time_s=self.max_time_s
        )


class ScdSapfPlanner:
    """SCD-SAPF (Fig. 9) over an injected minimiser.

    Parameters
    ----------
    config : ScdSapfConfig or None
        Planner configuration (``None``: defaults).
    minimizer : toolkit.optim.Minimizer
        Called as ``minimizer(problem, x0, budget=..., rng=...)`` on each step with a flagged
        risk (e.g. ``solvers.get_minimizer("sa", options)``).
    name : str
        Planner name recorded by the runner.

    Attributes
    ----------
    solver : str or None
        The minimiser's method name (``minimizer.method``, as ``solvers.get_minimizer`` binds
        it), which the runner records in the episode's metrics; None for a bare callable.
    last_scd : ScdResult or None
        The SCD geometry of the last step (for plots and diagnostics).
    last_problem : AvoidanceProblem or None
        The problem solved at the last step (``None`` when no risk was flagged).
    """

    def __init__(
        self, config: ScdSapfConfig | None, minimizer: Minimizer, *, name: str = "scd-sapf"
    ) -> None:
        if not callable(minimizer):
            raise ValueError(f"ScdSapfPlanner: minimizer must be callable, got {minimizer!r}")
        self.config = config or ScdSapfConfig()
        self.minimizer = minimizer
        self.name = name
        method = getattr(minimizer, "method", None)
        self.solver: str | None = method if isinstance(method, str) else None
        self._budget = self.config.budget
        self._rng: np.random.Generator | None = None
        self._x_prev: np.ndarray | None = None
        self._failures = 0
        self._consecutive = 0
        self.last_problem: AvoidanceProblem | None = None
        self.last_scd: ScdResult | None = None
        self._plan_params: tuple[VehicleParams, float, VehicleParams] | None = None

    def reset(self, *, rng: np.random.Generator) -> None:
        """Start an episode: keep ``rng`` for the solver, forget the warm start and counts."""
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"ScdSapfPlanner.reset: rng must be a numpy Generator, got {rng!r}")
        self._rng = rng
        self._x_prev = None
        self._failures = 0
        self._consecutive = 0
        self.last_problem = None
        self.last_scd = None

    def plan(self, obs: Observation) -> Command:
        """One planner step (Fig. 9)."""
        if self._rng is None:
            raise RuntimeError("ScdSapfPlanner.plan: call reset(rng=...) first")
        c = self.config
        n = c.n_steps
        auv, params = obs.auv, obs.vehicle
        p0 = np.array([auv.x, auv.y])
        target_now = np.asarray(obs.target.estimate().position, dtype=float)[0]
        target_pred = np.asarray(obs.target.predict(n).position, dtype=float)[0]
        f_att = attraction_vector(
            p0, target_now, form=c.decision.attraction, k_att=c.decision.k_att
        )
        fx, fy = float(f_att[0]), float(f_att[1])
        psi_att = math.atan2(fy, fx) if (fx != 0.0 or fy != 0.0) else auv.psi
        cruise = params.cruise_speed if c.cruise_speed is None else c.cruise_speed
        cruise = min(cruise, params.max_speed)

        radii = np.asarray(obs.obstacle_radii, dtype=float).reshape(-1)
        m = radii.shape[0]
        pred = obs.obstacles.predict(n)
        full_cov = getattr(pred, "cov", None) if c.scd.risk_radius.variant == "literal" else None
        nominal = (psi_att, cruise) if c.nominal == "attraction" else None
        scd = detect(
            auv, params, obs.dt, pred.position, pred.position_cov, radii, c.scd,
            obstacle_full_cov=full_cov, command=nominal, substeps=c.substeps,
        )  # fmt: skip
        self.last_scd = scd

        info: dict[str, Any] = {
            "mode": MODE_CRUISE,
            "risk": scd.flagged.astype(float),
            "risk_radius": scd.radii[:, 0].copy(),
            "gains": np.zeros(m),
            "speed": cruise,
            "J": math.nan,
            "nfev": 0,
            "nit": 0,
            "status": -1,
        }
        if not scd.any_risk:
            psi_c, v_c = psi_att, cruise
            self._x_prev = None
            self.last_problem = None
        else:
            problem = build_problem(
                scd, auv, self._avoid_params(params, cruise), obs.dt, target_now, target_pred, c.cost, c.decision,
                substeps=c.substeps,
            )  # fmt: skip
            self.last_problem = problem
            res = self.minimizer(problem, self._start(problem), budget=self._budget, rng=self._rng)
            info.update(J=float(res.fun), nfev=int(res.nfev), nit=int(res.nit), status=res.status)
            if self._usable(res, problem):
                x = np.asarray(res.x, dtype=float)
                psi_c, v_c = problem.command(x)
                self._x_prev = x.copy()
                self._consecutive = 0
                info["mode"] = MODE_AVOID
                info["gains"] = (
                    x[:m].copy() if c.decision.kind == "potential-field" else np.full(m, np.nan)
                )
            else:
                self._failures += 1
                self._consecutive += 1
                self._x_prev = None
                info["mode"] = MODE_FALLBACK
                info["gains"] = np.full(m, np.nan)
                if c.fallback == "hold":
                    psi_c, v_c = auv.psi, auv.v
                else:
                    psi_c, v_c = psi_att, c.fallback_speed_factor * cruise
        if c.fov_clamp:
            lo, hi = fov_heading_window(p0, target_pred[1], params.fov)
            psi_c = clamp_to_fov(psi_c, float(lo), float(hi))
        info["speed"] = float(v_c)
        info["solver_failures"] = self._failures
        info["solver_consecutive_failures"] = self._consecutive
        return Command(psi_c=float(psi_c), v_c=float(v_c), info=info)

    def _avoid_params(self, params: VehicleParams, cruise: float) -> VehicleParams:
        """The vehicle the avoidance problem plans with: ``max_speed`` lowered to the speed
        policy's ceiling (its commands are clipped there and the speed bound is there).

        Cached: the solver's compiled kernels are keyed by these parameters, and they change
        only when the scenario's vehicle or cruise speed does.
        """
        factor = self.config.avoid_speed_factor
        if factor is None:
            return params
        cached = self._plan_params
        if cached is not None and cached[0] == params and cached[1] == cruise:
            return cached[2]
        # Never below the decision's own speed floor (a slow cruise still leaves that range).
        cap = min(params.max_speed, max(factor * cruise, self.config.decision.v_min))
        out = dataclasses.replace(params, max_speed=cap, cruise_speed=min(params.cruise_speed, cap))
        self._plan_params = (params, cruise, out)
        return out

    def _start(self, problem: AvoidanceProblem) -> np.ndarray:
        """Warm start (clipped into the new bounds) or the problem's no-avoidance start."""
        lo, hi = problem.bounds
        x = self._x_prev
        if not self.config.warm_start or x is None or x.shape != lo.shape:
            return problem.start()
        kind = self.config.decision.kind
        if kind == "potential-field":
            return np.clip(x, lo, hi)
        # Receding horizon for a sequence: the previous command j+1 becomes this step's j.
        x = np.concatenate([x[2:], x[-2:]]) if kind == "sequence" else x.copy()
        # Headings: the same direction, expressed inside this step's window around psi_0.
        psi0 = problem.context.psi0
        x[0::2] = psi0 + np.arctan2(np.sin(x[0::2] - psi0), np.cos(x[0::2] - psi0))
        return np.clip(x, lo, hi)

    @staticmethod
    def _usable(res: OptimizeResult, problem: AvoidanceProblem) -> bool:
        x = np.asarray(res.x, dtype=float)
        ok = x.shape == (problem.dim,) and np.count_nonzero(np.isfinite(x)) == x.size
        return bool(res.success) and bool(ok)

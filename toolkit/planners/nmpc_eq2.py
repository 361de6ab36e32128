"""A nonlinear MPC on the paper's Eq. (2) dynamics: thrust and rudder over a horizon, by IPOPT.

Every other planner predicts with the first-order lags of Eq. (1) and commands a heading and
a speed, which the vehicle's own controller then follows. This planner predicts with the
vehicle it drives: the 3-DOF surge/sway/yaw model of :mod:`toolkit.plant` with the hull's
coefficients (:data:`toolkit.plant.HULLS`, named by ``Observation.plant``), the known current
in its kinematics, and its decisions are the actuators themselves.

Each step:

1. predict the target and the obstacles ``N`` steps ahead (Eq. 16) and run SCD (Algorithm 1,
   :func:`toolkit.collision.detect`) exactly as SCD-SAPF does, so the risk zones, radii and
   masks are the same numbers;
2. build the same Eq. (20) cost object (:func:`toolkit.cost.build_problem`, the compiled
   CasADi cost of :mod:`toolkit.cost.compiled`, smooth variant) and evaluate it along this
   planner's own predicted trajectory (``CompiledCost.expr(traj=...)``): positions over
   ground, the heading through the water and the surge speed at steps ``1..N``, which also
   take the place of the commanded headings and speeds in the heading- and speed-change terms;
3. solve, by multiple shooting (states ``(x, y, psi, u, v, r)`` at steps ``0..N`` and
   actuators ``(thrust, rudder)`` held over each step; ``rk4_steps`` RK4 steps of the Eq. (2)
   ODE per step as equality constraints), ``min J + w_smooth * sum ((Delta thrust / T_max)^2
   + (Delta rudder / delta_max)^2)`` subject to the actuator limits and, for every obstacle
   and step, ``|p_j - o_ij| >= r_i + margin - s_ij`` with slacks ``s_ij >= 0`` charged
   ``w_slack * s_ij`` (the predicted obstacle centres and their safety radii: a soft
   constraint, so a step with no collision-free trajectory still has a solution);
   IPOPT with the exact Hessian, warm-started from the previous solution shifted by one step;
4. apply the first actuators (``Command.actuators``); ``psi_c, v_c`` are the predicted course
   and speed at step 1 (what the Eq. 1 plant follows if this planner is run on it).

The rudder-smoothing and clearance-constraint terms are this planner's own (stated above):
Eq. (20) has neither, and the rudder has no dynamics of its own in the plant.
A failed solve (IPOPT not converged to an acceptable point, or non-finite) falls back to the
shifted previous plan's first actuators, or the trim thrust and zero rudder, and is counted.
CasADi's evaluation warnings ("nlp_g failed: NaN detected" at a trial point IPOPT then
rejects) are not printed.

The current in its model is ``Observation.current``: the true mean (``current.estimate =
"true-mean"``), the current observer's estimate updated every step (``"observer"``,
:mod:`toolkit.current_observer`), or none (the AUV does not know of one, and is drifted).
"""

from __future__ import annotations

import math
import threading
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from toolkit.collision.scd import ScdConfig, detect
from toolkit.cost.config import CostConfig, DecisionConfig
from toolkit.cost.context import attraction_vector
from toolkit.cost.parameterisation import Trajectory
from toolkit.cost.problem import build_problem
from toolkit.limits import MAX_HORIZON
from toolkit.planners.base import Command, Observation
from toolkit.plant import HULLS, REMUS100, ControllerSpec, HullCoefficients, hull_forces
from toolkit.vehicle import VehicleState

__all__ = ["SEARCH_SPACE", "NmpcEq2Config", "NmpcEq2Planner", "eq2_rates"]

#: Tunable parameters for ``auvoa tune`` (the agreed convention: name, bounds, log scale, type).
SEARCH_SPACE: tuple[dict[str, Any], ...] = (
    {"name": "planner.n_steps", "low": 6, "high": 20, "type": "int"},
    {"name": "planner.margin_m", "low": 0.0, "high": 1.5},
    {"name": "planner.w_slack", "low": 1.0, "high": 1e3, "log": True},
    {"name": "planner.w_smooth", "low": 1e-3, "high": 10.0, "log": True},
)


class NmpcEq2Config(BaseModel):
    """Parameters of the Eq. (2) MPC.

    Attributes
    ----------
    n_steps : int
        Horizon ``N`` in planner steps (10: 5 s at the paper's dt = 0.5 s, about two turning
        radii of the REMUS at 1 m/s).
    rk4_steps : int
        RK4 steps of the Eq. (2) ODE per prediction step.
    scd, cost : ScdConfig, CostConfig
        Collision detection and the Eq. (20) cost, as SCD-SAPF's (the cost's smooth variant
        is used: IPOPT needs derivatives).
    cruise_speed : float or None
        Speed of SCD's nominal prediction, m/s; ``None``: ``VehicleParams.cruise_speed``.
    margin_m : float
        Extra clearance of the soft obstacle constraint beyond each safety radius, m.
    w_slack : float
        Cost per metre of violated clearance (the soft constraint's exact penalty).
    w_smooth : float
        Weight of the squared actuator changes, normalised by the limits.
    max_iter : int
        IPOPT iterations per step.
    warm_start : bool
        Start from the previous solution shifted by one step.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    n_steps: int = Field(default=10, ge=2, le=MAX_HORIZON)
    rk4_steps: int = Field(default=2, ge=1, le=20)
    scd: ScdConfig = Field(default_factory=ScdConfig)
    cost: CostConfig = Field(default_factory=CostConfig)
    cruise_speed: float | None = Field(default=None, ge=0.0)
    margin_m: float = Field(default=0.5, ge=0.0, le=10.0)
    w_slack: float = Field(default=100.0, gt=0.0, le=1e6)
    w_smooth: float = Field(default=0.1, ge=0.0, le=1e4)
    max_iter: int = Field(default=60, ge=1, le=3000)
    warm_start: bool = True


def eq2_rates(
    xp: Any, hull: HullCoefficients, s: Any, thrust: Any, rudder: Any, current: Any
) -> list:
    """``d/dt (x, y, psi, u, v, r)`` of the Eq. (2) plant on a backend ``xp`` (``math``-like:
    ``cos``, ``sin``, ``fabs``), the same model as :meth:`toolkit.plant.Eq2Plant.derivatives`
    with a uniform current ``current = (c_x, c_y)``."""
    psi, u, v, r = s[2], s[3], s[4], s[5]
    c, sn = xp.cos(psi), xp.sin(psi)
    fx, fy, fn = hull_forces(xp, hull, u, v, r, thrust, rudder)
    mi = np.linalg.inv(hull.mass_matrix)
    du = float(mi[0, 0]) * fx
    dv = float(mi[1, 1]) * fy + float(mi[1, 2]) * fn
    dr = float(mi[2, 1]) * fy + float(mi[2, 2]) * fn
    return [u * c - v * sn + current[0], u * sn + v * c + current[1], r, du, dv, dr]


class _Nlp:
    """The multiple-shooting NLP of one structure (cost structure, N, M, hull, limits)."""

    def __init__(self, compiled: Any, cfg: NmpcEq2Config, dt: float, m: int, hull: HullCoefficients,
                 thrust_lim: tuple[float, float]) -> None:  # fmt: skip
        import casadi as ca

        n = cfg.n_steps
        self.n, self.m = n, m
        X = ca.SX.sym("X", 6, n + 1)
        U = ca.SX.sym("U", 2, n)
        S = ca.SX.sym("S", max(m * n, 1))
        s0 = ca.SX.sym("s0", 6)
        cur = ca.SX.sym("c", 2)
        obs = ca.SX.sym("o", max(2 * m * n, 1))  # predicted obstacle centres, per obstacle-step
        rad = ca.SX.sym("rad", max(m, 1))
        p = compiled.p
        k = cfg.rk4_steps
        h = dt / k

        def f(z: Any, a: Any) -> Any:
            return ca.vertcat(*eq2_rates(ca, hull, z, a[0], a[1], cur))

        g = [X[:, 0] - s0]
        for j in range(n):
            z = X[:, j]
            for _ in range(k):
                k1 = f(z, U[:, j])
                k2 = f(z + 0.5 * h * k1, U[:, j])
                k3 = f(z + 0.5 * h * k2, U[:, j])
                k4 = f(z + h * k3, U[:, j])
                z = z + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            g.append(X[:, j + 1] - z)
        n_eq = 6 * (n + 1)
        clear = []
        for i in range(m):
            for j in range(n):
                q = 2 * (i * n + j)
                dx = X[0, j + 1] - obs[q]
                dy = X[1, j + 1] - obs[q + 1]
                clear.append(ca.sqrt(dx * dx + dy * dy + 1e-6) - rad[i] + S[i * n + j])
        g += clear
        traj = Trajectory(
            X[0, 1:], X[1, 1:], X[2, 1:], X[3, 1:],
            [X[2, j + 1] for j in range(n)], [X[3, j + 1] for j in range(n)],
        )  # fmt: skip
        J = compiled.expr(smooth=True, traj=traj)
        tmax = max(abs(thrust_lim[0]), abs(thrust_lim[1]))
        dU = U[:, 1:] - U[:, :-1]
        J = J + cfg.w_smooth * (ca.sumsqr(dU[0, :] / tmax) + ca.sumsqr(dU[1, :] / hull.max_rudder))
        if m:
            J = J + cfg.w_slack * ca.sum1(S)
        w = ca.vertcat(ca.vec(X), ca.vec(U), S)
        par = ca.vertcat(p, s0, cur, obs, rad)
        self.n_w, self.n_x, self.n_u = int(w.shape[0]), 6 * (n + 1), 2 * n
        self.n_p = int(par.shape[0])
        self.n_eq, self.n_clear = n_eq, len(clear)
        opts: dict[str, Any] = {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.max_iter": cfg.max_iter,
            "ipopt.tol": 1e-6,
            "ipopt.acceptable_tol": 1e-3,
            "ipopt.acceptable_iter": 5,
            "ipopt.warm_start_init_point": "yes",
            "ipopt.mu_init": 1e-2,
            # A NaN at a trial point is IPOPT's to handle (it shortens the step); a failed
            # solve is counted (`solver_failures`), not printed from every worker.
            "show_eval_warnings": False,
        }
        self.solver = ca.nlpsol("nmpc_eq2", "ipopt", {"x": w, "p": par, "f": J, "g": ca.vertcat(*g)},
                                opts)  # fmt: skip
        lbw = np.full(self.n_w, -np.inf)
        ubw = np.full(self.n_w, np.inf)
        u0 = self.n_x
        lbw[u0 : u0 + self.n_u : 2], ubw[u0 : u0 + self.n_u : 2] = thrust_lim
        lbw[u0 + 1 : u0 + self.n_u : 2], ubw[u0 + 1 : u0 + self.n_u : 2] = (-hull.max_rudder,
                                                                            hull.max_rudder)  # fmt: skip
        lbw[u0 + self.n_u :] = 0.0
        if not m:
            ubw[u0 + self.n_u :] = 0.0
        self.lbw, self.ubw = lbw, ubw
        self.lbg = np.concatenate([np.zeros(n_eq), np.zeros(len(clear))])
        self.ubg = np.concatenate([np.zeros(n_eq), np.full(len(clear), np.inf)])
        self.lock = threading.Lock()


class NmpcEq2Planner:
    """Nonlinear MPC over the Eq. (2) dynamics (module docstring).

    Attributes
    ----------
    solver : str
        ``"ipopt"`` (recorded in the episode's metrics).
    last_plan : ndarray or None
        The last solution's predicted states, shape ``(6, N + 1)``.
    """

    solver = "ipopt"

    def __init__(self, config: NmpcEq2Config | None = None, *, name: str = "nmpc-eq2") -> None:
        self.config = config or NmpcEq2Config()
        self.name = name
        self._w_prev: np.ndarray | None = None
        self._failures = 0
        self._consecutive = 0
        self.last_plan: np.ndarray | None = None
        self._rng: np.random.Generator | None = None

    def reset(self, *, rng: np.random.Generator) -> None:
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"NmpcEq2Planner.reset: rng must be a numpy Generator, got {rng!r}")
        self._rng = rng
        self._w_prev = None
        self._failures = 0
        self._consecutive = 0
        self.last_plan = None

    @staticmethod
    def _vehicle(obs: Observation) -> tuple[HullCoefficients, tuple[float, float]]:
        spec = obs.plant
        if spec is None:
            hull, ctl = REMUS100, ControllerSpec()
        else:
            hull, ctl = HULLS[spec.hull], spec.controller
        tmax = hull.max_thrust_n if ctl.max_thrust_n is None else ctl.max_thrust_n
        return hull, (float(ctl.min_thrust_n), float(tmax))

    def plan(self, obs: Observation) -> Command:
        """One MPC step."""
        if self._rng is None:
            raise RuntimeError("NmpcEq2Planner.plan: call reset(rng=...) first")
        c = self.config
        n = c.n_steps
        params = obs.vehicle
        hull, thrust_lim = self._vehicle(obs)
        body = obs.body
        if body is None:  # the Eq. 1 plant: its state as a straight run through the water
            a = obs.auv
            body = (a.x, a.y, a.psi, a.v, 0.0, 0.0)
        current = np.zeros(2) if obs.current is None else np.asarray(obs.current, dtype=float)
        water = VehicleState(x=body[0], y=body[1], psi=body[2], v=body[3])

        p0 = np.array([obs.auv.x, obs.auv.y])
        target_now = np.asarray(obs.target.estimate().position, dtype=float)[0]
        target_pred = np.asarray(obs.target.predict(n).position, dtype=float)[0]
        f_att = attraction_vector(p0, target_now, form="unit", k_att=1.0)
        psi_att = math.atan2(float(f_att[1]), float(f_att[0])) if np.any(f_att) else obs.auv.psi
        cruise = min(params.cruise_speed if c.cruise_speed is None else c.cruise_speed,
                     params.max_speed)  # fmt: skip
        radii = np.asarray(obs.obstacle_radii, dtype=float).reshape(-1)
        m = radii.shape[0]
        pred = obs.obstacles.predict(n)
        scd = detect(
            obs.auv, params, obs.dt, pred.position, pred.position_cov, radii, c.scd,
            command=(psi_att, cruise),
        )  # fmt: skip
        decision = DecisionConfig(kind="sequence")
        problem = build_problem(
            scd, water, params, obs.dt, target_now, target_pred, c.cost.smoothed(True), decision
        )
        compiled = problem.compile()
        key = ("nmpc-eq2", c.model_dump_json(), float(obs.dt), m, hull, thrust_lim)
        nlp: _Nlp = compiled.function(key, lambda: _Nlp(compiled, c, obs.dt, m, hull, thrust_lim))
        centres = np.asarray(pred.position, dtype=float)[:, 1:, :]  # (M, N, 2)
        par = np.concatenate([
            problem.parameters(), np.asarray(body, dtype=float), current,
            centres.reshape(-1) if m else np.zeros(1),
            radii + c.margin_m if m else np.zeros(1),
        ])  # fmt: skip
        w0 = self._start(nlp, body, hull, cruise, obs.dt)
        with nlp.lock:
            sol = nlp.solver(x0=w0, p=par, lbx=nlp.lbw, ubx=nlp.ubw, lbg=nlp.lbg, ubg=nlp.ubg)
            stats = nlp.solver.stats()
        w = np.asarray(sol["x"], dtype=float).reshape(-1)
        status = str(stats.get("return_status", ""))
        ok = bool(stats.get("success")) or status in ("Solved_To_Acceptable_Level",
                                                      "Maximum_Iterations_Exceeded")  # fmt: skip
        ok = ok and bool(np.all(np.isfinite(w)))
        info: dict[str, Any] = {
            "J": float(sol["f"]) if np.isfinite(float(sol["f"])) else math.nan,
            "nit": int(stats.get("iter_count", 0)),
            "status": 0 if ok else 1,
            "risk": scd.flagged.astype(float),
        }
        if ok:
            self._w_prev = w
            self._consecutive = 0
        else:
            self._failures += 1
            self._consecutive += 1
            w = self._start(
                nlp, body, hull, cruise, obs.dt
            )  # the shifted previous plan or the trim
            self._w_prev = None
        X = w[: nlp.n_x].reshape(n + 1, 6).T
        U = w[nlp.n_x : nlp.n_x + nlp.n_u].reshape(n, 2).T
        self.last_plan = X
        thrust, rudder = float(U[0, 0]), float(U[1, 0])
        vx = X[3, 1] * math.cos(X[2, 1]) - X[4, 1] * math.sin(X[2, 1]) + current[0]
        vy = X[3, 1] * math.sin(X[2, 1]) + X[4, 1] * math.cos(X[2, 1]) + current[1]
        if obs.current is None:  # the planner's frame is through the water: heading and surge
            psi_c, v_c = float(X[2, 1]), float(X[3, 1])
        else:  # over ground
            psi_c, v_c = math.atan2(vy, vx), math.hypot(vx, vy)
        info.update(thrust_n=thrust, rudder_deg=math.degrees(rudder), speed=v_c,
                    solver_failures=self._failures,
                    solver_consecutive_failures=self._consecutive)  # fmt: skip
        return Command(psi_c=psi_c, v_c=max(v_c, 0.0), info=info, actuators=(thrust, rudder))

    def _start(
        self, nlp: _Nlp, body: tuple, hull: HullCoefficients, cruise: float, dt: float
    ) -> np.ndarray:
        """The previous solution shifted by one step (its last step repeated), with the state
        at step 0 replaced by the measured one; or a trimmed straight run at ``cruise``."""
        n = nlp.n
        prev = self._w_prev
        if self.config.warm_start and prev is not None and prev.shape == (nlp.n_w,):
            X = prev[: nlp.n_x].reshape(n + 1, 6)
            U = prev[nlp.n_x : nlp.n_x + nlp.n_u].reshape(n, 2)
            S = prev[nlp.n_x + nlp.n_u :]
            X = np.vstack([X[1:], X[-1:]])
            X[0] = body
            U = np.vstack([U[1:], U[-1:]])
            S = S.reshape(max(nlp.m, 1), -1) if nlp.m else S
            if nlp.m:
                S = np.hstack([S[:, 1:], S[:, -1:]]).reshape(-1)
            return np.concatenate([X.reshape(-1), U.reshape(-1), np.ravel(S)])
        x, y, psi, u = body[0], body[1], body[2], body[3]
        X = np.zeros((n + 1, 6))
        for j in range(n + 1):
            X[j] = (x + u * j * dt * math.cos(psi), y + u * j * dt * math.sin(psi), psi, u, 0, 0)
        X[0] = body
        U = np.tile([-hull.X_uu * cruise * cruise, 0.0], (n, 1))
        S = np.zeros(max(nlp.m * n, 1))
        return np.concatenate([X.reshape(-1), U.reshape(-1), S])

"""Realistic avoidance problems from the scenario files, for tests, benchmarks and studies (public).

One planner step of a scenario is rebuilt without running the simulator: at time ``t`` the
AUV is placed on its initial straight course (initial position, heading and speed held), the
obstacles and the target are taken at their true states and predicted ``N`` steps ahead at
constant velocity (the CV model of Appendix A), with a position covariance that grows
linearly along the horizon. SCD (:func:`toolkit.collision.scd.detect`) and the cost
(:func:`toolkit.cost.build_problem`) then build the problem exactly as the planner does.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from toolkit.optim import FloatArray


def scenario_problem(
    scenario: str,
    *,
    t: float,
    n_steps: int = 5,
    kind: str = "potential-field",
    cost: Any = None,
    decision: dict[str, Any] | None = None,
    pos_var: float = 0.05,
    pos_var_rate: float = 0.05,
    auv: Any = None,
) -> Any:
    """The avoidance problem of scenario ``scenario`` at time ``t`` (s).

    Parameters
    ----------
    scenario : str
        Scenario id (:func:`toolkit.scenarios.make`).
    t : float
        Time of the planner step, s (>= 0).
    n_steps : int
        Prediction steps ``N``.
    kind : str
        Decision parameterisation (``DecisionConfig.kind``).
    cost : CostConfig or str or None
        Cost configuration, a preset name, or ``None`` for ``CostConfig()``.
    decision : dict, optional
        Further ``DecisionConfig`` fields.
    pos_var, pos_var_rate : float
        Position variance per axis at step 0 (m^2) and its growth per step (m^2 per step).
    auv : VehicleState, optional
        AUV state; default: the initial state moved along its initial course for ``t``.

    Returns
    -------
    toolkit.cost.AvoidanceProblem
    """
    from toolkit.collision.scd import ScdConfig, detect
    from toolkit.cost import CostConfig, DecisionConfig, build_problem, cost_preset
    from toolkit.scenarios import make
    from toolkit.vehicle import VehicleState

    spec = make(scenario)
    dt = spec.dt
    if auv is None:
        a0 = spec.auv.initial_state
        auv = VehicleState(
            x=a0.x + a0.v * t * np.cos(a0.psi),
            y=a0.y + a0.v * t * np.sin(a0.psi),
            psi=a0.psi,
            v=a0.v,
        )
    k = np.arange(n_steps + 1) * dt
    tt = np.array([float(t)])
    m = len(spec.obstacles)
    pos = np.zeros((m, n_steps + 1, 2))
    for i, o in enumerate(spec.obstacles):
        p, v, _ = o.motion.state(tt)
        pos[i] = p[0] + v[0] * k[:, None]
    var = pos_var + pos_var_rate * np.arange(n_steps + 1)
    cov = np.zeros((m, n_steps + 1, 2, 2))
    cov[..., 0, 0] = var
    cov[..., 1, 1] = var
    radii = np.array([o.radius for o in spec.obstacles], dtype=float)
    params = spec.auv.params
    scd = detect(auv, params, dt, pos, cov, radii, ScdConfig())
    tp, tv, _ = spec.target.state(tt)
    tpred = tp[0] + tv[0] * k[:, None]
    if cost is None:
        cfg = CostConfig()
    elif isinstance(cost, str):
        cfg = cost_preset(cost)
    else:
        cfg = cost
    dec = DecisionConfig.model_validate({"kind": kind, **(decision or {})})
    return build_problem(scd, auv, params, dt, tp[0], tpred, cfg, dec)


def random_points(problem: Any, n: int, rng: np.random.Generator) -> FloatArray:
    """``n`` points drawn uniformly inside ``problem.bounds``; shape ``(n, d)``."""
    lo, hi = (np.asarray(b, dtype=float) for b in problem.bounds)
    return lo + rng.random((n, lo.shape[0])) * (hi - lo)


def shift_plan(x: FloatArray, problem: Any) -> FloatArray:
    """The planner's receding-horizon warm start for a sequence (``ScdSapfPlanner._start``).

    Command ``j + 1`` of the previous plan becomes command ``j``, the last one is repeated,
    headings are re-expressed inside the new problem's window around ``psi_0``, and the
    result is clipped into the new bounds.
    """
    lo, hi = problem.bounds
    y = np.concatenate([x[2:], x[-2:]])
    psi0 = problem.context.psi0
    y[0::2] = psi0 + np.arctan2(np.sin(y[0::2] - psi0), np.cos(y[0::2] - psi0))
    return np.clip(y, lo, hi)


def receding_horizon(
    scenario: str,
    solve: Any,
    *,
    t0: float,
    count: int,
    n_steps: int,
    cost: Any = None,
) -> list[tuple[Any, FloatArray, FloatArray]]:
    """A closed-loop sequence of ``count`` sequence-parameterised problems from time ``t0``.

    The AUV starts at its initial course position at ``t0``; at each step the problem is
    built (:func:`scenario_problem` with the current AUV state), solved with
    ``solve(problem, x0) -> x``, the first command applied to the true vehicle
    (:func:`toolkit.vehicle.step`, 10 Simpson panels), and the shifted solution
    (:func:`shift_plan`) is the next warm start. Returns ``(problem, x0, x)`` per step: a
    fixed set of realistic, warm-started MPC problems for benchmarks.
    """
    from toolkit.scenarios import make
    from toolkit.vehicle import VehicleState, step

    spec = make(scenario)
    a0 = spec.auv.initial_state
    state = VehicleState(
        x=a0.x + a0.v * t0 * np.cos(a0.psi), y=a0.y + a0.v * t0 * np.sin(a0.psi),
        psi=a0.psi, v=a0.v,
    )  # fmt: skip
    out = []
    x_prev = None
    for k in range(count):
        t = t0 + k * spec.dt
        prob = scenario_problem(
            scenario, t=t, n_steps=n_steps, kind="sequence", cost=cost, auv=state
        )
        x0 = prob.start() if x_prev is None else shift_plan(x_prev, prob)
        x = np.asarray(solve(prob, x0), dtype=float)
        out.append((prob, x0, x))
        psi_c, v_c = prob.command(x)
        state = step(state, psi_c, v_c, spec.dt, spec.auv.params, 10)
        x_prev = x
    return out


class CountingProblem:
    """An avoidance problem seen through a counter, for budget and contract tests.

    Forwards ``bounds``, ``context``, ``cost``, ``decision``, ``decision_kind``, ``dim``,
    ``escape``, ``brake``, ``start``,
    ``terms``, ``command`` and the compiled form (``capabilities``, ``structure_key``, ``compile``,
    ``parameters``) of the wrapped problem; counts the rows passed to ``evaluate`` (``rows``) and the
    ``value_and_grad`` calls (``grad_calls``), also through ``smooth_variant`` (whose problem
    shares the counters), and records in ``bad`` every batch with a row outside the bounds or
    a wrong shape or dtype.
    """

    def __init__(self, inner: Any, counts: dict[str, Any] | None = None) -> None:
        self.inner = inner
        self._counts: dict[str, Any] = (
            counts if counts is not None else {"rows": 0, "grad": 0, "bad": []}
        )

    @property
    def rows(self) -> int:
        return int(self._counts["rows"])

    @property
    def grad_calls(self) -> int:
        return int(self._counts["grad"])

    @property
    def bad(self) -> list[str]:
        return list(self._counts["bad"])

    def __getattr__(self, name: str) -> Any:
        if name in ("context", "cost", "decision", "decision_kind", "dim", "escape", "brake",
                    "start", "terms", "capabilities", "structure_key", "compile", "parameters",
                    "command"):  # fmt: skip
            return getattr(self.inner, name)
        raise AttributeError(name)

    @property
    def bounds(self) -> tuple[FloatArray, FloatArray]:
        return self.inner.bounds

    def smooth_variant(self, smooth: bool = True) -> CountingProblem:
        return CountingProblem(self.inner.smooth_variant(smooth), self._counts)

    def evaluate(self, X: FloatArray) -> FloatArray:
        lo, hi = self.inner.bounds
        if not (isinstance(X, np.ndarray) and X.dtype == np.float64 and X.ndim == 2):
            self._counts["bad"].append(f"bad batch {type(X)} {getattr(X, 'shape', None)}")
        elif not ((lo <= X) & (hi >= X)).all():
            self._counts["bad"].append("rows outside the bounds")
        self._counts["rows"] += int(np.shape(X)[0])
        return self.inner.evaluate(X)

    def value_and_grad(self, x: FloatArray) -> tuple[float, FloatArray]:
        self._counts["grad"] += 1
        return self.inner.value_and_grad(x)


def with_nan_data(problem: Any, field: str = "radius") -> Any:
    """A copy of ``problem`` whose context field ``field`` is NaN (a corrupted prediction)."""
    import dataclasses

    from toolkit.cost import AvoidanceProblem

    ctx = problem.context
    bad = np.full_like(np.asarray(getattr(ctx, field), dtype=float), np.nan)
    return AvoidanceProblem(
        dataclasses.replace(ctx, **{field: bad}), problem.cost, problem.decision
    )

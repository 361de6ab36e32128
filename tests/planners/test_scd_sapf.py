"""The SCD-SAPF planner (Fig. 9) with fake constant-velocity tracks and simple minimisers."""

import math
from dataclasses import dataclass

import numpy as np
import pytest

from toolkit.collision import RiskRadiusConfig, ScdConfig
from toolkit.cost import CostConfig, DecisionConfig, Weights, cost_preset
from toolkit.optim import STATUS_FAILED, STATUS_OK, Budget, OptimizeResult, Problem
from toolkit.planners.base import Observation, Planner
from toolkit.planners.scd_sapf import (
    MODE_AVOID,
    MODE_CRUISE,
    MODE_FALLBACK,
    ScdSapfConfig,
    ScdSapfPlanner,
)
from toolkit.vehicle import VehicleParams, VehicleState

DT = 0.5


@dataclass
class _Arrays:
    position: np.ndarray
    position_cov: np.ndarray
    velocity: np.ndarray | None = None
    acceleration: np.ndarray | None = None
    cov: np.ndarray | None = None


class FakeTrack:
    """Constant-velocity objects with a covariance growing linearly over the prediction."""

    def __init__(self, positions, velocities, var=0.0, growth=0.0, full=True):
        self.p = np.asarray(positions, dtype=float).reshape(-1, 2)
        self.v = np.asarray(velocities, dtype=float).reshape(-1, 2)
        self.var, self.growth, self.full = var, growth, full

    def estimate(self):
        m = self.p.shape[0]
        return _Arrays(
            position=self.p.copy(),
            position_cov=np.tile(self.var * np.eye(2), (m, 1, 1)),
            velocity=self.v.copy(),
            acceleration=np.zeros((m, 2)),
        )

    def predict(self, n):
        t = np.arange(n + 1) * DT
        pos = self.p[:, None] + self.v[:, None] * t[None, :, None]
        var = self.var + self.growth * t
        pcov = var[None, :, None, None] * np.eye(2) * np.ones((self.p.shape[0], 1, 1, 1))
        cov = None
        if self.full:
            cov = np.zeros((self.p.shape[0], n + 1, 6, 6))
            cov[..., 0, 0] = cov[..., 3, 3] = var
            cov[..., 1, 1] = cov[..., 4, 4] = 0.1
        return _Arrays(position=pos, position_cov=pcov, cov=cov)


def _obs(auv, obstacles, target=((0.0, 30.0), (0.0, 0.5)), params=None, radii=None):
    m = obstacles.p.shape[0]
    return Observation(
        t=0.0,
        dt=DT,
        auv=auv,
        vehicle=params or VehicleParams(max_yaw_rate=2.0),
        target=FakeTrack(*target),
        obstacles=obstacles,
        obstacle_radii=np.ones(m) if radii is None else radii,
    )


AUV = VehicleState(x=0.0, y=0.0, psi=math.pi / 2, v=1.0)
HEAD_ON = FakeTrack([[0.0, 4.0]], [[0.0, -0.4]])
FAR = FakeTrack([[30.0, 4.0]], [[0.0, -0.4]])


class GridMinimizer:
    """Deterministic exhaustive search on a grid over the bounds (records its calls)."""

    def __init__(self, points=9, result_override=None):
        self.points = points
        self.calls = []
        self.override = result_override

    def __call__(self, problem, x0, *, budget=None, rng=None):
        assert isinstance(problem, Problem)
        self.calls.append({"problem": problem, "x0": np.array(x0), "budget": budget, "rng": rng})
        lo, hi = problem.bounds
        axes = [np.linspace(a, b, self.points) for a, b in zip(lo, hi)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, lo.size)
        grid = np.vstack([np.clip(x0, lo, hi), grid])
        J = problem.evaluate(grid)
        k = int(np.argmin(J))
        res = OptimizeResult(
            x=grid[k], fun=float(J[k]), success=True, status=STATUS_OK, message="grid",
            nit=1, nfev=grid.shape[0], method="grid",
        )  # fmt: skip
        return self.override(res) if self.override else res


def _planner(config=None, minimizer=None, seed=0):
    p = ScdSapfPlanner(config or ScdSapfConfig(), minimizer or GridMinimizer())
    p.reset(rng=np.random.default_rng(seed))
    return p


INFO_KEYS = {
    "mode", "risk", "risk_radius", "gains", "speed", "J", "nfev", "nit", "status",
    "solver_failures", "solver_consecutive_failures",
}  # fmt: skip


def test_planner_satisfies_the_protocol():
    assert isinstance(_planner(), Planner)
    assert _planner().name == "scd-sapf"


def test_no_risk_follows_the_attraction_at_cruise_speed():
    mini = GridMinimizer()
    p = _planner(minimizer=mini)
    cmd = p.plan(_obs(AUV, FAR, target=((3.0, 4.0), (0.0, 0.0))))
    assert cmd.psi_c == pytest.approx(math.atan2(4.0, 3.0))
    assert cmd.v_c == VehicleParams().cruise_speed
    assert set(cmd.info) == INFO_KEYS
    assert cmd.info["mode"] == MODE_CRUISE and cmd.info["nfev"] == 0 and not mini.calls
    np.testing.assert_array_equal(cmd.info["risk"], [0.0])
    assert math.isnan(cmd.info["J"])


def test_risk_builds_and_solves_the_problem_with_the_given_budget_and_rng():
    mini = GridMinimizer()
    cfg = ScdSapfConfig(max_evals=500)
    p = _planner(cfg, mini, seed=3)
    cmd = p.plan(_obs(AUV, HEAD_ON))
    (call,) = mini.calls
    assert call["budget"] == Budget(max_evals=500)
    assert call["rng"] is p._rng
    prob = call["problem"]
    lo, hi = prob.bounds
    np.testing.assert_array_equal(lo, [0.0, 0.1])
    np.testing.assert_array_equal(hi, [20.0, 2.0])
    np.testing.assert_array_equal(call["x0"], prob.start())
    assert cmd.info["mode"] == MODE_AVOID
    np.testing.assert_array_equal(cmd.info["risk"], [1.0])
    assert cmd.info["nfev"] == 82 and cmd.info["status"] == STATUS_OK
    x = p._x_prev
    assert (cmd.psi_c, cmd.v_c) == pytest.approx(prob.command(x))
    assert cmd.info["gains"][0] == x[0] and cmd.info["J"] == pytest.approx(
        prob.evaluate(x[None])[0]
    )


#: Speed bounded below by the cruise speed: the only way to avoid is to turn.
NO_SLOWING = ScdSapfConfig(decision=DecisionConfig(v_min=1.0))


def test_collinear_head_on_turns_to_starboard():
    cmd = _planner(NO_SLOWING).plan(_obs(AUV, HEAD_ON))
    assert cmd.info["mode"] == MODE_AVOID
    assert cmd.psi_c < math.pi / 2 - 0.1  # heading north, starboard is toward +x
    port_cfg = NO_SLOWING.model_copy(update={"scd": ScdConfig(tie_break="port")})
    port = _planner(port_cfg).plan(_obs(AUV, HEAD_ON))
    assert port.psi_c > math.pi / 2 + 0.1


def test_slowing_down_is_an_avoidance_option():
    # Without the approach term the cheapest way to keep out of the zones over the horizon is
    # to slow down (no heading or field-of-view cost): the optimiser may change speed (Sec. 4.3).
    cfg = ScdSapfConfig(cost=CostConfig(weights=Weights(approach=0.0)))
    cmd = _planner(cfg).plan(_obs(AUV, HEAD_ON))
    assert cmd.info["mode"] == MODE_AVOID and cmd.v_c < 0.5


def test_the_approach_term_turns_away_from_an_obstacle_that_keeps_coming():
    # Stopping in front of a head-on obstacle keeps it out of the 2.5 s horizon, but it keeps
    # coming: past the horizon its closest approach is a hit. With the approach term (default)
    # the planner turns away instead of waiting for it.
    cmd = _planner().plan(_obs(AUV, HEAD_ON))
    assert cmd.info["mode"] == MODE_AVOID and cmd.v_c > 0.5
    assert abs(cmd.psi_c - AUV.psi) > 0.5


def test_risk_radius_is_reported_per_obstacle():
    track = FakeTrack([[0.0, 4.0], [40.0, 0.0]], [[0.0, -0.4], [0.0, 0.0]], var=0.04)
    cfg = ScdSapfConfig(scd=ScdConfig(risk_radius=RiskRadiusConfig(variant="sqrt", sqrt_scale=2)))
    cmd = _planner(cfg).plan(_obs(AUV, track, radii=np.array([1.0, 0.5])))
    np.testing.assert_allclose(
        cmd.info["risk_radius"], [2.0 + 2 * 0.2 * math.sqrt(2), 1.5 + 2 * 0.2 * math.sqrt(2)]
    )
    np.testing.assert_array_equal(cmd.info["risk"], [1.0, 0.0])
    assert cmd.info["gains"].shape == (2,)


def test_failed_solve_falls_back_and_is_counted():
    def fail(res):
        return OptimizeResult(
            x=res.x, fun=res.fun, success=False, status=STATUS_FAILED, message="no",
            nit=1, nfev=3,
        )  # fmt: skip

    p = _planner(minimizer=GridMinimizer(result_override=fail))
    obs = _obs(AUV, HEAD_ON)
    c1, c2 = p.plan(obs), p.plan(obs)
    for c in (c1, c2):
        assert c.info["mode"] == MODE_FALLBACK
        assert c.psi_c == pytest.approx(math.pi / 2)  # the attraction: target straight ahead
        assert c.v_c == pytest.approx(0.5 * VehicleParams().cruise_speed)
        assert c.info["status"] == STATUS_FAILED
    assert (c2.info["solver_failures"], c2.info["solver_consecutive_failures"]) == (2, 2)
    p.minimizer = GridMinimizer()
    c3 = p.plan(obs)
    assert c3.info["mode"] == MODE_AVOID
    assert (c3.info["solver_failures"], c3.info["solver_consecutive_failures"]) == (2, 0)


def test_non_finite_solution_falls_back_to_hold():
    def nan(res):
        return OptimizeResult(
            x=np.full_like(res.x, np.nan), fun=res.fun, success=True, status=STATUS_OK,
            message="", nit=1, nfev=1,
        )  # fmt: skip

    cfg = ScdSapfConfig(fallback="hold")
    auv = VehicleState(x=0.0, y=0.0, psi=1.4, v=0.7)
    cmd = _planner(cfg, GridMinimizer(result_override=nan)).plan(_obs(auv, HEAD_ON))
    assert cmd.info["mode"] == MODE_FALLBACK and (cmd.psi_c, cmd.v_c) == (1.4, 0.7)


def test_warm_start_uses_the_previous_solution():
    mini = GridMinimizer()
    p = _planner(minimizer=mini)
    obs = _obs(AUV, HEAD_ON)
    p.plan(obs)
    first = p._x_prev.copy()
    p.plan(obs)
    np.testing.assert_array_equal(mini.calls[1]["x0"], first)
    cold = _planner(ScdSapfConfig(warm_start=False), mini)
    cold.plan(obs)
    cold.plan(obs)
    np.testing.assert_array_equal(mini.calls[3]["x0"], mini.calls[3]["problem"].start())


def test_sequence_warm_start_shifts_the_commands_and_wraps_headings():
    mini = GridMinimizer(points=2)
    cfg = ScdSapfConfig(n_steps=3, decision=DecisionConfig(kind="sequence"))
    p = _planner(cfg, mini)
    obs = _obs(AUV, FakeTrack([[0.0, 3.0]], [[0.0, -0.4]]))
    p.plan(obs)
    prev = p._x_prev.copy()
    p.plan(obs)
    x0 = mini.calls[1]["x0"]
    expect = np.concatenate([prev[2:], prev[-2:]])
    wrapped = np.arctan2(np.sin(expect[0::2] - AUV.psi), np.cos(expect[0::2] - AUV.psi))
    np.testing.assert_allclose(x0[0::2], AUV.psi + wrapped)
    np.testing.assert_array_equal(x0[1::2], expect[1::2])


def test_fov_clamp_keeps_the_target_in_view():
    fov = math.radians(60)
    params = VehicleParams(max_yaw_rate=2.0, fov=fov)
    obs = _obs(AUV, HEAD_ON, params=params)
    free = _planner(NO_SLOWING).plan(obs)
    clamped = _planner(NO_SLOWING.model_copy(update={"fov_clamp": True})).plan(obs)
    assert abs(free.psi_c - math.pi / 2) > fov / 2  # the unclamped avoidance leaves the window
    assert abs(clamped.psi_c - math.pi / 2) <= fov / 2 + 1e-12


def test_literal_radius_reads_the_full_state_covariance():
    cfg = ScdSapfConfig(scd=ScdConfig(risk_radius=RiskRadiusConfig(variant="literal")))
    track = FakeTrack([[0.0, 4.0]], [[0.0, -0.4]], var=0.5)
    cmd = _planner(cfg).plan(_obs(AUV, track))
    assert cmd.info["risk_radius"][0] == pytest.approx(2 * 0.5 + 2 * 0.1)
    no_full = FakeTrack([[0.0, 4.0]], [[0.0, -0.4]], full=False)
    with pytest.raises(ValueError, match="full_cov"):
        _planner(cfg).plan(_obs(AUV, no_full))


def test_no_obstacles():
    empty = FakeTrack(np.zeros((0, 2)), np.zeros((0, 2)))
    cmd = _planner().plan(_obs(AUV, empty))
    assert cmd.info["mode"] == MODE_CRUISE and cmd.info["risk"].shape == (0,)


def test_plan_before_reset_and_bad_arguments():
    p = ScdSapfPlanner(ScdSapfConfig(), GridMinimizer())
    with pytest.raises(RuntimeError, match="reset"):
        p.plan(_obs(AUV, FAR))
    with pytest.raises(ValueError, match="rng"):
        p.reset(rng=0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="minimizer"):
        ScdSapfPlanner(ScdSapfConfig(), None)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="n_step"):
        ScdSapfConfig(n_step=5)  # type: ignore[call-arg]
    with pytest.raises(ValueError, match="max_evals"):
        ScdSapfConfig(max_evals=0)


def test_paper_cost_preset_is_accepted():
    cmd = _planner(ScdSapfConfig(cost=cost_preset("paper"))).plan(_obs(AUV, HEAD_ON))
    assert cmd.info["mode"] == MODE_AVOID and np.isfinite(cmd.psi_c)


# --- with the project's simulated annealing (solvers is written concurrently) ---------------


def _sa():
    solvers = pytest.importorskip("solvers")
    return solvers.get_minimizer("sa", {})


def test_with_sa_the_collinear_case_turns_to_starboard_reproducibly():
    sa = _sa()
    obs = _obs(AUV, HEAD_ON)
    a = _planner(minimizer=sa, seed=5).plan(obs)
    b = _planner(minimizer=sa, seed=5).plan(obs)
    assert a.info["mode"] == MODE_AVOID and a.info["nfev"] <= 1760
    assert (a.psi_c, a.v_c) == (b.psi_c, b.v_c)
    assert a.psi_c < math.pi / 2


def test_closed_loop_paper_scenario_2_passes_to_starboard():
    from toolkit.scenarios import make
    from toolkit.simulation import run_episode

    ep = run_episode(make("paper-s2"), ScdSapfPlanner(ScdSapfConfig(), _sa()), seed=0)
    assert ep.metrics.success and not ep.metrics.collision
    x, y = np.array(ep.rows["auv_x"]), np.array(ep.rows["auv_y"])
    passing = (y > 12.0) & (y < 20.0)  # where the AUV meets the obstacle (it starts at y = 20)
    assert np.all(x[passing] > 0.0)


def test_avoid_speed_factor_sets_the_speed_ceiling_of_the_problem():
    for factor, ceiling in ((None, 2.0), (1.0, 1.0), (1.5, 1.5), (5.0, 2.0)):
        mini = GridMinimizer(points=3)
        _planner(ScdSapfConfig(avoid_speed_factor=factor), mini).plan(_obs(AUV, HEAD_ON))
        (call,) = mini.calls
        assert call["problem"].bounds[1][-1] == ceiling, factor
        assert call["problem"].context.params.max_speed == ceiling


def test_closed_loop_scenario_4_at_the_derived_speed_passes_without_sprinting():
    # The AUV speed the paper's own TAPF time implies (19 / (V - 0.5) = 50.154 s): with the
    # old speed weight SCD-SAPF sprinted to max_speed and was hit (clearance -0.001 m).
    from toolkit.scenarios import make
    from toolkit.simulation import run_episode

    spec = make("paper-s4", {"auv.cruise_speed": 0.88, "auv.speed": 0.88})
    ep = run_episode(spec, ScdSapfPlanner(ScdSapfConfig(), _sa()), seed=0)
    assert ep.metrics.success and ep.metrics.min_clearance_m > 0.5
    assert max(ep.rows["auv_speed"]) <= 0.88 + 0.01  # slows down, never speeds up


def test_closed_loop_scenario_4_at_the_file_speed_passes_behind_instead_of_racing():
    # At 1.0 m/s the race with the accelerating crosser is decided after the 2.5 s horizon:
    # without the approach term SCD-SAPF sprinted (2 m/s) and, with the heading weight at 0.35,
    # lost it by 1.2 cm. The approach term sees the closest approach past the horizon.
    from toolkit.scenarios import make
    from toolkit.simulation import run_episode

    ep = run_episode(make("paper-s4"), ScdSapfPlanner(ScdSapfConfig(), _sa()), seed=0)
    assert ep.metrics.success and ep.metrics.min_clearance_m > 0.5
    assert max(ep.rows["auv_speed"]) <= 1.0 + 0.01

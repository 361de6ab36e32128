"""The local solvers' start (solvers._start) and the Eq. (19) escape it draws on.

In paper scenario 2 the AUV, the obstacle and the target are collinear: the cost is symmetric
about the line and the no-avoidance start is a local minimum. The escape turns the heading to
the side Eq. (19) picks (starboard on the line), so every solver passes the obstacle.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import solvers
from solvers._start import CANDIDATES, local_start
from solvers.testing import scenario_problem
from studies.episodes import simulate
from toolkit.cost.parameterisation import ESCAPE_MAX_TURN, escape_gains
from toolkit.optim import Budget

KINDS = ["potential-field", "direct", "sequence"]


def collinear(kind: str = "potential-field", **decision):
    """Paper scenario 2 at t = 10 s: the obstacle dead ahead, flagged."""
    p = scenario_problem("paper-s2", t=10.0, kind=kind, decision=decision or None)
    assert p.context.flagged.all()
    return p


def j(problem, x) -> float:
    return float(problem.evaluate(np.asarray(x, dtype=float)[None])[0])


@pytest.mark.parametrize("kind", KINDS)
def test_escape_on_the_line_turns_to_starboard(kind: str) -> None:
    p = collinear(kind)
    psi0 = p.context.psi0  # heading pi/2, straight at the obstacle and the target
    assert p.command(p.start())[0] == pytest.approx(psi0, abs=1e-12)
    psi_e, v_e = p.command(p.escape(p.start()))
    assert psi_e < psi0 - 0.1  # starboard of a heading along +y is toward +x: smaller psi
    assert v_e == p.command(p.start())[1]  # the speed is kept


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_escape_turns_away_from_an_off_line_obstacle(side: float) -> None:
    from toolkit.vehicle import VehicleState

    auv = VehicleState(x=side * 0.6, y=10.0, psi=math.pi / 2, v=1.0)
    p = scenario_problem("paper-s2", t=10.0, auv=auv)
    if not p.context.flagged.any():
        pytest.skip("not flagged at this offset")
    psi_e = p.command(p.escape(p.start()))[0]
    # the obstacle (x = 0) is to port when the AUV is at x > 0: turn to starboard, and back
    assert (psi_e - math.pi / 2) * side < 0.0


def test_escape_gain_passes_the_zone_tangentially() -> None:
    p = collinear()
    ctx = p.context
    k = escape_gains(ctx)
    f = ctx.f_att[0] + k @ ctx.f_rep
    a = ctx.f_att[0]
    turn = math.atan2(abs(a[0] * f[1] - a[1] * f[0]), float(a @ f))
    want = min(float(np.arcsin(np.minimum(ctx.radius / ctx.d1, 1.0)).max()), ESCAPE_MAX_TURN)
    assert turn == pytest.approx(want, rel=1e-9)


def test_escape_is_clipped_into_the_bounds_and_checks_its_argument() -> None:
    p = collinear(k_max=1e-6)
    lo, hi = p.bounds
    e = p.escape(p.start())
    assert np.all((e >= lo) & (e <= hi)) and e[0] == hi[0]
    with pytest.raises(ValueError, match="escape: x must have shape"):
        p.escape(np.zeros(5))


@pytest.mark.parametrize("kind", KINDS)
def test_brake_sets_every_speed_to_its_lower_bound(kind: str) -> None:
    p = collinear(kind)
    lo, _ = p.bounds
    x = p.escape(p.start())
    b = p.brake(x)
    psi_x, _ = p.command(x)
    psi_b, v_b = p.command(b)
    assert v_b == lo[-1] and psi_b == psi_x  # slowest speed, same heading
    assert np.count_nonzero(b != x) == (p.context.n if kind == "sequence" else 1)
    with pytest.raises(ValueError, match="brake: x must have shape"):
        p.brake(np.zeros(7))


def test_no_flagged_obstacle_leaves_the_start_alone() -> None:
    p = scenario_problem("paper-s2", t=0.0)
    if p.context.flagged.any():
        pytest.skip("flagged at t = 0")
    assert np.array_equal(p.escape(p.start()), p.start())
    assert local_start(p, p.start()).rows == 0


def fan(problem) -> list[np.ndarray]:
    """The sequence fan, restated: constant headings psi0 +- 15..90 deg at V0 and V_max."""
    ctx, (lo, hi) = problem.context, problem.bounds
    return [
        np.clip(np.tile([ctx.psi0 + side * math.radians(deg), v], ctx.n), lo, hi)
        for deg in range(15, 91, 15)
        for side in (-1.0, 1.0)
        for v in (ctx.v0, hi[1])
    ]


@pytest.mark.parametrize("kind", KINDS)
def test_local_start_is_the_best_candidate_and_counts_its_rows(kind: str) -> None:
    p = collinear(kind)
    x0 = p.start()
    s = local_start(p, x0)
    cands = [x0, p.escape(x0), p.start(), p.escape(p.start())]
    cands += [p.brake(cands[1]), p.brake(cands[3])]
    extra = fan(p) if kind == "sequence" else []
    assert s.rows == len({c.tobytes() for c in cands}) + len(extra)
    assert s.f == j(p, s.x) == min(j(p, c) for c in cands + extra)
    if s.index < 6:
        assert np.array_equal(s.x, cands[s.index])
    else:
        assert any(np.array_equal(s.x, c) for c in extra)
        assert s.turn < 0.0  # the collinear tie keeps the escape's side: starboard
    assert s.name == CANDIDATES[s.index]
    assert s.f <= j(p, x0)


def test_the_fan_only_replaces_a_strictly_worse_choice_and_is_cut_first() -> None:
    p = collinear("sequence")
    best = solvers.minimize(p, p.start(), method="mpc").x
    s = local_start(p, best)  # a solved plan beats every constant sequence
    assert s.index == 0 and np.array_equal(s.x, best)
    e = p.escape(p.start())
    n_old = len({c.tobytes() for c in (p.start(), e, p.brake(e))})  # distinct rows of 1-6
    cut = local_start(p, p.start(), max_rows=n_old)
    assert cut.rows == n_old and cut.index < 6


def test_local_start_keeps_a_better_warm_start_and_respects_max_rows() -> None:
    p = collinear()
    best = solvers.minimize(p, p.start(), method="sa", rng=0).x
    s = local_start(p, best)
    assert s.index == 0 and np.array_equal(s.x, best)
    for cap in (0, 1):  # fewer than two rows: x0, unevaluated
        t = local_start(p, p.start(), max_rows=cap)
        assert (t.rows, t.f, t.index) == (0, None, 0) and np.array_equal(t.x, p.start())
    # A tight cap evaluates the first candidates in order: x0 and its escape.
    two = local_start(p, p.start(), max_rows=2)
    assert two.rows == 2 and two.f == min(j(p, p.start()), j(p, p.escape(p.start())))


def test_local_start_leaves_other_problems_alone() -> None:
    from problems import ShiftedSphere

    x0 = np.zeros(4)
    s = local_start(ShiftedSphere(), x0)
    assert s.x is x0 and s.rows == 0 and s.f is None


def test_the_start_rule_follows_the_advertised_capability_not_the_methods() -> None:
    # The rule is part of the typed contract (toolkit.optim.StartsProblem, capability
    # "starts"): a problem that has escape/brake/start but does not advertise "starts" keeps
    # its warm start; the stock problem advertises it and satisfies the protocol.
    from toolkit.optim import StartsProblem

    p = collinear()
    assert "starts" in p.capabilities and isinstance(p, StartsProblem)
    assert p.decision_kind == "potential-field"

    class Unadvertised:
        capabilities = p.capabilities - {"starts"}

        def __getattr__(self, name: str):
            return getattr(p, name)

    x0 = p.start()
    s = local_start(Unadvertised(), x0)  # type: ignore[arg-type]
    assert s.x is x0 and s.rows == 0
    assert local_start(p, x0).rows > 0


@pytest.mark.parametrize("method", ["gradient", "mpc", "qp"])
def test_local_solvers_leave_the_symmetric_point(method: str) -> None:
    p = collinear()
    x0 = p.start()
    res = solvers.minimize(p, x0, method=method)
    assert res.success and res.fun < j(p, x0)
    assert p.command(res.x)[0] < p.context.psi0  # starboard
    assert res.extra["start"] in CANDIDATES


@pytest.mark.parametrize("method", ["gradient", "mpc", "qp"])
@pytest.mark.parametrize("max_evals", [1, 2, 3, 4, 6, 9])
def test_start_rows_stay_inside_the_evaluation_budget(method: str, max_evals: int) -> None:
    from solvers.testing import CountingProblem

    p = CountingProblem(collinear())
    res = solvers.minimize(p, p.start(), method=method, budget=Budget(max_evals=max_evals))
    assert res.nfev <= max_evals and not p.bad
    if method == "gradient":  # nfev also counts its gradient evaluations (not evaluate rows)
        assert p.rows <= res.nfev
    else:
        assert p.rows == res.nfev


@pytest.mark.parametrize(
    "solver",
    ["sa", pytest.param("dual-annealing", marks=pytest.mark.slow), "gradient", "mpc", "qp"],
)
def test_every_solver_passes_paper_scenario_2_to_starboard(solver: str) -> None:
    ep, metrics = simulate("paper-s2", planner="scd-sapf", solver=solver)
    assert metrics["success"] and not metrics["collision"], metrics
    x, y = np.array(ep.rows["auv_x"]), np.array(ep.rows["auv_y"])
    passing = (y > 12.0) & (y < 20.0)  # where the AUV meets the obstacle (it starts at y = 20)
    assert passing.any() and np.all(x[passing] > 0.0)


@pytest.mark.parametrize("solver", ["gradient", "mpc", "qp"])
def test_local_solvers_let_the_accelerating_obstacle_of_scenario_4_pass(solver: str) -> None:
    """Under the primary reading (0.879 m/s) gradient and mpc used to race the obstacle of
    scenario 4 at full speed from the current-speed start and were run over (-0.81 m); the
    braking escape lets them find the basin the SA finds."""
    from studies.reproduce.readings import primary_reading

    r = primary_reading()
    _, m = simulate(
        "paper-s4",
        planner="scd-sapf",
        solver=solver,
        planner_params=r.planner_params("scd-sapf"),
        scenario_overrides=r.scenario_overrides("paper-s4"),
        tracker={"model": "imm-igauss"},
    )
    assert m["success"] and m["min_clearance_m"] > 0.5, m

"""The ``mpc`` solver: every method and risk mode on scenario problems, budgets, failures.

The contract suite (``test_solvers_contract.py``) runs ``mpc`` on avoidance problems like every
other solver; here the MPC's own methods, risk modes, budgets and failures.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import solvers
from solvers._start import local_start
from solvers.testing import CountingProblem, scenario_problem, with_nan_data
from toolkit.cost import AvoidanceProblem
from toolkit.optim import STATUS_BUDGET, STATUS_FAILED, STATUS_OK, Budget

METHODS = ["sqp", "rti", "ipopt", "sqpmethod"]
CASES = {
    "s1-sequence": ("paper-s1", 12.0, "sequence"),
    "s4-sequence": ("paper-s4", 5.0, "sequence"),
    "s4-sequence-early": ("paper-s4", 4.0, "sequence"),
    "s2-sequence": ("paper-s2", 11.0, "sequence"),
    "s1-sequence-early": ("paper-s1", 9.0, "sequence"),
    "s3-sequence": ("paper-s3", 8.0, "sequence"),
    "s1-potential-field": ("paper-s1", 12.0, "potential-field"),
}


def case(name: str):
    sid, t, kind = CASES[name]
    return scenario_problem(sid, t=t, n_steps=5, kind=kind)


def j(problem, x) -> float:
    return float(problem.evaluate(np.asarray(x, dtype=float)[None])[0])


@pytest.mark.parametrize("name", ["s1-sequence", "s4-sequence", "s1-potential-field"])
@pytest.mark.parametrize("method", METHODS)
def test_result_is_usable_true_cost_and_no_worse_than_x0(method: str, name: str) -> None:
    prob = case(name)
    x0 = prob.start()
    res = solvers.minimize(prob, x0, method="mpc", options={"method": method})
    lo, hi = prob.bounds
    assert res.status in (STATUS_OK, STATUS_BUDGET, STATUS_FAILED) and res.message
    assert np.all((res.x >= lo) & (res.x <= hi))
    assert res.fun == pytest.approx(j(prob, res.x), rel=1e-13)
    assert res.fun <= j(prob, x0)
    # two final rows (x and its start), after the rows that chose the start (solvers._start)
    assert res.nfev == 2 + local_start(prob, x0).rows
    assert isinstance(res.extra["nlp_evals"], int)
    if method != "sqpmethod":  # sqpmethod is allowed to stop early (module docstring)
        assert res.success


@pytest.mark.parametrize(
    "name", ["s1-sequence", "s4-sequence-early", "s2-sequence", "s1-potential-field"]
)
def test_own_sqp_and_ipopt_find_the_same_local_minimum(name: str) -> None:
    prob = case(name)
    a = solvers.minimize(prob, prob.start(), method="mpc", options={"method": "sqp"})
    b = solvers.minimize(prob, prob.start(), method="mpc", options={"method": "ipopt"})
    assert a.status == STATUS_OK and b.status == STATUS_OK
    if name == "s2-sequence":
        # Scenario 2 is collinear: the sequence's escape has two mirror local minima (a first
        # turn to port or to starboard) within 5e-5 of each other, and the two methods need
        # not pick the same one; each is a minimum, within 1e-4 of the other.
        assert a.extra["fun_smooth"] == pytest.approx(b.extra["fun_smooth"], rel=1e-4)
    else:
        assert a.extra["fun_smooth"] == pytest.approx(b.extra["fun_smooth"], rel=1e-6)
    assert a.fun < j(prob, prob.start())


def test_real_time_iteration_is_one_step() -> None:
    prob = case("s4-sequence")
    res = solvers.minimize(prob, prob.start(), method="mpc", options={"method": "rti"})
    assert res.nit == 1 and res.status == STATUS_OK
    assert res.extra["nlp_evals"] >= 2  # one Hessian, at least one line-search value
    assert res.fun < j(prob, prob.start())


# (s3-sequence at t = 8 s left this list with the approach term: IPOPT stops at its iteration
# cap with the zones violated by 3e-5 m, which the solver reports as a failure, as it should.)
@pytest.mark.parametrize("name", ["s1-sequence-early", "s2-sequence"])
def test_constraint_mode_keeps_every_zone_when_it_succeeds(name: str) -> None:
    prob = case(name)
    res = solvers.minimize(
        prob, prob.start(), method="mpc", options={"method": "ipopt", "risk": "constraint"}
    )
    assert res.success, res.message
    graph, p = prob.compile(), prob.parameters()
    import casadi as ca

    margin = ca.Function("m", [graph.x, graph.p], [ca.vec(graph.margin())])
    assert float(np.max(np.asarray(margin(res.x, p)))) <= 1e-6
    assert res.extra["max_violation"] <= 1e-6


@pytest.mark.parametrize("method", ["ipopt", "sqpmethod"])
def test_infeasible_zones_are_a_reported_failure(method: str) -> None:
    prob = case("s4-sequence")
    ctx = prob.context
    huge = AvoidanceProblem(
        dataclasses.replace(ctx, radius=np.full_like(ctx.radius, 100.0)), prob.cost, prob.decision
    )
    x0 = huge.start()
    res = solvers.minimize(huge, x0, method="mpc", options={"method": method, "risk": "constraint"})
    assert res.status == STATUS_FAILED and not res.success
    assert res.message.startswith(f"mpc ({method})")
    lo, hi = huge.bounds
    assert np.all((res.x >= lo) & (res.x <= hi))


def test_constraints_need_a_method_that_has_them() -> None:
    with pytest.raises(ValueError, match="risk"):
        solvers.get_minimizer("mpc", {"method": "sqp", "risk": "constraint"})
    with pytest.raises(ValueError, match="method"):
        solvers.get_minimizer("mpc", {"method": "newton"})


@pytest.mark.parametrize("method", ["sqp", "ipopt", "sqpmethod"])
def test_iteration_budget(method: str) -> None:
    prob = case("s1-sequence")
    res = solvers.minimize(
        prob, prob.start(), method="mpc", options={"method": method}, budget=Budget(max_iters=1)
    )
    assert res.nit <= 1
    assert res.status in (STATUS_BUDGET, STATUS_OK, STATUS_FAILED)
    if method == "sqp":
        assert res.status == STATUS_BUDGET and "iteration limit" in res.message


@pytest.mark.parametrize("max_evals", [1, 2, 50])
def test_evaluation_budget_counts_evaluate_rows(max_evals: int) -> None:
    counted = CountingProblem(case("s1-sequence"))
    res = solvers.minimize(counted, counted.start(), method="mpc",
                           budget=Budget(max_evals=max_evals))  # fmt: skip
    assert counted.bad == []
    # the start's candidates (solvers._start) only when two final rows still fit after them
    plain = case("s1-sequence")
    start_rows = local_start(plain, plain.start(), max_rows=max_evals - 2).rows
    assert counted.rows == res.nfev == start_rows + min(max_evals, 2)


@pytest.mark.parametrize("field", ["radius", "x0", "target_xn"])
@pytest.mark.parametrize("method", METHODS)
def test_nan_in_the_data_is_a_reported_failure(method: str, field: str) -> None:
    prob = with_nan_data(case("s1-sequence"), field)
    x0 = prob.start()
    res = solvers.minimize(prob, x0, method="mpc", options={"method": method})
    assert res.status == STATUS_FAILED and not res.success and res.message
    assert np.isfinite(res.x).all()


def test_one_build_per_structure() -> None:
    a = scenario_problem("paper-s1", t=12.0, n_steps=5, kind="sequence")
    b = scenario_problem("paper-s1", t=13.0, n_steps=5, kind="sequence")
    m = solvers.get_minimizer("mpc", {"method": "ipopt"})
    m(a, a.start())
    graph = a.compile()
    n_built = len(graph._fns)
    built = solvers.build_counts()
    m(b, b.start())
    assert b.compile() is graph and len(graph._fns) == n_built
    assert solvers.build_counts() == built


def test_not_an_avoidance_problem_is_a_reported_failure() -> None:
    class Plain:
        bounds = (np.zeros(2), np.ones(2))

        def evaluate(self, X):
            return (X**2).sum(axis=1)

    res = solvers.minimize(Plain(), np.full(2, 0.5), method="mpc")
    assert res.status == STATUS_FAILED and "'compiled'" in res.message


def test_episode_records_injected_failures_and_completes() -> None:
    """An iteration limit of 1 with hard risk constraints: failed solves, fallback, no crash."""
    from studies.episodes import simulate

    ep, m = simulate(
        "paper-s4",
        planner="scd-sapf",
        planner_params={"decision": {"kind": "sequence"}},
        solver="mpc",
        solver_options={"method": "ipopt", "risk": "constraint", "max_iter": 1},
    )
    modes = [info["mode"] for info in ep.infos]
    assert m["solver_failures"] >= 1
    assert m["solver_failures"] == modes.count(2)  # MODE_FALLBACK
    assert m["steps"] == len(ep.infos) and m["steps"] > 1
    assert m["captured"] or math.isclose(m["final_time_s"], ep.scenario.t_max)


@pytest.fixture(scope="module")
def bench_steps():
    """The ``mpc-fast-vs-opti`` benchmark's problems (studies/bench/optimisers.py): ten
    closed-loop N = 20 steps of family:multi/seed=0/index=0 from t = 2 s, driven by IPOPT; the
    first is cold (x0 = the no-avoidance start), the others warm (the shifted plan)."""
    from solvers.testing import receding_horizon

    ip = solvers.get_minimizer("mpc", {"method": "ipopt"})
    seq = receding_horizon(
        "family:multi/seed=0/index=0", lambda p, x0: ip(p, x0).x, t0=2.0, count=10, n_steps=20
    )
    return [(p, x0) for p, x0, _ in seq]


def test_cold_step_of_the_benchmark_takes_few_sqp_iterations(bench_steps) -> None:
    """Iterations are the deterministic part of the benchmark's p95 <= 3x median (issue 12):
    the cold step took 57 from the braking escape (the old start rule and trust-region update),
    36 from the sequence fan's best point with the old update, 20 now; warm steps take 5-13."""
    p, x0 = bench_steps[0]
    res = solvers.minimize(p, x0, method="mpc")
    assert res.success and res.extra["start"] == "fan"
    assert res.nit <= 25
    ip = solvers.minimize(p, local_start(p, x0).x, method="mpc", options={"method": "ipopt"})
    assert res.fun <= ip.fun + 1e-3 * max(1.0, abs(ip.fun))  # the benchmark's quality check


def test_benchmark_iterations_p95_is_at_most_three_medians(bench_steps) -> None:
    """The benchmark's p95 <= 3x median in iterations (the times follow them: every iteration
    costs about the same). Before the fan and the radius rule: 4.5 (57 against a median of 8)."""
    nits = [solvers.minimize(p, x0, method="mpc").nit for p, x0 in bench_steps]
    assert np.percentile(nits, 95) <= 3.0 * np.median(nits), nits

"""The ``gradient`` solver on avoidance problems of the paper scenarios.

The generic contract (fields, bounds, budget, determinism, failures) is checked for every
registered solver on ``tests/solvers/problems.py`` by ``test_solvers_contract.py``; here the
avoidance-problem paths: the parametric derivatives, the smooth variant with the true cost in
``fun``, multi-start, exact budgets and failures on corrupted data.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import solvers
from solvers.testing import CountingProblem, scenario_problem, with_nan_data
from toolkit.optim import STATUS_BUDGET, STATUS_FAILED, STATUS_OK, Budget

CASES = [("paper-s1", 12.0, "potential-field"), ("paper-s4", 5.0, "direct"),
         ("paper-s2", 11.0, "sequence")]  # fmt: skip


@pytest.fixture(params=CASES, ids=lambda c: f"{c[0]}-{c[2]}")
def problem(request: pytest.FixtureRequest):
    sid, t, kind = request.param
    return scenario_problem(sid, t=t, n_steps=5, kind=kind)


def test_result_is_the_true_cost_inside_the_bounds_and_no_worse_than_x0(problem) -> None:
    x0 = problem.start()
    res = solvers.minimize(problem, x0, method="gradient")
    lo, hi = problem.bounds
    assert res.success and res.status in (STATUS_OK, STATUS_BUDGET)
    assert np.all((res.x >= lo) & (res.x <= hi))
    # evaluate() of a batch and of one row may differ in the last bit (BLAS blocking)
    assert res.fun == pytest.approx(float(problem.evaluate(res.x[None])[0]), rel=1e-13)
    assert res.fun <= float(problem.evaluate(x0[None])[0])
    assert res.extra["derivatives"] == "parametric"


def test_it_actually_descends(problem) -> None:
    x0 = problem.start()
    res = solvers.minimize(problem, x0, method="gradient")
    assert res.fun < float(problem.evaluate(x0[None])[0]) - 1e-3


@pytest.mark.parametrize("method", ["L-BFGS-B", "SLSQP"])
def test_parametric_and_problem_derivatives_reach_the_same_point(problem, method: str) -> None:
    x0 = problem.start()
    a = solvers.minimize(problem, x0, method="gradient", options={"method": method})
    b = solvers.minimize(
        problem, x0, method="gradient", options={"method": method, "derivatives": "problem"}
    )
    assert b.extra["derivatives"] == "value_and_grad"
    assert a.fun == pytest.approx(b.fun, rel=1e-6, abs=1e-8)


def test_multi_start_is_seeded_and_never_worse_than_x0_alone(problem) -> None:
    x0 = problem.start()
    single = solvers.minimize(problem, x0, method="gradient")
    runs = [
        solvers.minimize(problem, x0, method="gradient", options={"n_starts": 3}, rng=s)
        for s in (1, 1, 2)
    ]
    assert runs[0].x.tobytes() == runs[1].x.tobytes()
    for r in runs:
        assert r.extra["starts_run"] == 4
        assert r.fun <= single.fun + 1e-12


@pytest.mark.parametrize("max_evals", [1, 2, 3, 5, 17, 60])
def test_evaluation_budget_is_exact_on_avoidance_problems(problem, max_evals: int) -> None:
    for derivatives in ("problem", "parametric"):
        counted = CountingProblem(problem)
        res = solvers.minimize(
            counted, problem.start(), method="gradient", options={"derivatives": derivatives},
            budget=Budget(max_evals=max_evals),
        )  # fmt: skip
        assert counted.bad == []
        assert res.nfev <= max_evals
        assert res.status in (STATUS_OK, STATUS_BUDGET) and res.success
        if derivatives == "problem":  # every evaluation is visible to the counter
            assert counted.rows + counted.grad_calls == res.nfev
        else:
            assert 1 <= counted.rows <= res.nfev


def test_iteration_and_time_budgets(problem) -> None:
    res = solvers.minimize(problem, problem.start(), method="gradient",
                           budget=Budget(max_iters=1))  # fmt: skip
    assert res.nit <= 1
    res = solvers.minimize(problem, problem.start(), method="gradient",
                           budget=Budget(max_time_s=1e-6))  # fmt: skip
    assert res.status == STATUS_BUDGET and "max_time_s" in res.message


def test_non_smooth_descent_is_allowed() -> None:
    prob = scenario_problem("paper-s4", t=5.0, n_steps=5, kind="direct")
    res = solvers.minimize(prob, prob.start(), method="gradient", options={"smooth": False})
    assert res.success and math.isfinite(res.fun)


@pytest.mark.parametrize("field", ["radius", "centre_x", "x0"])
def test_nan_in_the_data_is_a_reported_failure(field: str) -> None:
    prob = with_nan_data(scenario_problem("paper-s1", t=12.0, n_steps=5), field)
    x0 = prob.start()
    res = solvers.minimize(prob, x0, method="gradient")
    assert res.status == STATUS_FAILED and not res.success
    assert res.fun == math.inf and "no finite" in res.message
    np.testing.assert_array_equal(res.x, np.clip(x0, *prob.bounds))


def test_bad_options_name_the_option() -> None:
    with pytest.raises(ValueError, match="method"):
        solvers.get_minimizer("gradient", {"method": "BFGS"})
    with pytest.raises(ValueError, match="n_starts"):
        solvers.get_minimizer("gradient", {"n_starts": -1})
    with pytest.raises(ValueError, match="derivatives"):
        solvers.get_minimizer("gradient", {"derivatives": "finite-differences"})


def test_parametric_derivatives_need_a_compiled_problem() -> None:
    class Plain:
        bounds = (np.zeros(2), np.ones(2))

        def evaluate(self, X):
            return (X**2).sum(axis=1)

    class WithGradient(Plain):
        capabilities = frozenset({"gradient"})

        def gradient(self, X):
            return 2.0 * X

    res = solvers.minimize(WithGradient(), np.full(2, 0.5), method="gradient",
                           options={"derivatives": "parametric"})  # fmt: skip
    assert res.status == STATUS_FAILED and "'compiled' capability" in res.message
    assert solvers.minimize(WithGradient(), np.full(2, 0.5), method="gradient").success
    # Without the capability the registry refuses before the solver runs, naming it.
    res = solvers.minimize(Plain(), np.full(2, 0.5), method="gradient")
    assert res.status == STATUS_FAILED and "'gradient'" in res.message
    assert "value_and_grad" in res.message

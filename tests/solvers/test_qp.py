"""The ``qp`` solver: the convex model, OSQP against the same QP in cvxpy, and the solver loop.

The contract suite (``test_solvers_contract.py``) runs ``qp`` on avoidance problems like every
other solver; here the QP's own model, back ends and loop.
"""

from __future__ import annotations

import numpy as np
import pytest

import solvers
from solvers import qp
from solvers._cases import CountingProblem, random_points, scenario_problem, with_nan_data
from toolkit.cost import CostConfig, cost_preset
from toolkit.optim import STATUS_BUDGET, STATUS_FAILED, STATUS_OK, Budget

COSTS = {
    "default": CostConfig(),
    "paper": cost_preset("paper"),
    "mask-step-paper-l": CostConfig(mask="step", clearance="paper", phi="abs"),
}
CASES = [("paper-s1", 12.0), ("paper-s4", 5.0), ("paper-s3", 8.0)]


def linearisation(prob, x, *, changes="l1", trust=0.25, prox=10.0):
    graph, p = prob.compile(), prob.parameters()
    lay = qp._layout(graph, changes)
    lo, hi = prob.bounds
    width = np.where(hi > lo, hi - lo, 1.0)
    dl = np.maximum(lo - x, -trust * width)
    du = np.minimum(hi - x, trust * width)
    return lay, qp.linearise(lay, x, p, dl, du, prox / width**2), p


@pytest.mark.parametrize("changes", ["l1", "quadratic"])
@pytest.mark.parametrize("cost", sorted(COSTS))
@pytest.mark.parametrize(("sid", "t"), CASES)
def test_osqp_and_cvxpy_solve_the_same_qp(sid: str, t: float, cost: str, changes: str) -> None:
    prob = scenario_problem(sid, t=t, n_steps=5, kind="sequence", cost=COSTS[cost])
    rng = np.random.default_rng(0)
    tight = qp.QPOptions(eps=1e-10, polish=True, warm_start=False, max_qp_iter=200000)
    for x in [prob.start(), *random_points(prob, 2, rng)]:
        lay, data, _ = linearisation(prob, x, changes=changes)
        d_osqp, st_o, ok_o, _ = qp.osqp_step(lay, data, tight)
        d_cvx, st_c, ok_c, _ = qp.cvxpy_step(lay, data)
        assert ok_o and ok_c, (st_o, st_c)
        m_o, m_c = qp.model_value(lay, data, d_osqp), qp.model_value(lay, data, d_cvx)
        tol = 1e-7 * max(1.0, abs(m_c))
        assert m_o == pytest.approx(m_c, abs=tol)
        # The model is mu-strongly convex (mu: smallest proximal weight), so two points within
        # tol of the optimal value are within sqrt(2 tol / mu) of each other (x 2, each side).
        mu = float(data.prox_diag.min())
        assert np.abs(d_osqp - d_cvx).max() <= 2 * np.sqrt(2 * tol / mu)
        # The step never increases the model and stays in the trust/bound box.
        assert m_o <= qp.model_value(lay, data, np.zeros(lay.d)) + 1e-9
        assert np.all(d_osqp >= data.dl - 1e-9) and np.all(d_osqp <= data.du + 1e-9)


@pytest.mark.parametrize("cost", sorted(COSTS))
@pytest.mark.parametrize("kind", ["sequence", "potential-field", "direct"])
def test_model_at_the_reference_is_the_true_cost(kind: str, cost: str) -> None:
    prob = scenario_problem("paper-s1", t=12.0, n_steps=5, kind=kind, cost=COSTS[cost])
    graph, p = prob.compile(), prob.parameters()
    lay = qp._layout(graph, "l1")
    X = random_points(prob, 50, np.random.default_rng(1))
    f = prob.evaluate(X)
    got = np.array([qp.exact_model_value(lay, x, p) for x in X])
    np.testing.assert_allclose(got, f, rtol=1e-10)


def test_linearised_clearance_is_the_tangent_half_plane() -> None:
    """The risk rows are first-order exact: the model error is second order in the step."""
    prob = scenario_problem("paper-s4", t=5.0, n_steps=5, kind="sequence")
    x = prob.start()
    lay, data, p = linearisation(prob, x)
    a, b = next((a, b) for name, _, a, b in lay.kinds if name == "risk")
    v = np.random.default_rng(2).standard_normal(lay.d)
    errs = []
    for h in (1e-2, 1e-3):
        E1 = lay.lin(x + h * v, p)[0]
        errs.append(np.abs(E1[a:b] - (data.E[a:b] + h * data.J[a:b] @ v)).max())
    assert errs[1] < errs[0] / 50  # quadratic decay


@pytest.mark.parametrize("backend", ["osqp", "cvxpy"])
@pytest.mark.parametrize(("sid", "t"), CASES)
def test_solver_returns_the_true_cost_and_descends(sid: str, t: float, backend: str) -> None:
    prob = scenario_problem(sid, t=t, n_steps=5, kind="sequence")
    x0 = prob.start()
    res = solvers.minimize(prob, x0, method="qp", options={"backend": backend})
    lo, hi = prob.bounds
    f0 = float(prob.evaluate(x0[None])[0])
    assert res.success and res.status in (STATUS_OK, STATUS_BUDGET)
    assert np.all((res.x >= lo) & (res.x <= hi))
    assert res.fun == pytest.approx(float(prob.evaluate(res.x[None])[0]), rel=1e-13)
    assert res.fun < f0
    assert 1 <= res.nit <= 3 and len(res.extra["qp_iters"]) == res.nit


def test_osqp_and_cvxpy_backends_agree_on_the_whole_solve() -> None:
    prob = scenario_problem("paper-s1", t=12.0, n_steps=5, kind="sequence")
    opts = {"eps": 1e-10, "polish": True, "warm_start": False, "max_qp_iter": 200000}
    a = solvers.minimize(prob, prob.start(), method="qp", options=opts)
    b = solvers.minimize(prob, prob.start(), method="qp", options={**opts, "backend": "cvxpy"})
    assert a.fun == pytest.approx(b.fun, rel=1e-6)
    np.testing.assert_allclose(a.x, b.x, atol=1e-4)


@pytest.mark.parametrize("max_evals", [1, 2, 4, 7, 100])
def test_evaluation_budget_is_exact(max_evals: int) -> None:
    counted = CountingProblem(scenario_problem("paper-s4", t=5.0, n_steps=5, kind="sequence"))
    res = solvers.minimize(counted, counted.start(), method="qp",
                           options={"iterations": 10}, budget=Budget(max_evals=max_evals))  # fmt: skip
    assert counted.bad == []
    assert counted.rows == res.nfev <= max_evals
    assert res.success


def test_iteration_budget_counts_qps() -> None:
    prob = scenario_problem("paper-s4", t=5.0, n_steps=5, kind="sequence")
    res = solvers.minimize(prob, prob.start(), method="qp", options={"iterations": 10},
                           budget=Budget(max_iters=2))  # fmt: skip
    assert res.nit <= 2 and len(res.extra["qp_iters"]) == res.nit


@pytest.mark.parametrize("field", ["radius", "centre_y", "v0"])
def test_nan_in_the_data_is_a_reported_failure(field: str) -> None:
    prob = with_nan_data(scenario_problem("paper-s1", t=12.0, n_steps=5, kind="sequence"), field)
    lo, hi = prob.bounds
    res = solvers.minimize(prob, 0.5 * (lo + hi), method="qp")
    assert res.status == STATUS_FAILED and not res.success and res.message


def test_bad_options_name_the_option() -> None:
    with pytest.raises(ValueError, match="backend"):
        solvers.get_minimizer("qp", {"backend": "gurobi"})
    with pytest.raises(ValueError, match="trust"):
        solvers.get_minimizer("qp", {"trust": 0.0})
    with pytest.raises(ValueError, match="changes"):
        solvers.get_minimizer("qp", {"changes": "huber"})

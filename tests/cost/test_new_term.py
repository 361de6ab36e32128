"""Adding a term is one edit in ``toolkit.cost``: a term defined here reaches every solver.

The ``cruise`` term below (``|V_c1 - V_cruise|``: hold the cruise speed) is registered in
``toolkit.cost.TERMS`` with its weight in a ``Weights`` subclass, and nothing else changes: the
numpy batch, the compiled cost (value, gradient, the MPC's Hessian), the QP's convex model and
the SA's C kernel all carry it, and every registered solver follows it to the cruise speed.
"""

from __future__ import annotations

import numpy as np
import pytest

import solvers
from solvers import _casadi_cost as cc
from solvers import _compiled, mpc, qp
from solvers.testing import random_points, scenario_problem
from toolkit.cost import TERMS, AvoidanceProblem, CostConfig, Term, Weights

WEIGHT = 50.0


class CruiseWeights(Weights):
    cruise: float = WEIGHT


CRUISE = Term(
    "cruise",
    lambda bk, traj, ctx, s: traj.v_c[0] - ctx.params.cruise_speed,
    lambda s: "smooth-abs" if s.smooth else "abs",
)


@pytest.fixture
def cruise(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(TERMS, "cruise", CRUISE)


def _problems() -> tuple[AvoidanceProblem, AvoidanceProblem]:
    base = scenario_problem("paper-s4", t=5.0, n_steps=5, kind="direct")
    with_term = AvoidanceProblem(base.context, CostConfig(weights=CruiseWeights()), base.decision)
    return base, with_term


def test_the_new_term_is_in_every_backend(cruise: None) -> None:
    base, prob = _problems()
    assert "cruise" in prob.terms(prob.start()[None])
    assert prob.structure_key != base.structure_key
    X = random_points(prob, 40, np.random.default_rng(0))
    expected = base.evaluate(X) + WEIGHT * np.abs(X[:, 1] - prob.context.params.cruise_speed)
    np.testing.assert_allclose(prob.evaluate(X), expected, rtol=1e-12)
    compiled, p = prob.compile(), prob.parameters()
    value = cc.FastFunction(compiled.value_function())
    fns = mpc._sqp_functions(compiled, False)
    lay = qp._layout(compiled, "l1")
    assert "cruise" in [pc.name for pc in compiled.pieces()]
    for x, ref in zip(X, expected, strict=True):
        assert value(x, p)[0][0] == pytest.approx(ref, rel=1e-12)
        assert prob.value_and_grad(x)[0] == pytest.approx(ref, rel=1e-12)
        assert fns.hess(x, p)[0] == pytest.approx(ref, rel=1e-12)
        assert qp.exact_model_value(lay, x, p) == pytest.approx(ref, rel=1e-12)
    try:
        kernel = _compiled.compiled_problem(prob).evaluate
    except _compiled.CompileUnavailable:
        return
    np.testing.assert_allclose(kernel(X), expected, rtol=1e-12)


@pytest.mark.parametrize("method", solvers.available())
def test_every_solver_follows_the_new_term(cruise: None, method: str) -> None:
    base, prob = _problems()
    v_cruise = prob.context.params.cruise_speed
    without = solvers.minimize(base, base.start(), method=method, rng=0)
    res = solvers.minimize(prob, prob.start(), method=method, rng=0)
    assert res.success, res.message
    assert res.fun == pytest.approx(float(prob.evaluate(res.x[None])[0]), rel=1e-12)
    assert abs(res.x[1] - v_cruise) < 0.05
    # The term, not the stock cost, sets the speed.
    assert abs(without.x[1] - v_cruise) > abs(res.x[1] - v_cruise) + 0.15

"""The same cost through every backend the optimisers use, on problems of the paper scenarios.

Backends: the numpy batch ``evaluate`` (SA, dual annealing, the final true-cost check of every
solver), the compiled cost ``compile()`` at ``parameters()`` (built once per structure, weights
and data as parameters), its AD path ``value_and_grad``, the ``gradient`` solver's and the
MPC's functions of it (value/gradient, and the MPC's own Hessian function), the QP's
convex-outer/smooth-inner pieces evaluated at the reference point, and the SA's C kernel. Problems are real
planner steps of each paper scenario (constant-velocity obstacle predictions from the
scenario files, ``solvers.testing``), at >= 100 random points each; agreement to 1e-9 relative.
Derivatives: exact gradients against central finite differences of ``evaluate``.
"""

from __future__ import annotations

import zlib
from functools import cache

import numpy as np
import pytest

from solvers import _casadi_cost as cc
from solvers import _compiled, mpc, qp
from solvers.testing import random_points, scenario_problem
from toolkit.cost import AvoidanceProblem, CostConfig, Weights, build_count, cost_preset

SCENARIOS = ["paper-s1", "paper-s2", "paper-s3", "paper-s4", "paper-s5", "paper-s5-noisy"]
#: Planner times (s) with at least one flagged obstacle in each scenario (checked below),
#: and the position variance of the predictions (m^2; scenario 5's obstacle passes 3.7 m from
#: the AUV's initial course, so it is flagged only with a less certain track).
TIMES = {
    "paper-s1": (9.0, 13.0),
    "paper-s2": (10.0, 13.0),
    "paper-s3": (8.0, 30.0),
    "paper-s4": (4.0, 6.0),
    "paper-s5": (11.0, 14.0),
    "paper-s5-noisy": (12.0, 15.0),
}
POS_VAR = {"paper-s5": 0.5, "paper-s5-noisy": 0.5}
COSTS = {
    "default": CostConfig(),
    "paper": cost_preset("paper"),
    "obstacle-step": CostConfig(clearance="obstacle", mask="step", radius="risk"),
    "approach": CostConfig(weights=Weights(approach=5.0), approach_horizon=4.0),
    "paper-l-zone-mask": CostConfig(
        clearance="paper", radius="zone", mask="obstacle", weights=Weights(fov=3.0, goal=2.0)
    ),
}
KINDS = ["potential-field", "direct", "sequence"]
N_POINTS = 100
RTOL = 1e-9


@cache
def problems(scenario: str, kind: str, cost: str) -> tuple:
    return tuple(
        scenario_problem(
            scenario,
            t=t,
            n_steps=5,
            kind=kind,
            cost=COSTS[cost],
            pos_var=POS_VAR.get(scenario, 0.05),
        )
        for t in TIMES[scenario]
    )


def close(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return bool(np.all(np.abs(a - b) <= RTOL * np.maximum(1.0, np.abs(a))))


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_scenario_steps_have_flagged_obstacles(scenario: str) -> None:
    for p in problems(scenario, "potential-field", "default"):
        assert p.context.flagged.any()


def _seed(*parts: str) -> int:
    return zlib.crc32("/".join(parts).encode())


def _kernel(prob: AvoidanceProblem):
    """The SA's compiled C evaluate of ``prob``, or None without a working compiler."""
    try:
        return _compiled.compiled_problem(prob).evaluate
    except _compiled.CompileUnavailable:
        return None


@pytest.mark.parametrize("cost", sorted(COSTS))
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_every_backend_gives_the_same_cost(scenario: str, kind: str, cost: str) -> None:
    rng = np.random.default_rng(_seed(scenario, kind, cost))
    for prob in problems(scenario, kind, cost):
        X = random_points(prob, N_POINTS, rng)
        ref = prob.evaluate(X)
        assert np.isfinite(ref).all()
        compiled, p = prob.compile(), prob.parameters()
        value = cc.FastFunction(compiled.value_function())
        grad = cc.FastFunction(compiled.value_grad_function())
        fns = mpc._sqp_functions(compiled, False)  # the MPC's own value-gradient and Hessian
        lay = qp._layout(compiled, "l1")
        for x, r in zip(X, ref, strict=True):
            assert close(prob.value_and_grad(x)[0], r)
            assert close(value(x, p)[0][0], r)
            assert close(grad(x, p)[0][0], r)
            assert close(fns.fg(x, p)[0][0], r)
            assert close(fns.hess(x, p)[0], r)
            assert close(qp.exact_model_value(lay, x, p), r)
        if cost == "default":  # one kernel per structure: the C compiler is slow
            kernel = _kernel(prob)
            if kernel is not None:
                assert close(kernel(X), ref)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_one_compiled_cost_per_structure_serves_every_step_and_weight(
    scenario: str, kind: str
) -> None:
    """The compiled cost built from one step evaluates the others, with other weights too:
    all data and weights are parameters, no graph is built after the first."""
    steps = [AvoidanceProblem(q.context, q.cost, q.decision)  # fresh: nothing compiled yet
             for q in problems(scenario, kind, "default")]  # fmt: skip
    first, *others = steps
    compiled = first.compile()
    f = cc.FastFunction(compiled.value_function())
    built = build_count()
    rng = np.random.default_rng(1)
    reweighted = [
        AvoidanceProblem(q.context, q.cost.model_copy(update={"weights": w}), q.decision)
        for q in steps
        for w in (Weights(risk=3.0, heading=0.1, speed=2.0, goal=4.0, fov=0.5),
                  Weights(risk=90.0, heading=7.0, speed=0.05, goal=0.05, fov=30.0))
    ]  # fmt: skip
    for prob in [*others, *reweighted]:
        assert prob.compile() is compiled
        X = random_points(prob, 20, rng)
        p = prob.parameters()
        assert close([f(x, p)[0][0] for x in X], prob.evaluate(X))
    assert build_count() == built


@pytest.mark.parametrize("cost", ["default", "paper"])
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_exact_gradients_match_central_differences(scenario: str, kind: str, cost: str) -> None:
    """``value_and_grad`` and the parametric gradient (smooth variant) vs central differences."""
    rng = np.random.default_rng(7)
    for prob in problems(scenario, kind, cost):
        smooth = prob.smooth_variant(True)
        vg = cc.FastFunction(prob.compile().value_grad_function(True))
        p = prob.parameters()
        lo, hi = prob.bounds
        # Keep the FD stencil inside the bounds (the vehicle clips the speed at the bound).
        h = 1e-6
        X = lo + h + (hi - lo - 2 * h) * rng.random((12, prob.dim))
        for x in X:
            f, g = smooth.value_and_grad(x)
            fp, gp = vg(x, p)
            assert close(fp[0], f)
            np.testing.assert_allclose(gp, g, rtol=1e-9, atol=1e-9)
            E = np.eye(prob.dim) * h
            fd = (smooth.evaluate(x + E) - smooth.evaluate(x - E)) / (2 * h)
            np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-5 * max(1.0, abs(f)))

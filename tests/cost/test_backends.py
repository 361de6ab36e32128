"""The same cost on every backend: numpy batch vs compiled cost, and exact vs numerical gradient.

The terms are written once (``toolkit.cost.terms``); these tests prove that the numpy batch
``evaluate`` and the compiled CasADi cost ``compile()`` at ``parameters()`` give the same ``J``
(to 1e-9 relative at >= 100 random points per configuration), and that ``value_and_grad``
(CasADi AD) matches central finite differences of ``evaluate``.
"""

import math

import numpy as np
import pytest

from toolkit.collision import RiskRadiusConfig, ScdConfig, detect
from toolkit.cost import (
    CostConfig,
    DecisionConfig,
    Weights,
    build_count,
    build_problem,
    cost_preset,
)
from toolkit.vehicle import VehicleParams, VehicleState

N_POINTS = 120


def _compiled(prob, X):
    """The compiled cost of ``prob`` at each row of ``X`` (one CasADi map call)."""
    fn = prob.compile().value_function()
    return np.asarray(fn.map(X.shape[0])(X.T, prob.parameters())).reshape(-1)


def _problem(cost, decision, *, seed=0, n=5, m=3, params=None):
    """A random but realistic step: obstacles ahead of the AUV, some of them flagged."""
    rng = np.random.default_rng(seed)
    params = params or VehicleParams(max_yaw_rate=0.6)
    auv = VehicleState(x=0.3, y=-0.2, psi=1.2, v=1.1)
    dt = 0.5
    t = np.arange(n + 1) * dt
    ahead = np.array([math.cos(auv.psi), math.sin(auv.psi)])
    side = np.array([-ahead[1], ahead[0]])
    p0 = auv.position + rng.uniform(1.5, 5.0, (m, 1)) * ahead + rng.uniform(-2, 2, (m, 1)) * side
    vel = rng.normal(scale=0.5, size=(m, 2))
    pos = p0[:, None] + vel[:, None] * t[None, :, None]
    cov = (0.02 + 0.03 * t)[None, :, None, None] * np.eye(2) * rng.uniform(0.5, 2, (m, 1, 1, 1))
    scd = detect(auv, params, dt, pos, cov, np.ones(m), ScdConfig())
    tp = np.array([2.0, 25.0]) + np.array([0.4, 0.3]) * t[:, None]
    return build_problem(scd, auv, params, dt, tp[0], tp, cost, decision)


def _points(prob, rng, k=N_POINTS):
    lo, hi = prob.bounds
    return lo + (hi - lo) * rng.random((k, prob.dim))


CONFIGS = {
    "default": cost_preset("default"),
    "paper": cost_preset("paper"),
    "smooth-default": cost_preset("default").smoothed(),
    "smooth-paper": cost_preset("paper").smoothed(),
    "obstacle-step-mask": CostConfig(clearance="obstacle", mask="step", phi="smooth-hinge"),
    "paper-l-hinge-zone": CostConfig(clearance="paper", radius="zone", mask="obstacle"),
    "all-terms-abs": CostConfig(
        weights=Weights(risk=2, heading=3, speed=4, goal=5, fov=6), phi="abs", change="smooth-abs"
    ),
}
DECISIONS = {
    "potential-field": DecisionConfig(),
    "potential-field-linear-unit": DecisionConfig(attraction="linear", k_att=0.3, repulsion="unit"),
    "direct": DecisionConfig(kind="direct"),
    "sequence": DecisionConfig(kind="sequence"),
}


@pytest.mark.parametrize("decision", list(DECISIONS))
@pytest.mark.parametrize("config", list(CONFIGS))
def test_numpy_and_casadi_give_the_same_objective(config, decision):
    prob = _problem(CONFIGS[config], DECISIONS[decision], seed=len(config) + len(decision))
    assert prob.context.flagged.any()
    X = _points(prob, np.random.default_rng(1))
    j_np = prob.evaluate(X)
    j_ca = _compiled(prob, X)
    assert np.all(np.isfinite(j_np))
    np.testing.assert_allclose(j_ca, j_np, rtol=1e-9, atol=0)


@pytest.mark.parametrize("decision", list(DECISIONS))
@pytest.mark.parametrize("config", ["smooth-default", "smooth-paper", "obstacle-step-mask"])
def test_exact_gradient_matches_central_differences(config, decision):
    prob = _problem(CONFIGS[config], DECISIONS[decision], seed=7)
    rng = np.random.default_rng(2)
    lo, hi = prob.bounds
    h = 1e-6
    for x in _points(prob, rng, k=4):
        x = np.clip(x, lo + 2 * h, hi - 2 * h)
        J, g = prob.value_and_grad(x)
        np.testing.assert_allclose(J, prob.evaluate(x[None])[0], rtol=1e-12)
        E = np.eye(prob.dim) * h
        fd = (prob.evaluate(x + E) - prob.evaluate(x - E)) / (2 * h)
        np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6 * max(1.0, abs(J)))


def test_compiled_cost_is_shared_by_every_problem_of_a_structure():
    """New weights and new data are new parameters, never a new graph."""
    prob = _problem(cost_preset("default"), DecisionConfig())
    compiled = prob.compile()
    assert prob.compile() is compiled
    prob.value_and_grad(prob.start())
    built = build_count()
    heavy = CostConfig(weights=Weights(risk=55.0, heading=0.2, speed=3.0, goal=0.1, fov=1.5))
    other = _problem(heavy, DecisionConfig(), seed=9)
    assert other.structure_key == prob.structure_key
    assert other.compile() is compiled
    X = _points(other, np.random.default_rng(5), k=20)
    np.testing.assert_allclose(_compiled(other, X), other.evaluate(X), rtol=1e-9)
    assert not np.allclose(other.evaluate(X), _problem(cost_preset("default"), DecisionConfig(),
                                                       seed=9).evaluate(X))  # fmt: skip
    other.value_and_grad(other.start())
    assert build_count() == built
    # A term choice is structure: another graph.
    assert _problem(cost_preset("paper"), DecisionConfig()).structure_key != prob.structure_key


@pytest.mark.parametrize("kind", ["potential-field", "direct", "sequence"])
def test_auvs_that_differ_in_speeds_share_one_compiled_cost(kind):
    """A family's encounters differ in the AUV's cruise and top speed: both are parameters of the
    compiled cost (the top speed is the rollout's speed clip), so all share one structure; the
    lags and the yaw-rate limit shape the graph (another structure)."""
    base = VehicleParams(max_yaw_rate=0.6)
    decision = DecisionConfig(kind=kind)
    prob = _problem(cost_preset("default"), decision, params=base)
    compiled = prob.compile()
    built = build_count()
    fast = VehicleParams(max_yaw_rate=0.6, cruise_speed=1.7, max_speed=2.6, fov=2.5)
    other = _problem(cost_preset("default"), decision, params=fast)
    assert other.structure_key == prob.structure_key and other.compile() is compiled
    # Commands above the slower AUV's top speed: the clip differs, and the kernel follows it.
    hi = other.bounds[1]
    X = _points(other, np.random.default_rng(2), k=30)
    assert hi.max() > 2.0 and (X > 2.0).any()
    np.testing.assert_allclose(_compiled(other, X), other.evaluate(X), rtol=1e-9)
    slow = _problem(cost_preset("default"), decision, params=base)
    assert not np.allclose(other.evaluate(X), slow.evaluate(X))
    value = other.value_and_grad(X[0])[0]
    assert value == pytest.approx(float(other.evaluate(X[:1])[0]), rel=1e-12)
    assert build_count() == built
    from solvers import _compiled as kernels

    try:
        kernel = kernels.kernel_for(prob)
    except kernels.CompileUnavailable:
        kernel = None
    if kernel is not None:  # one C kernel, the speed limit in p
        assert kernels.kernel_for(other) is kernel
        np.testing.assert_allclose(
            kernels.compiled_problem(other).evaluate(X), other.evaluate(X), rtol=1e-9
        )
    for lag in ({"tau_v": 2.0}, {"tau_psi": 0.5}, {"max_yaw_rate": 0.4}):
        changed = VehicleParams(**{"max_yaw_rate": 0.6, **lag})
        assert _problem(cost_preset("default"), decision, params=changed).structure_key != (
            prob.structure_key
        )


def test_smooth_variant_shares_the_context_and_switches_the_penalties():
    prob = _problem(cost_preset("default"), DecisionConfig())
    smooth = prob.smooth_variant()
    assert smooth.context is prob.context and smooth.cost.smooth
    assert prob.smooth_variant(False) is prob
    X = _points(prob, np.random.default_rng(3), k=50)
    # softplus with beta = 10 stays within log(2)/10 of the hinge per active term.
    bound = 10 * 15 * math.log(2) / 10 + 1.0 + 10 * math.log(2) / 10 + 0.5
    assert np.all(np.abs(smooth.evaluate(X) - prob.evaluate(X)) <= bound)


def test_value_and_grad_checks_the_shape():
    prob = _problem(cost_preset("default"), DecisionConfig())
    with pytest.raises(ValueError, match="x must have shape"):
        prob.value_and_grad(np.zeros(7))


def test_problem_without_obstacles_has_no_risk_term():
    prob = _problem(cost_preset("default"), DecisionConfig(kind="direct"), m=0)
    X = _points(prob, np.random.default_rng(4), k=10)
    j_ca = _compiled(prob, X)
    np.testing.assert_allclose(j_ca, prob.evaluate(X), rtol=1e-12)
    assert "risk" not in prob.terms(X)


def test_same_cost_on_a_longer_horizon_and_with_substeps():
    params = VehicleParams(max_yaw_rate=0.6)
    for n in (1, 8):
        prob = _problem(cost_preset("default"), DecisionConfig(kind="sequence"), n=n, params=params)
        X = _points(prob, np.random.default_rng(n), k=100)
        j_ca = _compiled(prob, X)
        np.testing.assert_allclose(j_ca, prob.evaluate(X), rtol=1e-9)


def test_risk_radius_variant_reaches_the_cost():
    cfg = ScdConfig(risk_radius=RiskRadiusConfig(variant="trace", safety_margin=2.0))
    auv = VehicleState(x=0.0, y=0.0, psi=0.0, v=1.0)
    pos = np.zeros((1, 6, 2))
    pos[..., 0] = 2.0
    cov = np.zeros((1, 6, 2, 2)) + 0.25 * np.eye(2)
    scd = detect(auv, VehicleParams(), 0.5, pos, cov, np.ones(1), cfg)
    tp = np.zeros((6, 2))
    tp[:, 0] = 20.0
    prob = build_problem(
        scd, auv, VehicleParams(), 0.5, tp[0], tp, CostConfig(radius="risk"), DecisionConfig()
    )
    np.testing.assert_allclose(prob.context.radius, 3.5)  # 1 + 2 + tr(0.25 I)


def test_new_weights_reuse_every_compiled_form_of_the_structure():
    """A tuning trial that changes weights builds nothing: no graph, no solver function, no
    C kernel (``solvers.build_counts``)."""
    import solvers
    from solvers import _compiled

    prob = _problem(cost_preset("default"), DecisionConfig(), seed=11)
    for method in ("sa", "gradient", "mpc", "qp"):
        solvers.minimize(prob, prob.start(), method=method, budget=None, rng=0)
    before = solvers.build_counts()
    for w in (Weights(risk=3.0, fov=1.0), Weights(risk=80.0, heading=4.0, goal=2.0)):
        trial = _problem(CostConfig(weights=w), DecisionConfig(), seed=11)
        assert trial.compile() is prob.compile()
        for method in ("sa", "gradient", "mpc", "qp"):
            res = solvers.minimize(trial, trial.start(), method=method, rng=0)
            assert res.success, res.message
            assert res.fun == pytest.approx(float(trial.evaluate(res.x[None])[0]), rel=1e-12)
    assert solvers.build_counts() == before
    try:
        kernel = _compiled.kernel_for(prob)
    except _compiled.CompileUnavailable:
        return
    assert _compiled.kernel_for(trial) is kernel


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_parameters_are_the_raveled_fields_weights_and_numbers(name):
    # The layout writes each field into its slice of one buffer (no temporaries): the same
    # vector as concatenating the raveled fields, the scalars, the weights and (eps, beta).
    cost = CONFIGS[name]
    for kind in ("potential-field", "direct", "sequence"):
        prob = _problem(cost, DecisionConfig(kind=kind), seed=3)
        lay = prob.compile().layout
        ctx = prob.context
        want = np.concatenate(
            [np.ravel(getattr(ctx, f)) for f, _ in lay.arrays]
            + [np.array([getattr(ctx, f) for f in lay.scalars]
                        + [getattr(ctx.params, f) for f in ("cruise_speed", "max_speed", "fov")]
                        + [getattr(cost.weights, f) for f in lay.weights]
                        + [cost.smooth_eps, cost.softplus_beta], dtype=np.float64)],
            dtype=np.float64,
        )  # fmt: skip
        assert lay.vehicle == tuple(("params", f) for f in ("cruise_speed", "max_speed", "fov"))
        got = lay.pack(ctx, cost)
        assert got.dtype == np.float64 and got.shape == (lay.n_p,)
        assert got.tobytes() == want.tobytes()


def test_the_compiled_cost_is_the_solvers_compiled_form():
    """``toolkit.optim.CompiledForm`` (what solvers use; mypy checks it statically too)."""
    from solvers.testing import scenario_problem
    from toolkit.optim import CompiledForm, StructuredProblem

    prob = scenario_problem("paper-s1", t=12.0, n_steps=5)
    assert isinstance(prob, StructuredProblem)
    assert isinstance(prob.compile(), CompiledForm)

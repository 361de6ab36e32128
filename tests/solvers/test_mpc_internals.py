"""The own SQP's parts: box-QP solvers, the convexification, the stage-structured Hessian.

Each is pinned against an independent computation: the box QP against SciPy's bounded
L-BFGS-B on the same quadratic and its KKT conditions, the convexification against a full
eigendecomposition, the sequence Hessian against ``casadi.hessian`` of the whole cost and
against central differences of the exact gradient.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import minimize

import solvers
from solvers import _casadi_cost as cc
from solvers import mpc as M
from solvers._boxqp import solve_box_qp, solve_box_qp_pdas, solve_box_qp_primal
from solvers._sequence_hessian import sequence_hessian
from solvers.testing import scenario_problem
from toolkit.optim import STATUS_OK


def _random_qp(rng: np.random.Generator, n: int, cond: float):
    q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    w = np.geomspace(1.0, cond, n)
    B = (q * w) @ q.T
    B = 0.5 * (B + B.T)
    g = rng.normal(size=n) * 5.0
    lo = -rng.uniform(0.0, 1.0, n)
    hi = rng.uniform(0.0, 1.0, n)
    lo[rng.random(n) < 0.1] = 0.0  # zero-width sides, as at a bound of the SQP
    hi[rng.random(n) < 0.1] = 0.0
    return g, B, lo, hi


def _kkt_residual(d, g, B, lo, hi) -> float:
    """Projected-gradient norm of the QP at ``d`` (0 exactly at a KKT point)."""
    q = g + B @ d
    return float(np.abs(np.clip(d - q, lo, hi) - d).max())


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("n,cond", [(6, 10.0), (40, 1e4), (25, 1e7)])
def test_box_qp_solvers_agree_with_lbfgsb_and_satisfy_kkt(seed: int, n: int, cond: float):
    rng = np.random.default_rng(seed)
    g, B, lo, hi = _random_qp(rng, n, cond)
    ref = minimize(
        lambda d: (g @ d + 0.5 * d @ B @ d, g + B @ d),
        np.zeros(n),
        jac=True,
        method="L-BFGS-B",
        bounds=list(zip(lo, hi, strict=True)),
        options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 20000},
    )
    f_ref = float(g @ ref.x + 0.5 * ref.x @ B @ ref.x)
    for d, ok in (
        solve_box_qp(g, B, lo, hi)[:2],
        solve_box_qp_primal(g, B, lo, hi)[:2],
    ):
        assert ok
        assert np.all(d >= lo) and np.all(d <= hi)
        f = float(g @ d + 0.5 * d @ B @ d)
        assert f <= f_ref + 1e-9 * max(1.0, abs(f_ref))
        assert _kkt_residual(d, g, B, lo, hi) <= 1e-8 * max(1.0, float(np.abs(g).max()))


def test_pdas_warm_start_changes_iterations_not_the_answer():
    rng = np.random.default_rng(5)
    g, B, lo, hi = _random_qp(rng, 30, 1e3)
    d0, ok0, _ = solve_box_qp_pdas(g, B, lo, hi)
    d1, ok1, it1 = solve_box_qp_pdas(g, B, lo, hi, start=d0)
    assert ok0 and ok1 and it1 <= 1
    np.testing.assert_allclose(d1, d0, rtol=0, atol=1e-12)


def test_pdas_that_does_not_converge_falls_back_to_the_primal_method():
    rng = np.random.default_rng(9)
    g, B, lo, hi = _random_qp(rng, 20, 1e3)
    d_p, ok_p, _ = solve_box_qp_pdas(g, B, lo, hi, max_iter=1)
    assert not ok_p and np.all(d_p >= lo) and np.all(d_p <= hi)  # feasible even unconverged
    d, ok, _ = solve_box_qp(g, B, lo, hi)
    d_ref, ok_ref, _ = solve_box_qp_primal(g, B, lo, hi)
    assert ok and ok_ref
    np.testing.assert_allclose(d, d_ref, rtol=0, atol=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_convexify_equals_floored_eigenvalue_reflection(seed: int):
    rng = np.random.default_rng(seed)
    n = 30
    q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    w = rng.uniform(-3.0, 300.0, n)
    w[:3] = [-2.0, 1e-15, -1e-12] if seed % 2 else [5.0, 6.0, 7.0]
    H = (q * w) @ q.T
    H = 0.5 * (H + H.T)
    B = M._convexify(H)
    floor = M._EIG_FLOOR * max(1.0, float(np.abs(H).max()))
    ww, vv = np.linalg.eigh(H)
    ref = (vv * np.maximum(np.abs(ww), floor)) @ vv.T
    np.testing.assert_allclose(B, ref, rtol=0, atol=1e-10 * float(np.abs(ref).max()))
    assert np.linalg.eigvalsh(B).min() > 0.0
    if np.all(w > 1.0):
        assert B is H  # positive definite: used as is


def _direct_hessian(graph, smooth):
    J = graph.expr(smooth=smooth)
    fn = ca.Function(
        "d", [graph.x, graph.p], [J, ca.densify(ca.gradient(J, graph.x)),
                                   ca.densify(ca.hessian(J, graph.x)[0])],
    )  # fmt: skip
    return M._DirectHessian(cc.FastFunction(fn), graph.dim)


@pytest.mark.parametrize(
    "scenario,t,n,smooth",
    [
        ("paper-s1", 12.0, 5, True),
        ("paper-s4", 4.0, 5, True),
        ("paper-s4", 4.0, 5, False),
        ("family:multi/seed=0/index=0", 2.0, 20, True),
        ("paper-s5-noisy", 6.0, 8, True),
        ("paper-s4-paper-cost", 4.0, 5, True),  # clearance "paper": positions x first command
    ],
)
def test_sequence_hessian_equals_casadi_hessian_of_the_whole_cost(scenario, t, n, smooth):
    cost = "paper" if scenario.endswith("-paper-cost") else None
    scenario = scenario.removesuffix("-paper-cost")
    prob = scenario_problem(scenario, t=t, n_steps=n, kind="sequence", cost=cost)
    graph, p = prob.compile(), prob.parameters()
    seq = sequence_hessian(graph, smooth)
    ref = _direct_hessian(graph, smooth)
    assert seq._folded == (cost is None)  # the paper clearance couples positions and psi_1
    rng = np.random.default_rng(n)
    lo, hi = prob.bounds
    xs = [prob.start()] + [rng.uniform(lo, hi) for _ in range(4)]
    for x in xs:
        f, g, h = seq(x, p)
        fr, gr, hr = ref(x, p)
        # Both assemblies: the stage-folded one (when hess Phi is stage-local) and the generic.
        folded, seq._folded = seq._folded, False
        h_generic = seq(x, p)[2]
        seq._folded = folded
        np.testing.assert_allclose(h_generic, h, rtol=0, atol=1e-12 * max(1.0, np.abs(h).max()))
        assert f == pytest.approx(fr, rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(g, gr, rtol=1e-10, atol=1e-10 * max(1.0, np.abs(gr).max()))
        np.testing.assert_allclose(h, hr, rtol=0, atol=1e-10 * max(1.0, np.abs(hr).max()))
        assert np.array_equal(h, h.T)


def test_sequence_hessian_matches_differences_of_the_gradient():
    prob = scenario_problem("paper-s4", t=4.0, n_steps=5, kind="sequence")
    graph, p = prob.compile(), prob.parameters()
    seq = sequence_hessian(graph, True)
    x = prob.start() + 0.05
    _, _, h = seq(x, p)
    eps = 1e-6
    fd = np.empty_like(h)
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = eps
        fd[:, i] = (seq(x + e, p)[1] - seq(x - e, p)[1]) / (2 * eps)
    np.testing.assert_allclose(h, fd, rtol=0, atol=1e-5 * max(1.0, np.abs(h).max()))


def test_sequence_hessian_refuses_other_decisions():
    prob = scenario_problem("paper-s1", t=12.0, n_steps=5, kind="potential-field")
    with pytest.raises(ValueError, match="sequence"):
        sequence_hessian(prob.compile(), False)


def test_sqp_uses_the_sequence_hessian_for_sequences_only():
    seq = scenario_problem("paper-s1", t=12.0, n_steps=5, kind="sequence")
    pf = scenario_problem("paper-s1", t=12.0, n_steps=5, kind="potential-field")
    assert M._sqp_functions(seq.compile(), True).hessian_form == "sequence"
    direct = scenario_problem("paper-s1", t=12.0, n_steps=5, kind="direct")
    assert M._sqp_functions(pf.compile(), True).hessian_form == "lifted"
    assert M._sqp_functions(direct.compile(), True).hessian_form == "direct"


@pytest.mark.parametrize("smooth", [True, False])
@pytest.mark.parametrize(("sid", "t", "n"), [("paper-s1", 12.0, 5), ("paper-s3", 8.0, 20)])
def test_lifted_hessian_is_casadis_hessian_of_the_cost(sid, t, n, smooth):
    """Through the held commands (potential-field gains): the value, gradient and Hessian of
    ``casadi.hessian`` of the whole cost, to rounding."""
    import casadi as ca

    prob = scenario_problem(sid, t=t, n_steps=n, kind="potential-field")
    graph, p = prob.compile(), prob.parameters()
    lifted = M._lifted_hessian(graph, smooth)
    assert lifted is not None
    J = graph.expr(smooth=smooth)
    ref = ca.Function(
        "ref", [graph.x, graph.p],
        [J, ca.densify(ca.gradient(J, graph.x)), ca.densify(ca.hessian(J, graph.x)[0])],
    )  # fmt: skip
    lo, hi = prob.bounds
    rng = np.random.default_rng(3)
    for x in [prob.start(), *(lo + rng.random((3, lo.size)) * (hi - lo))]:
        f, g, h = lifted(x, p)
        fr, gr, hr = (np.asarray(v, dtype=float) for v in ref(x, p))
        assert np.array_equal(h, h.T)
        scale = max(1.0, np.abs(hr).max())
        np.testing.assert_allclose(f, fr.item(), rtol=1e-14, atol=0)
        np.testing.assert_allclose(g, gr.ravel(), rtol=0, atol=1e-12 * max(1.0, np.abs(gr).max()))
        np.testing.assert_allclose(h, 0.5 * (hr + hr.T), rtol=0, atol=1e-12 * scale)


@pytest.mark.parametrize("hessian", ["exact", "bfgs"])
def test_hessian_options_reach_the_same_minimum(hessian: str):
    prob = scenario_problem("paper-s4", t=4.0, n_steps=5, kind="sequence")
    exact = solvers.minimize(
        prob, prob.start(), method="mpc", options={"method": "sqp", "ftol": 0.0, "tol": 1e-9}
    )
    # Both run to the same tight stop: with the default ftol BFGS stops on a flat stretch
    # 8e-5 above the minimum (the approach term flattens this problem's valley).
    res = solvers.minimize(
        prob, prob.start(), method="mpc",
        options={"method": "sqp", "hessian": hessian, "ftol": 0.0, "tol": 1e-9},
    )  # fmt: skip
    assert exact.extra["fun_smooth"] < float(prob.smooth_variant().evaluate(prob.start()[None])[0])
    assert res.x.shape == exact.x.shape and np.all(np.isfinite(res.x))
    assert res.extra["fun_smooth"] == pytest.approx(exact.extra["fun_smooth"], rel=1e-8)


def test_ftol_stop_is_reported_and_off_when_zero():
    prob = scenario_problem("paper-s4", t=4.0, n_steps=5, kind="sequence")
    loose = solvers.minimize(prob, prob.start(), method="mpc", options={"ftol": 1e-2})
    strict = solvers.minimize(prob, prob.start(), method="mpc", options={"ftol": 0.0})
    assert "ftol" in loose.message and "ftol" not in strict.message
    assert loose.nit <= strict.nit
    with pytest.raises(ValueError, match="ftol"):
        solvers.get_minimizer("mpc", {"ftol": -1.0})
    with pytest.raises(ValueError, match="hessian"):
        solvers.get_minimizer("mpc", {"hessian": "newton"})


class _Quartic:
    """f(x) = -x0^2 + (x1 - 0.3)^2 + 0.1 x0^4: negative curvature near 0 along x0."""

    dim = 2

    @staticmethod
    def value(x):
        return -(x[0] ** 2) + (x[1] - 0.3) ** 2 + 0.1 * x[0] ** 4

    def fg(self, x, p):
        g = np.array([-2 * x[0] + 0.4 * x[0] ** 3, 2 * (x[1] - 0.3)])
        return [np.array([self.value(x)]), g]

    def f(self, x, p):
        return [np.array([self.value(x)])]

    def hess(self, x, p):
        h = np.array([[-2.0 + 1.2 * x[0] ** 2, 0.0], [0.0, 2.0]])
        return self.value(x), self.fg(x, p)[1], h


@pytest.mark.parametrize("upper0", [1.0, 5.0])
def test_sqp_handles_negative_curvature_at_a_bound_and_inside(upper0: float):
    """With x0 <= 1 the negative curvature ends at the active bound (exact Hessian used as is);
    with x0 <= 5 the minimum is interior at x0 = sqrt(5) and the indefinite start needs the
    convexification. Both reach the true minimiser."""
    q = _Quartic()
    fns = M._SqpFunctions(q.hess, q.fg, q.f, 2, "direct")
    lo, hi = np.array([-1.0, -1.0]), np.array([upper0, 1.0])
    x, f, _, status, msg, _ = M._sqp(
        fns, np.zeros(0), np.array([0.1, 0.0]), lo, hi, 200, 1e-10, None, "exact", 0.0
    )
    assert status == STATUS_OK, msg
    x0_star = 1.0 if upper0 == 1.0 else np.sqrt(5.0)
    np.testing.assert_allclose(x, [x0_star, 0.3], atol=1e-7)
    assert f == pytest.approx(q.value(np.array([x0_star, 0.3])), abs=1e-12)


def test_pdas_refuses_a_matrix_that_cannot_be_positive_definite():
    B = np.array([[2.0, 0.0], [0.0, 0.0]])  # a zero diagonal entry: not PD
    g = np.array([1.0, -1.0])
    with np.errstate(all="raise"):  # no division by zero on the way
        d, ok, it = solve_box_qp_pdas(g, B, -np.ones(2), np.ones(2))
    assert not ok and it == 0 and np.array_equal(d, np.zeros(2))


def test_structure_key_and_parameters_read_list_and_scalar_fields_like_arrays():
    import dataclasses

    from toolkit.cost import AvoidanceProblem

    prob = scenario_problem("paper-s1", t=12.0, n_steps=5, kind="sequence")
    ctx = prob.context
    listed = dataclasses.replace(ctx, centre_x=ctx.centre_x.tolist(), x0=np.float64(ctx.x0))
    other = AvoidanceProblem(listed, prob.cost, prob.decision)
    assert other.structure_key == prob.structure_key
    assert other.compile() is prob.compile()
    np.testing.assert_array_equal(other.parameters(), prob.parameters())
    # A different shape is a different structure, not a stale cached layout.
    fewer = scenario_problem("paper-s1", t=12.0, n_steps=4, kind="sequence")
    assert fewer.structure_key != prob.structure_key

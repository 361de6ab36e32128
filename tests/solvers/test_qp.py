"""The ``qp`` solver: the convex model, Clarabel's structured QP and OSQP against the same QP in
cvxpy, the lifted linearisation, and the solver loop.

The contract suite (``test_solvers_contract.py``) runs ``qp`` on avoidance problems like every
other solver; here the QP's own model, back ends and loop.
"""

from __future__ import annotations

import dataclasses
import zlib

import numpy as np
import pytest

import solvers
from solvers import qp
from solvers.testing import CountingProblem, random_points, scenario_problem, with_nan_data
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
    n_capped = 0
    for x in [prob.start(), *random_points(prob, 2, rng)]:
        lay, data, _ = linearisation(prob, x, changes=changes)
        d_osqp, st_o, ok_o, _ = qp.osqp_step(lay, data, tight)
        d_cvx, st_c, ok_c, _ = qp.cvxpy_step(lay, data)
        assert ok_o and ok_c, (st_o, st_c)
        m_o, m_c = qp.model_value(lay, data, d_osqp), qp.model_value(lay, data, d_cvx)
        tol = 1e-7 * max(1.0, abs(m_c))
        assert m_o >= m_c - tol  # nothing beats the optimum
        if st_o != "solved":
            # An iterate stopped by OSQP's iteration cap is still a usable step (the SQP's line
            # search decides), but not an optimum: ADMM does not always converge on these QPs
            # (the default weights' scenario 1 start: 200000 iterations), which is why Clarabel
            # is the default back end.
            assert st_o == "maximum iterations reached"
            n_capped += 1
            continue
        assert m_o == pytest.approx(m_c, abs=tol)
        # The model is mu-strongly convex (mu: smallest proximal weight), so two points within
        # tol of the optimal value are within sqrt(2 tol / mu) of each other (x 2, each side).
        mu = float(data.prox_diag.min())
        assert np.abs(d_osqp - d_cvx).max() <= 2 * np.sqrt(2 * tol / mu)
        # The step never increases the model and stays in the trust/bound box.
        assert m_o <= qp.model_value(lay, data, np.zeros(lay.d)) + 1e-9
        # Within OSQP's primal tolerance (eps = 1e-10, absolute and relative to the bounds).
        feas = 1e-9 + 1e-10 * float(np.abs(np.concatenate([data.dl, data.du])).max())
        assert np.all(d_osqp >= data.dl - 2 * feas) and np.all(d_osqp <= data.du + 2 * feas)
    assert n_capped <= 1  # OSQP converges on the other points


def assert_same_qp_solution(lay, data, dx, ref) -> None:
    """``dx`` solves the model's QP as well as the reference ``ref`` (Clarabel through cvxpy)."""
    m, m_ref = qp.model_value(lay, data, dx), qp.model_value(lay, data, ref)
    tol = 1e-7 * max(1.0, abs(m_ref))
    assert m == pytest.approx(m_ref, abs=tol)
    # mu-strongly convex model (mu: the smallest proximal weight): two points within tol of
    # the optimal value are within sqrt(2 tol / mu) of each other (x 2, each side).
    mu = float(data.prox_diag.min())
    assert np.abs(dx - ref).max() <= 2 * np.sqrt(2 * tol / mu)
    assert np.all(dx >= data.dl - 1e-9) and np.all(dx <= data.du + 1e-9)


@pytest.mark.parametrize("changes", ["l1", "quadratic"])
@pytest.mark.parametrize("cost", sorted(COSTS))
@pytest.mark.parametrize("kind", ["sequence", "potential-field", "direct"])
def test_clarabel_solves_the_reference_qp(kind: str, cost: str, changes: str) -> None:
    """The default back end (structured QP, lifted rows for the gains) against the same QP
    stated from the model in cvxpy, at random points of paper scenarios 1 and 4."""
    o = qp.QPOptions()
    rng = np.random.default_rng(zlib.crc32(f"{kind}/{cost}/{changes}".encode()))
    for sid, t in CASES[:2]:
        prob = scenario_problem(sid, t=t, n_steps=5, kind=kind, cost=COSTS[cost])
        for x in [prob.start(), *random_points(prob, 3, rng)]:
            lay, data, _ = linearisation(prob, x, changes=changes)
            assert (data.G is not None) == (kind == "potential-field" and lay.d > 2)
            dx, st, ok, _ = qp.clarabel_step(lay, data, o)
            ref, st_c, ok_c, _ = qp.cvxpy_step(lay, data)
            assert ok and ok_c, (st, st_c)
            assert_same_qp_solution(lay, data, dx, ref)


@pytest.mark.parametrize(("m", "n"), [(10, 10), (20, 5)])
def test_clarabel_solves_the_reference_qp_of_crowded_steps(m: int, n: int) -> None:
    """Many obstacles (the scaling benchmark's situations): nearly every entry has a kink in
    the trust box."""
    from studies.bench.planner import situation

    planner, _ = situation(m, n, solver="qp")
    prob = planner.last_problem
    lay, data, _ = linearisation(prob, prob.start())
    dx, st, ok, _ = qp.clarabel_step(lay, data, qp.QPOptions())
    ref, st_c, ok_c, _ = qp.cvxpy_step(lay, data)
    assert ok and ok_c, (st, st_c)
    assert_same_qp_solution(lay, data, dx, ref)


def crowded_model(m: int, n: int):
    """The structured model at the start of the scaling benchmark's reference situation
    (potential-field gains: lifted rows), or of a three-obstacle N = 20 sequence (``m = 3``:
    dense rows)."""
    from studies.bench.planner import situation

    if m == 3:
        prob = scenario_problem("family:multi/seed=0/index=0", t=2.0, n_steps=n, kind="sequence")
    else:
        prob = situation(m, n, solver="qp")[0].last_problem
    lay, data, _ = linearisation(prob, prob.start())
    return qp.structured_model(lay, data)[0]


def assert_same_model_minimiser(model, x, ref, mu: float, tol: float = 1e-8) -> None:
    """``x`` minimises the (mu-strongly convex) model as well as ``ref``, to ``tol`` relative."""
    v, v_ref = model.value(x), model.value(ref)
    atol = tol * max(1.0, abs(v_ref))
    assert v == pytest.approx(v_ref, abs=atol)
    assert np.abs(x - ref).max() <= 2 * np.sqrt(2 * atol / mu)


@pytest.mark.parametrize(("m", "n"), [(20, 20), (50, 5), (3, 20)])
def test_working_set_step_is_the_whole_qps_step(m: int, n: int) -> None:
    """Clarabel on the certified working set (solvers._pwl_qp.solve) returns the minimiser of
    the whole QP: the same model value as Clarabel given every slack, with far fewer slacks."""
    from solvers import _pwl_qp

    model = crowded_model(m, n)
    assert model.k > _pwl_qp.WS_MIN_SLACKS
    assert (model.L is None) == (m > 3)
    whole = _pwl_qp.solve(model, working_set=False)
    ws = _pwl_qp.solve(model)
    assert whole.status == ws.status == "Solved" and ws.ok
    assert ws.slacks < model.k / 2 and whole.slacks == model.k
    mu = float(np.diag(model.Q).min())
    assert_same_model_minimiser(model, ws.x, whole.x, mu)
    np.testing.assert_array_equal(_pwl_qp.solve(model).x, ws.x)  # deterministic


def test_restricted_model_is_a_minorant_equal_where_its_channels_lead() -> None:
    from solvers import _pwl_qp

    model = crowded_model(10, 10)
    rng = np.random.default_rng(7)
    keep = rng.random(model.k) < 0.2
    for _ in range(5):
        x = model.dl + (model.du - model.dl) * rng.random(model.dl.size)
        lead = model.channels(x).argmax(axis=1)
        for channel in (lead, rng.integers(0, 3, model.k)):
            # An entry can only be fixed on a channel it has.
            channel = np.where(model.has2 | (channel != 1), channel, 0)
            channel = np.where(model.has3 | (channel != 2), channel, 0)
            sub = model.restricted(keep, channel)
            # restricted() drops the fixed channels' constants: add them back.
            b = np.select([channel == 0, channel == 1], [model.b1, model.b2], 0.0)
            const = float(model.w[~keep] @ b[~keep])
            gap = model.value(x) - (sub.value(x) + const)
            scale = max(1.0, abs(model.value(x)))
            if channel is lead:
                assert gap == pytest.approx(0.0, abs=1e-10 * scale)
            else:
                assert gap >= -1e-10 * scale
    assert _pwl_qp.Model.restricted(model, np.ones(model.k, bool), lead).k == model.k


@pytest.mark.parametrize("how", ["grow", "fall-back", "bad-seed"])
def test_working_set_grows_or_falls_back_to_the_same_step(how: str, monkeypatch) -> None:
    """From an empty seed set the working set grows round by round; past its rounds it hands
    the whole QP to Clarabel; from a poor seed it still certifies the minimiser."""
    from solvers import _pwl_qp

    model = crowded_model(10, 10)
    whole = _pwl_qp.solve(model, working_set=False)
    if how == "grow":
        monkeypatch.setattr(_pwl_qp, "WS_BAND", 0.0)
    elif how == "fall-back":
        monkeypatch.setattr(_pwl_qp, "WS_BAND", 0.0)
        monkeypatch.setattr(_pwl_qp, "WS_MAX_ROUNDS", 1)
    else:
        monkeypatch.setattr(
            _pwl_qp, "smoothed_minimiser", lambda mo: np.clip(0 * mo.c, mo.dl, mo.du)
        )
    res = _pwl_qp.solve(model)
    assert res.ok and res.status == "Solved"
    if how == "grow":
        assert res.rounds > 1 and res.slacks < model.k
    elif how == "fall-back":
        assert res.rounds == 2 and res.slacks == model.k
    assert_same_model_minimiser(model, res.x, whole.x, float(np.diag(model.Q).min()))


@pytest.mark.parametrize("kind", ["potential-field", "direct", "sequence"])
def test_lifted_linearisation_is_the_full_jacobian(kind: str) -> None:
    """``J = G B`` (inner maps through the commands only) at random points, to rounding."""
    prob = scenario_problem("paper-s4", t=5.0, n_steps=5, kind=kind)
    graph, p = prob.compile(), prob.parameters()
    lay = qp._layout(graph, "l1")
    assert (lay.lift is not None) == (kind == "potential-field" and lay.d > 2)
    lo, hi = prob.bounds
    for x in [prob.start(), *random_points(prob, 5, np.random.default_rng(4))]:
        a = qp.linearise(lay, x, p, lo - x, hi - x, np.ones(lay.d))
        b = qp.linearise(lay, x, p, lo - x, hi - x, np.ones(lay.d), lifted=False)
        np.testing.assert_array_equal(a.E, b.E)
        np.testing.assert_allclose(a.J, b.J, rtol=0, atol=1e-11 * max(1.0, np.abs(b.J).max()))


@pytest.mark.parametrize("kind", ["sequence", "potential-field"])
def test_structured_model_is_the_model_up_to_a_constant(kind: str) -> None:
    """Folding the entries without a kink in the box into ``c`` (and fixing coordinates whose
    box is a point) changes the model's value by a constant only."""
    prob = scenario_problem("paper-s1", t=12.0, n_steps=5, kind=kind, cost=COSTS["paper"])
    rng = np.random.default_rng(5)
    x = random_points(prob, 1, rng)[0]
    lay, data, _ = linearisation(prob, x)
    data = dataclasses.replace(data, du=np.where(np.arange(lay.d) == 1, data.dl, data.du))
    model, free, fixed, _ = qp.structured_model(lay, data)
    assert not free[1] and free.sum() == lay.d - 1
    diffs = []
    for _ in range(6):
        dx = fixed.copy()
        dx[free] = model.dl + (model.du - model.dl) * rng.random(model.dl.size)
        diffs.append(qp.model_value(lay, data, dx) - model.value(dx[free]))
    np.testing.assert_allclose(diffs, diffs[0], rtol=0, atol=1e-9 * max(1.0, abs(diffs[0])))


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


@pytest.mark.parametrize("backend", ["clarabel", "osqp", "cvxpy"])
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


@pytest.mark.parametrize("kind", ["sequence", "potential-field"])
def test_clarabel_and_tight_osqp_agree_on_the_whole_solve(kind: str) -> None:
    """The default back end and OSQP at a tight tolerance take the same steps (cvxpy's
    Clarabel at its default 1e-8 is looser: its whole solve differs by ~1e-6 relative).

    At t = 3.5 s (the first flagged step). At t = 5.0 s, since the local solvers may start
    braking (solvers._start), the potential-field solve from the braked start ends its three
    QPs 7e-6 apart in cost (5e-3 in a gain): the QP there is nearly flat along the gain."""
    prob = scenario_problem("paper-s4", t=3.5, n_steps=5, kind=kind)
    a = solvers.minimize(prob, prob.start(), method="qp")
    tight = {"backend": "osqp", "eps": 1e-10, "polish": True, "warm_start": False,
             "max_qp_iter": 200000}  # fmt: skip
    b = solvers.minimize(prob, prob.start(), method="qp", options=tight)
    assert a.extra["backend"] == "clarabel"
    assert a.fun == pytest.approx(b.fun, rel=1e-7)
    np.testing.assert_allclose(a.x, b.x, atol=1e-5)
    again = solvers.minimize(prob, prob.start(), method="qp")
    np.testing.assert_array_equal(again.x, a.x)  # deterministic


def test_a_clarabel_iterate_at_its_limit_is_still_a_step() -> None:
    """Stopped by ``qp_max_iter``, Clarabel's iterate (clipped into the box) is used, and the
    true-cost line search keeps the result no worse than the start."""
    prob = scenario_problem("paper-s4", t=5.0, n_steps=5, kind="sequence")
    x0 = prob.start()
    res = solvers.minimize(prob, x0, method="qp", options={"qp_max_iter": 2})
    assert res.success, res.message
    assert "MaxIterations" in res.extra["qp_status"]
    lo, hi = prob.bounds
    assert np.all((res.x >= lo) & (res.x <= hi))
    assert res.fun == pytest.approx(float(prob.evaluate(res.x[None])[0]), rel=1e-13)
    assert res.fun <= float(prob.evaluate(x0[None])[0])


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
    with pytest.raises(ValueError, match="qp_max_iter"):
        solvers.get_minimizer("qp", {"qp_max_iter": 0})
    with pytest.raises(ValueError, match="qp_tol"):
        solvers.get_minimizer("qp", {"qp_tol": 0.0})


def _dense_reduced_qp(lay, data, r) -> tuple[np.ndarray, np.ndarray]:
    """``(P, A)`` of :func:`solvers.qp.reduce_qp` written densely, block by block."""
    d, sl = lay.d, r.slack
    k, ks, Js = sl.size, lay.code[sl], data.J[sl]
    rows_b = (ks == qp._ABS) | (ks == qp._HINGE_ABS)
    rows_c = (ks == qp._HINGE) | (ks == qp._HINGE_ABS)
    A = np.vstack([
        np.hstack([np.eye(d), np.zeros((d, k))]),
        np.hstack([-Js, np.eye(k)]),
        np.hstack([Js, np.eye(k)])[rows_b],
        np.hstack([np.zeros((k, d)), np.eye(k)])[rows_c],
    ])  # fmt: skip
    Pd = np.diag(data.prox_diag)
    if lay.square_rows.size:
        Jq, wq = data.J[lay.square_rows], data.W[lay.square_rows]
        Pd = Pd + 2.0 * (Jq.T * wq) @ Jq
    P = np.zeros((d + k, d + k))
    P[:d, :d] = np.triu(Pd)
    return P, A


@pytest.mark.parametrize("changes", ["l1", "quadratic"])
@pytest.mark.parametrize(("sid", "t"), CASES)
def test_reduced_qp_matrices_are_the_dense_blocks(sid: str, t: float, changes: str) -> None:
    """The CSC matrices built from their nonzeros equal the dense blocks (the same values and
    the same pattern as ``scipy.sparse.csc_matrix`` of them, so OSQP sees the same QP)."""
    import scipy.sparse as sp

    for kind in ("sequence", "potential-field"):
        prob = scenario_problem(sid, t=t, n_steps=5, kind=kind)
        for x in [prob.start(), *random_points(prob, 2, np.random.default_rng(1))]:
            lay, data, _ = linearisation(prob, x, changes=changes)
            r = qp.reduce_qp(lay, data)
            for got, want in zip((r.P, r.A), _dense_reduced_qp(lay, data, r), strict=True):
                ref = sp.csc_matrix(want)
                assert got.shape == ref.shape
                assert np.array_equal(got.indptr, ref.indptr)
                assert np.array_equal(got.indices, ref.indices)
                assert np.array_equal(got.data, ref.data)


def test_cvxpy_step_does_not_depend_on_earlier_calls() -> None:
    """Each cvxpy solve is set up afresh (no solver object kept by cvxpy's warm start)."""
    prob = scenario_problem("paper-s4", t=5.0, n_steps=5, kind="potential-field")
    lay, data, _ = linearisation(prob, prob.start())
    lay.solvers.pop("cvxpy", None)
    first = [qp.cvxpy_step(lay, data, s)[0] for s in ("CLARABEL", "OSQP")]
    again = [qp.cvxpy_step(lay, data, s)[0] for s in ("CLARABEL", "OSQP")]
    for a, b in zip(first, again, strict=True):
        assert a.tobytes() == b.tobytes()

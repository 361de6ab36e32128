"""The paper's simulated annealing (Algorithm 2), ``method="sa"``: schedule, acceptance rule,
variants, budget truncation, global minima of multimodal problems."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from problems import KNOWN, STARTS, Counting, Himmelblau, PartlyNaN, Rastrigin, ShiftedSphere

import solvers
from solvers.sa import SAOptions, _anneal, metropolis_threshold
from toolkit.optim import STATUS_BUDGET, STATUS_OK, Budget, OptimizeResult

# ---------------------------------------------------------------- options and schedule


def test_default_schedule_is_13_levels_of_135() -> None:
    o = SAOptions()
    assert (o.n_levels, o.L, o.n_chains, o.schedule_evals) == (13, 135, 1, 1755)
    T = o.temperatures()
    np.testing.assert_allclose(T, 1.0 * 0.58 ** np.arange(1, 14))
    assert T[-1] <= o.Tf < T[-2]  # Step 6: stop at the first level at or below Tf
    assert (o.variant, o.start, o.proposal) == ("batch", "x0", "uniform")


@pytest.mark.parametrize(
    ("T0", "Tf", "cooling", "levels"),
    [(1.0, 0.125, 0.5, 3), (1.0, 0.124, 0.5, 4), (2.0, 2.0, 0.9, 1), (10.0, 1e-3, 0.9, 88)],
)
def test_number_of_levels(T0: float, Tf: float, cooling: float, levels: int) -> None:
    o = SAOptions(T0=T0, Tf=Tf, cooling=cooling)
    assert o.n_levels == levels
    assert o.temperatures()[-1] <= Tf * (1 + 1e-12)


def test_options_are_frozen_and_ints_become_floats() -> None:
    o = SAOptions(T0=2, Tf=1)
    assert isinstance(o.T0, float) and o.T0 == 2.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.L = 3  # type: ignore[misc]
    with pytest.raises(TypeError):
        SAOptions(1.0)  # type: ignore[misc]  # keyword-only


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("T0", 0.0),
        ("T0", -1.0),
        ("T0", math.nan),
        ("T0", "1"),
        ("Tf", 2.0),  # > T0
        ("Tf", 0.0),
        ("cooling", 1.0),
        ("cooling", 0.0),
        ("cooling", 1.5),
        ("L", 0),
        ("L", 1.5),
        ("L", True),
        ("scale", 0.0),
        ("scale", math.inf),
        ("scale_decay", -0.1),
        ("variant", "parallel"),
        ("n_chains", 0),
        ("L", 10**12),  # absurd sizes: a clear error, not a 50 TiB allocation
        ("n_chains", 10**8),
        ("start", "middle"),
        ("proposal", "cauchy"),
    ],
)
def test_bad_option_value_is_named(name: str, value: object) -> None:
    with pytest.raises(ValueError, match=name) as err:
        solvers.minimize(ShiftedSphere(), np.zeros(4), options={name: value})
    assert repr(value) in str(err.value)


def test_absurd_schedules_are_refused_before_anything_is_allocated() -> None:
    with pytest.raises(ValueError, match=r"cooling.*69,077,547,071 levels"):
        solvers.SAOptions(cooling=0.9999999999)
    with pytest.raises(ValueError, match=r"L x n_chains must be <= 10,000,000"):
        solvers.SAOptions(L=100_000, n_chains=1_000)
    solvers.SAOptions(cooling=0.9999, L=10_000, n_chains=64)  # large but sane: accepted


@pytest.mark.parametrize(
    ("method", "name"),
    [("gradient", "maxiter"), ("gradient", "n_starts"), ("mpc", "max_iter"),
     ("qp", "iterations"), ("qp", "qp_max_iter"), ("mpc", "blas_threads")],
)  # fmt: skip
def test_absurd_iteration_counts_are_named(method: str, name: str) -> None:
    with pytest.raises(ValueError, match=rf"{name}: must be <= \d+, got 10000000000"):
        solvers.get_minimizer(method, {name: 10**10})


def test_options_instance_or_dict_give_the_same_run() -> None:
    a = solvers.minimize(ShiftedSphere(), np.zeros(4), options={"L": 20}, rng=1)
    b = solvers.minimize(ShiftedSphere(), np.zeros(4), options=SAOptions(L=20), rng=1)
    assert a.x.tobytes() == b.x.tobytes()
    with pytest.raises(ValueError, match="options"):
        solvers.minimize(ShiftedSphere(), np.zeros(4), options=solvers.DualAnnealingOptions())


# ---------------------------------------------------------------- acceptance rule (Step 4)


def test_metropolis_threshold_has_the_metropolis_probability() -> None:
    u = np.random.default_rng(0).random(200_000)
    for T, dJ in [(1.0, 1.0), (2.0, 0.5), (0.1, 0.3)]:
        p = np.mean(dJ <= metropolis_threshold(T, u))
        assert p == pytest.approx(math.exp(-dJ / T), abs=4e-3)
    # Huge T: almost everything accepted; tiny T: only improvements.
    assert np.mean(metropolis_threshold(1e9, u) >= 10.0) > 0.9999
    assert np.mean(metropolis_threshold(1e-12, u) >= 1e-6) == 0.0
    assert np.all(metropolis_threshold(1e-12, u) >= -1e-12)  # dJ < 0 always accepted
    assert np.all(metropolis_threshold(1e-12, u) >= 0.0)  # dJ == 0 always accepted
    assert metropolis_threshold(1.0, 0.0) == 0.0


def _at_the_minimum(opts: dict[str, object]) -> OptimizeResult:
    # Start at the sphere's minimum: every proposal of every level is worse than the current point.
    problem = ShiftedSphere()
    return solvers.minimize(problem, np.array(problem.c), rng=0, options={"L": 5, **opts})


def test_huge_temperature_accepts_uphill_moves() -> None:
    res = _at_the_minimum({"T0": 1e9, "Tf": 1e8, "cooling": 0.9})
    # Every Metropolis test accepts, so the chain wanders off the minimum (uphill moves).
    assert res.extra["acceptance_rate"] == 1.0
    assert res.extra["uphill_acceptance_rate"] > 0.0
    assert res.fun == ShiftedSphere().f0  # the best point seen is kept: x0 itself
    np.testing.assert_array_equal(res.x, ShiftedSphere().c)


def test_tiny_temperature_accepts_only_improvements() -> None:
    res = _at_the_minimum({"T0": 1e-9, "Tf": 1e-12, "cooling": 0.5})
    assert res.extra["uphill_acceptance_rate"] == 0.0
    # Only level 1 moves the chain: from "no value yet" to J(X0).
    assert res.extra["acceptance_rate"] == pytest.approx(
        1 / SAOptions(T0=1e-9, Tf=1e-12, cooling=0.5).n_levels
    )
    np.testing.assert_array_equal(res.x, ShiftedSphere().c)


# ---------------------------------------------------------------- global minima


@pytest.mark.parametrize("seed", range(10))
def test_reaches_the_global_minimum_of_rastrigin(seed: int) -> None:
    problem = Rastrigin()
    res = solvers.minimize(
        problem, STARTS["rastrigin"], rng=seed, options={"n_chains": 6, "cooling": 0.7}
    )
    assert res.status == STATUS_OK and res.nfev == 16_200
    np.testing.assert_allclose(res.x, problem.s, atol=0.02)
    assert res.fun < 0.01


@pytest.mark.parametrize("variant", ["batch", "sequential"])
@pytest.mark.parametrize("seed", range(5))
def test_reaches_a_global_minimum_of_himmelblau(variant: str, seed: int) -> None:
    problem = Himmelblau()
    opts = {"variant": variant} if variant == "batch" else {"variant": variant, "L": 100}
    res = solvers.minimize(problem, np.zeros(2), rng=seed, options=opts)
    assert res.success and res.extra["variant"] == variant
    assert np.min(np.abs(res.x - problem.minimizers).max(axis=1)) < 0.01
    assert res.fun < 1e-3


@pytest.mark.parametrize("proposal", ["uniform", "normal"])
def test_both_proposals_solve_the_sphere(proposal: str) -> None:
    problem = ShiftedSphere()
    res = solvers.minimize(problem, np.zeros(4), rng=2, options={"proposal": proposal})
    np.testing.assert_allclose(res.x, problem.c, atol=0.05)


# ---------------------------------------------------------------- evaluation pattern, budget


def test_batch_makes_one_evaluate_call_per_level_and_starts_with_x0() -> None:
    problem = Counting(ShiftedSphere())
    x0 = np.array([-9.0, 0.0, 0.0, 9.0])  # clipped to [-5, 0, 0, 5]
    res = solvers.minimize(problem, x0, rng=0)
    assert res.status == STATUS_OK and res.nit == 13 and res.extra["n_calls"] == 13
    assert [b.shape for b in problem.batches] == [(135, 4)] * 13
    np.testing.assert_array_equal(problem.batches[0][0], [-5.0, 0.0, 0.0, 5.0])  # J(X0)


def test_sequential_makes_one_call_per_proposal_vectorised_across_chains() -> None:
    problem = Counting(ShiftedSphere())
    res = solvers.minimize(
        problem, np.zeros(4), rng=0, options={"variant": "sequential", "L": 7, "n_chains": 3}
    )
    assert res.nit == 13 and res.nfev == 13 * 7 * 3 == problem.rows
    assert res.extra["n_calls"] == 13 * 7 and {b.shape for b in problem.batches} == {(3, 4)}
    np.testing.assert_array_equal(problem.batches[0], np.zeros((3, 4)))


@pytest.mark.parametrize(
    ("budget", "n_chains", "nfev", "nit", "calls"),
    [
        (Budget(max_evals=1000), 1, 1000, 8, 8),  # 7 levels of 135 + one of 55
        (Budget(max_evals=1000), 3, 999, 3, 3),  # 333 per chain: 2 x 135 + 63
        (Budget(max_evals=135), 1, 135, 1, 1),
        (Budget(max_iters=5), 1, 5 * 135, 5, 5),
        (Budget(max_evals=100_000), 1, 1755, 13, 13),  # the schedule ends first
    ],
)
def test_budget_truncates_the_schedule(
    budget: Budget, n_chains: int, nfev: int, nit: int, calls: int
) -> None:
    problem = Counting(KNOWN["rastrigin"])
    res = solvers.minimize(
        problem, STARTS["rastrigin"], rng=0, budget=budget, options={"n_chains": n_chains}
    )
    assert (res.nfev, res.nit, res.extra["n_calls"]) == (nfev, nit, calls)
    assert problem.rows == nfev
    assert res.status == (STATUS_OK if nfev == 1755 else STATUS_BUDGET)
    assert res.success


def test_budget_smaller_than_the_chains_evaluates_nothing() -> None:
    problem = Counting(ShiftedSphere())
    res = solvers.minimize(
        problem, np.full(4, 9.0), budget=Budget(max_evals=2), options={"n_chains": 3}
    )
    assert res.status == STATUS_BUDGET and not res.success and res.nfev == 0
    assert problem.rows == 0
    np.testing.assert_array_equal(res.x, np.full(4, 5.0))


@pytest.mark.parametrize("start", ["x0", "random"])
def test_start_point(start: str) -> None:
    problem = ShiftedSphere()
    x0 = np.array([0.5, 0.5, 0.5, 0.5])
    res = solvers.minimize(problem, x0, rng=0, budget=Budget(max_evals=1), options={"start": start})
    assert res.nfev == 1
    assert (res.x.tobytes() == x0.tobytes()) == (start == "x0")
    assert res.fun == float(problem.evaluate(res.x[None, :])[0])


# ---------------------------------------------------------------- implementation equivalence


@pytest.mark.parametrize(
    ("name", "budget"),
    [
        ("himmelblau", Budget()),
        ("rastrigin", Budget(max_evals=777)),
        ("partly_nan", Budget()),
        ("rosenbrock", Budget(max_iters=4)),
    ],
)
def test_single_chain_hot_path_equals_the_vectorised_chains_loop(name: str, budget: Budget) -> None:
    problem = KNOWN[name]
    lo, hi = problem.bounds
    x0 = np.clip(STARTS[name], lo, hi)
    o = SAOptions(scale=0.3)
    fast = _anneal(problem, x0, lo, hi, budget, np.random.default_rng(9), o, vector_chains=False)
    slow = _anneal(problem, x0, lo, hi, budget, np.random.default_rng(9), o, vector_chains=True)
    assert fast.x.tobytes() == slow.x.tobytes()
    assert (fast.fun, fast.nfev, fast.nit, fast.status, fast.message, fast.extra) == (
        slow.fun,
        slow.nfev,
        slow.nit,
        slow.status,
        slow.message,
        slow.extra,
    )


def test_more_chains_are_independent_and_all_counted() -> None:
    problem = Counting(Himmelblau())
    res = solvers.minimize(problem, np.zeros(2), rng=4, options={"n_chains": 5, "L": 40})
    assert res.nfev == 5 * 40 * 13 == problem.rows
    assert {b.shape for b in problem.batches} == {(200, 2)}
    first = problem.batches[0]
    np.testing.assert_array_equal(first[::40], np.zeros((5, 2)))  # every chain evaluates X0
    assert res.fun < 1e-3


def test_minus_inf_is_never_taken_as_a_minimum() -> None:
    problem = PartlyNaN()
    res = solvers.minimize(problem, np.array([-1.0, -3.9]), rng=0)  # starts in the -inf region
    assert math.isfinite(res.fun) and res.fun >= 0.25
    assert res.x[1] >= -3.0 and res.x[0] <= 0.0

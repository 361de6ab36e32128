"""The solver contract, checked for every registered solver (``solvers.available()``).

A new solver is covered as soon as ``solvers/__init__.py`` imports its module. Solvers that need
more than ``bounds``/``evaluate`` declare it (``register(..., requires={"gradient"})``, names
from ``toolkit.optim.CAPABILITIES``); on the generic test problems below, a method is skipped
where the problem lacks a capability it needs. The avoidance problems at the end advertise every
capability a registered solver requires: there, every solver runs, with no skip.

The contract (docs/solvers.md): all result fields filled and typed; ``x`` inside the bounds and,
on success, ``fun == evaluate(x)``; every evaluated row inside the bounds; ``nfev <= max_evals``
and equal to the rows really evaluated; bitwise determinism for a given seed; non-finite values
and exceptions in ``evaluate`` reported in ``status``/``message``, never raised; ``x0`` outside
the bounds clipped; bad ``x0``/bounds/options rejected with ``ValueError``.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from problems import (
    KNOWN,
    STARTS,
    AllNaN,
    Counting,
    PartlyNaN,
    RaisesAfter,
    Raising,
    ShiftedSphere,
    WrongShape,
)

import solvers
from toolkit.optim import STATUS_BUDGET, STATUS_FAILED, STATUS_OK, Budget, OptimizeResult

METHODS = solvers.available()
#: Small enough for the slowest solver (one-row-per-call SciPy) to stay fast.
SMALL = Budget(max_evals=600)


@pytest.fixture(params=METHODS)
def method(request: pytest.FixtureRequest) -> str:
    return str(request.param)


def solve(method: str, problem: object, x0: np.ndarray, **kw: object) -> OptimizeResult:
    """``solvers.minimize``, skipping problems that lack a capability the method needs."""
    missing = solvers.get_spec(method).requires - getattr(problem, "capabilities", frozenset())
    if missing:
        pytest.skip(f"{method} needs {sorted(missing)}")
    kw.setdefault("budget", SMALL)
    return solvers.minimize(problem, x0, method=method, **kw)  # type: ignore[arg-type]


def in_bounds(problem: object, x: np.ndarray) -> bool:
    lo, hi = problem.bounds  # type: ignore[attr-defined]
    return bool(np.all((x >= lo) & (x <= hi)))


def test_registry_lists_the_paper_sa_and_the_peer() -> None:
    assert {"sa", "dual-annealing"} <= set(METHODS)
    assert sorted(METHODS) == METHODS


@pytest.mark.parametrize("name", sorted(KNOWN))
def test_result_fields_filled_typed_and_consistent(method: str, name: str) -> None:
    problem = Counting(KNOWN[name])
    res = solve(method, problem, STARTS[name], rng=3)
    d = problem.bounds[0].shape[0]
    assert isinstance(res, OptimizeResult)
    assert isinstance(res.x, np.ndarray) and res.x.dtype == np.float64 and res.x.shape == (d,)
    assert isinstance(res.fun, float)
    assert isinstance(res.success, bool)
    assert isinstance(res.status, int) and res.status in (STATUS_OK, STATUS_BUDGET, STATUS_FAILED)
    assert isinstance(res.message, str) and res.message
    assert isinstance(res.nit, int) and res.nit >= 0
    assert isinstance(res.nfev, int) and 1 <= res.nfev <= SMALL.max_evals
    assert isinstance(res.wall_time_s, float) and res.wall_time_s >= 0.0
    assert res.method == method
    assert isinstance(res.extra, dict)
    assert res.success and res.status != STATUS_FAILED
    assert in_bounds(problem, res.x)
    assert problem.bad == []
    assert res.nfev == problem.rows
    # The reported value is the value of the reported point.
    assert res.fun == float(KNOWN[name].evaluate(res.x[None, :])[0])


@pytest.mark.parametrize("name", ["sphere", "himmelblau"])
def test_no_worse_than_the_warm_start(method: str, name: str) -> None:
    problem = KNOWN[name]
    x0 = STARTS[name]
    res = solve(method, problem, x0, rng=0)
    assert res.fun <= float(problem.evaluate(x0[None, :])[0])


def test_makes_progress_on_a_sphere(method: str) -> None:
    problem = ShiftedSphere()
    x0 = STARTS["sphere"]
    f0 = float(problem.evaluate(x0[None, :])[0]) - problem.f_min
    res = solve(method, problem, x0, rng=0, budget=Budget(max_evals=2000))
    assert res.fun - problem.f_min < 1e-2 * f0


@pytest.mark.parametrize("max_evals", [1, 2, 7, 50, 333])
def test_evaluation_budget_is_never_exceeded(method: str, max_evals: int) -> None:
    problem = Counting(KNOWN["rastrigin"])
    res = solve(method, problem, STARTS["rastrigin"], rng=1, budget=Budget(max_evals=max_evals))
    assert problem.rows == res.nfev <= max_evals
    assert problem.bad == []
    assert in_bounds(problem, res.x)
    assert res.status in (STATUS_OK, STATUS_BUDGET)


def test_iteration_budget_is_honoured(method: str) -> None:
    res = solve(method, KNOWN["sphere"], STARTS["sphere"], rng=1, budget=Budget(max_iters=3))
    assert res.nit <= 3


def test_time_budget_stops_the_run(method: str) -> None:
    class Slow(ShiftedSphere):
        def evaluate(self, X: np.ndarray) -> np.ndarray:
            time.sleep(0.004)
            return super().evaluate(X)

    problem = Counting(Slow())
    res = solve(method, problem, STARTS["sphere"], rng=1, budget=Budget(max_time_s=0.01))
    assert res.status == STATUS_BUDGET
    assert res.success and math.isfinite(res.fun)
    assert problem.rows == res.nfev < SMALL.max_evals
    assert in_bounds(problem, res.x)


def test_same_seed_gives_bitwise_identical_results(method: str) -> None:
    runs = [
        solve(method, KNOWN["rastrigin"], STARTS["rastrigin"], rng=np.random.default_rng(42))
        for _ in range(2)
    ]
    runs.append(solve(method, KNOWN["rastrigin"], STARTS["rastrigin"], rng=42))  # int seed
    a = runs[0]
    for b in runs[1:]:
        assert a.x.tobytes() == b.x.tobytes()
        assert (a.fun, a.nfev, a.nit, a.status, a.message) == (
            b.fun,
            b.nfev,
            b.nit,
            b.status,
            b.message,
        )


def test_rng_none_is_the_fixed_seed_zero(method: str) -> None:
    a = solve(method, KNOWN["himmelblau"], STARTS["himmelblau"], rng=None)
    b = solve(method, KNOWN["himmelblau"], STARTS["himmelblau"], rng=0)
    assert a.x.tobytes() == b.x.tobytes() and a.fun == b.fun


def test_different_seeds_differ_for_stochastic_methods(method: str) -> None:
    if not solvers.get_spec(method).stochastic:
        pytest.skip(f"{method} is deterministic")
    xs = {
        solve(
            method, KNOWN["rastrigin"], STARTS["rastrigin"], rng=s, budget=Budget(max_evals=200)
        ).x.tobytes()
        for s in range(5)
    }
    assert len(xs) >= 2


def test_nan_everywhere_is_a_reported_failure(method: str) -> None:
    problem = AllNaN()
    x0 = np.array([0.2, -0.3, 2.0])  # outside: clipped to 1.0
    res = solve(method, problem, x0, rng=0, budget=Budget(max_evals=100))
    assert res.status == STATUS_FAILED and not res.success
    assert res.fun == math.inf
    assert res.message
    np.testing.assert_array_equal(res.x, [0.2, -0.3, 1.0])


def test_raising_evaluate_is_a_reported_failure(method: str) -> None:
    res = solve(method, Raising(), np.array([0.5, 5.0]), rng=0)
    assert res.status == STATUS_FAILED and not res.success
    assert "boom" in res.message and "BoomError" in res.message
    assert res.fun == math.inf
    np.testing.assert_array_equal(res.x, [0.5, 1.0])  # clipped x0 is the fallback


def test_raising_after_some_calls_returns_the_best_so_far(method: str) -> None:
    problem = RaisesAfter(n_ok=3)
    res = solve(method, problem, np.array([4.0, 4.0]), rng=0)
    assert res.status == STATUS_FAILED and not res.success
    assert "boom at call 4" in res.message
    assert math.isfinite(res.fun)
    assert res.fun == float(RaisesAfter.value(res.x[None, :])[0])
    assert in_bounds(problem, res.x)


def test_wrong_output_shape_is_a_reported_failure(method: str) -> None:
    res = solve(method, WrongShape(), np.zeros(2), rng=0)
    assert res.status == STATUS_FAILED
    assert "shape" in res.message


def test_partly_nan_problem_is_solved_on_its_finite_part(method: str) -> None:
    problem = Counting(PartlyNaN())
    res = solve(method, problem, STARTS["partly_nan"], rng=0, budget=Budget(max_evals=1500))
    assert res.success and math.isfinite(res.fun)
    assert math.isfinite(float(PartlyNaN().evaluate(res.x[None, :])[0]))
    assert res.fun < 0.25 + 0.1


def test_x0_outside_the_bounds_is_clipped(method: str) -> None:
    problem = Counting(ShiftedSphere())
    res = solve(method, problem, np.array([-50.0, 50.0, 0.0, 7.0]), rng=0)
    assert res.success and in_bounds(problem, res.x)
    assert problem.bad == []


@pytest.mark.parametrize(
    ("x0", "needle"),
    [
        (np.array([np.nan, 0.0, 0.0, 0.0]), "x0"),
        (np.array([np.inf, 0.0, 0.0, 0.0]), "x0"),
        (np.zeros(3), "x0"),
        (np.zeros((1, 4)), "x0"),
        ("abc", "x0"),
    ],
)
def test_bad_x0_is_a_value_error(method: str, x0: object, needle: str) -> None:
    with pytest.raises(ValueError, match=needle):
        solvers.minimize(ShiftedSphere(), x0, method=method)


class _Bounds:
    def __init__(self, lo: list[float], hi: list[float]) -> None:
        self.bounds = (np.array(lo), np.array(hi))

    def evaluate(self, X: np.ndarray) -> np.ndarray:
        return X.sum(axis=1)


@pytest.mark.parametrize(
    ("lo", "hi"),
    [
        ([0.0, 1.0], [1.0, 0.5]),
        ([0.0, np.nan], [1.0, 1.0]),
        ([0.0, -np.inf], [1.0, 1.0]),
        ([0.0], [1.0, 2.0]),
    ],
)
def test_bad_bounds_are_a_value_error(method: str, lo: list[float], hi: list[float]) -> None:
    with pytest.raises(ValueError, match="bounds"):
        solvers.minimize(_Bounds(lo, hi), np.zeros(len(lo)), method=method)


def test_unknown_option_is_a_value_error_naming_it(method: str) -> None:
    with pytest.raises(ValueError, match="no_such_option"):
        solvers.minimize(ShiftedSphere(), np.zeros(4), method=method, options={"no_such_option": 1})
    with pytest.raises(ValueError, match="no_such_option"):
        solvers.get_minimizer(method, {"no_such_option": 1})


def test_fixed_coordinate_stays_fixed(method: str) -> None:
    problem = Counting(KNOWN["fixed_coordinate"])
    res = solve(method, problem, STARTS["fixed_coordinate"], rng=0)
    assert res.success and res.x[1] == 2.0
    assert problem.bad == []


def test_bound_minimizer_matches_minimize(method: str) -> None:
    m = solvers.get_minimizer(method)
    assert m.method == method
    assert isinstance(m.options, solvers.get_spec(method).options_type)
    a = m(KNOWN["himmelblau"], STARTS["himmelblau"], budget=SMALL, rng=5)
    b = solve(method, KNOWN["himmelblau"], STARTS["himmelblau"], rng=5)
    assert a.x.tobytes() == b.x.tobytes() and a.fun == b.fun and a.nfev == b.nfev


# --- the contract on avoidance problems: every registered solver, no capability skip ---------

AVOIDANCE = [("paper-s1", 12.0, "potential-field"), ("paper-s4", 5.0, "direct"),
             ("paper-s2", 11.0, "sequence")]  # fmt: skip
AVOIDANCE_BUDGET = Budget(max_evals=300)


def _avoidance(case: tuple[str, float, str]):
    from solvers.testing import scenario_problem

    sid, t, kind = case
    return scenario_problem(sid, t=t, n_steps=5, kind=kind)


@pytest.fixture(params=AVOIDANCE, ids=lambda c: f"{c[0]}-{c[2]}")
def avoidance(request: pytest.FixtureRequest):
    return _avoidance(request.param)


def test_every_solver_can_run_every_avoidance_problem() -> None:
    from toolkit.cost import AvoidanceProblem

    for m in METHODS:
        assert solvers.get_spec(m).requires <= AvoidanceProblem.capabilities, m


def test_avoidance_result_is_typed_true_cost_in_bounds_and_counted(method: str, avoidance) -> None:
    from solvers.testing import CountingProblem

    problem = CountingProblem(avoidance)
    x0 = avoidance.start()
    res = solvers.minimize(problem, x0, method=method, budget=AVOIDANCE_BUDGET, rng=3)
    assert isinstance(res, OptimizeResult) and res.method == method
    assert res.x.dtype == np.float64 and res.x.shape == x0.shape
    assert res.success and res.status in (STATUS_OK, STATUS_BUDGET), res.message
    assert in_bounds(avoidance, res.x)
    assert problem.bad == []
    # Rows of evaluate, plus (gradient) evaluations of the compiled cost: never more than asked.
    assert problem.rows <= res.nfev <= AVOIDANCE_BUDGET.max_evals
    assert res.fun == pytest.approx(float(avoidance.evaluate(res.x[None, :])[0]), rel=1e-12)
    assert res.fun <= float(avoidance.evaluate(x0[None, :])[0])


def test_avoidance_solves_are_deterministic_per_seed(method: str, avoidance) -> None:
    x0 = avoidance.start()
    a, b = (
        solvers.minimize(avoidance, x0, method=method, budget=AVOIDANCE_BUDGET, rng=7)
        for _ in range(2)
    )
    assert a.x.tobytes() == b.x.tobytes() and (a.fun, a.nfev, a.nit) == (b.fun, b.nfev, b.nit)


def test_avoidance_nan_data_is_a_reported_failure(method: str) -> None:
    from solvers.testing import with_nan_data

    problem = with_nan_data(_avoidance(AVOIDANCE[0]), "radius")
    res = solvers.minimize(problem, problem.start(), method=method, budget=AVOIDANCE_BUDGET)
    assert res.status == STATUS_FAILED and not res.success and res.message
    assert in_bounds(problem, res.x)


def test_avoidance_x0_outside_the_bounds_is_clipped(method: str, avoidance) -> None:
    _, hi = avoidance.bounds
    res = solvers.minimize(avoidance, hi + 1.0, method=method, budget=AVOIDANCE_BUDGET, rng=0)
    assert res.success and in_bounds(avoidance, res.x)


def test_a_missing_capability_is_a_reported_failure_naming_it(method: str) -> None:
    spec = solvers.get_spec(method)
    if not spec.requires:
        assert solvers.minimize(ShiftedSphere(), STARTS["sphere"], method=method).success
        return
    res = solvers.minimize(Raising(), np.array([0.5, 0.5]), method=method)
    assert res.status == STATUS_FAILED and not res.success
    for cap in spec.requires:
        assert repr(cap) in res.message

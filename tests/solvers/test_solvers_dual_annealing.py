"""``method="dual-annealing"``: SciPy's dual annealing behind the common contract."""

from __future__ import annotations

import math

import numpy as np
import pytest
from problems import Counting, Himmelblau, PartlyNaN, ShiftedSphere

import solvers
from solvers import DualAnnealingOptions
from toolkit.optim import STATUS_BUDGET, STATUS_OK, Budget


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("initial_temp", 0.01),
        ("initial_temp", 6e4),
        ("restart_temp_ratio", 0.0),
        ("restart_temp_ratio", 1.0),
        ("visit", 1.0),
        ("visit", 3.5),
        ("accept", -4.0),
        ("accept", -2e4),
        ("no_local_search", 1),
        ("initial_temp", "hot"),
    ],
)
def test_bad_option_value_is_named(name: str, value: object) -> None:
    with pytest.raises(ValueError, match=name) as err:
        solvers.get_minimizer("dual-annealing", {name: value})
    assert repr(value) in str(err.value)


def test_defaults_are_scipys() -> None:
    o = DualAnnealingOptions()
    assert (o.initial_temp, o.restart_temp_ratio, o.visit, o.accept, o.no_local_search) == (
        5230.0,
        2e-5,
        2.62,
        -5.0,
        False,
    )


def test_the_cap_holds_where_scipy_overshoots_maxfun() -> None:
    # With 10 evaluations SciPy is inside its first L-BFGS-B search when maxfun is reached and
    # keeps calling; the plateau answers those calls without evaluating.
    problem = Counting(Himmelblau())
    res = solvers.minimize(
        problem, np.zeros(2), method="dual-annealing", rng=0, budget=Budget(max_evals=10)
    )
    assert res.nfev == problem.rows == 10
    assert res.extra["scipy_nfev"] > 10
    assert res.status == STATUS_BUDGET and res.success
    assert res.fun == float(Himmelblau().evaluate(res.x[None, :])[0])


def test_x0_is_scipys_start() -> None:
    problem = Counting(ShiftedSphere())
    x0 = np.array([0.25, -0.5, 1.0, 9.0])
    res = solvers.minimize(problem, x0, method="dual-annealing", rng=0, budget=Budget(max_evals=1))
    np.testing.assert_array_equal(problem.batches[0][0], [0.25, -0.5, 1.0, 5.0])
    np.testing.assert_array_equal(res.x, [0.25, -0.5, 1.0, 5.0])


@pytest.mark.parametrize("seed", range(3))
def test_reaches_a_global_minimum_of_himmelblau(seed: int) -> None:
    problem = Himmelblau()
    res = solvers.minimize(
        problem, np.zeros(2), method="dual-annealing", rng=seed, budget=Budget(max_evals=1000)
    )
    assert np.min(np.abs(res.x - problem.minimizers).max(axis=1)) < 1e-4
    assert res.fun < 1e-8


def test_max_iters_is_scipys_maxiter() -> None:
    res = solvers.minimize(
        ShiftedSphere(), np.zeros(4), method="dual-annealing", rng=0, budget=Budget(max_iters=2)
    )
    assert res.nit == 2 and res.status == STATUS_BUDGET
    assert "iteration" in res.message


def test_all_coordinates_fixed() -> None:
    class Point:
        bounds = (np.array([1.0, 2.0]), np.array([1.0, 2.0]))

        def evaluate(self, X: np.ndarray) -> np.ndarray:
            return X.sum(axis=1)

    res = solvers.minimize(Point(), np.zeros(2), method="dual-annealing")
    assert res.status == STATUS_OK and res.nfev == 1 and res.fun == 3.0
    np.testing.assert_array_equal(res.x, [1.0, 2.0])


def test_start_in_the_nan_region_is_not_a_scipy_error() -> None:
    # SciPy raises on a non-finite initial value; the penalty keeps it going.
    res = solvers.minimize(
        PartlyNaN(),
        np.array([2.0, 0.0]),
        method="dual-annealing",
        rng=0,
        budget=Budget(max_evals=800),
    )
    assert res.success and math.isfinite(res.fun) and res.fun < 0.26


def test_time_interrupt_reports_unknown_nit(monkeypatch: pytest.MonkeyPatch) -> None:
    # A clock that only advances inside the objective (3 ms a call): the budget runs out after
    # a few evaluations whatever the machine's load (a wall clock made this test flaky).
    import solvers.dual_annealing as da

    clock = [0.0]

    class Slow(ShiftedSphere):
        def evaluate(self, X: np.ndarray) -> np.ndarray:
            clock[0] += 0.003
            return super().evaluate(X)

    monkeypatch.setattr(da.time, "perf_counter", lambda: clock[0])
    res = solvers.minimize(
        Slow(), np.zeros(4), method="dual-annealing", budget=Budget(max_time_s=0.01)
    )
    assert res.status == STATUS_BUDGET and res.extra["nit_known"] is False and res.nit == 0
    assert 1 <= res.nfev <= 5
    assert "max_time_s" in res.message

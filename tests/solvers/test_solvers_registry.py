"""The registry and the ``minimize`` entry point: dispatch, validation, last-line guards."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pytest
from problems import ShiftedSphere

import solvers
from solvers import registry
from toolkit.optim import STATUS_FAILED, STATUS_OK, Budget, Minimizer, OptimizeResult


def test_unknown_method_names_it_and_lists_the_available() -> None:
    with pytest.raises(ValueError, match="'nope'") as err:
        solvers.minimize(ShiftedSphere(), np.zeros(4), method="nope")
    assert "sa" in str(err.value) and "dual-annealing" in str(err.value)
    with pytest.raises(ValueError, match="nope"):
        solvers.get_minimizer("nope")


@pytest.mark.parametrize("rng", ["seed", -1, 1.5, True, np.random.RandomState(0)])
def test_bad_rng_is_a_value_error(rng: object) -> None:
    with pytest.raises(ValueError, match="rng"):
        solvers.minimize(ShiftedSphere(), np.zeros(4), rng=rng)  # type: ignore[arg-type]


def test_bad_budget_and_options_types() -> None:
    with pytest.raises(ValueError, match="budget"):
        solvers.minimize(ShiftedSphere(), np.zeros(4), budget={"max_evals": 3})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="options"):
        solvers.minimize(ShiftedSphere(), np.zeros(4), options=[("L", 3)])


def test_problem_without_bounds_is_a_value_error() -> None:
    class NoBounds:
        def evaluate(self, X: np.ndarray) -> np.ndarray:
            return X.sum(axis=1)

    with pytest.raises(ValueError, match="bounds"):
        solvers.minimize(NoBounds(), np.zeros(2))  # type: ignore[arg-type]


def test_bound_minimizer_satisfies_the_planner_protocol() -> None:
    m: Minimizer = solvers.get_minimizer("sa", {"L": 10})
    res = m(ShiftedSphere(), np.zeros(4), budget=Budget(max_evals=50), rng=np.random.default_rng(1))
    assert res.method == "sa" and res.nfev == 50


def test_spec_describes_the_solver() -> None:
    spec = solvers.get_spec("sa")
    assert spec.name == "sa" and spec.options_type is solvers.SAOptions
    assert spec.stochastic and spec.requires == frozenset() and spec.summary


@dataclass(frozen=True, kw_only=True)
class _NoOptions:
    pass


@pytest.fixture
def temp_solver() -> Iterator[list[str]]:
    """Registers throw-away solvers; removes them afterwards so other tests never see them."""
    names: list[str] = []
    yield names
    for n in names:
        registry._REGISTRY.pop(n, None)


def _register(names: list[str], name: str, fn: registry.SolveFn, **kw: object) -> None:
    registry.register(name, options=_NoOptions, **kw)(fn)  # type: ignore[arg-type]
    names.append(name)


def test_registered_solver_is_dispatched_and_listed(temp_solver: list[str]) -> None:
    def centre(problem, x0, lo, hi, budget, rng, options):  # type: ignore[no-untyped-def]
        x = (lo + hi) / 2
        f = float(problem.evaluate(x[None, :])[0])
        return OptimizeResult(
            x=x, fun=f, success=True, status=STATUS_OK, message="centre", nit=1, nfev=1
        )

    _register(temp_solver, "test-centre", centre, stochastic=False, requires={"gradient"})
    assert "test-centre" in solvers.available()
    assert solvers.get_spec("test-centre").requires == frozenset({"gradient"})
    res = solvers.minimize(ShiftedSphere(), np.ones(4), method="test-centre")
    assert res.method == "test-centre" and res.wall_time_s >= 0.0
    np.testing.assert_array_equal(res.x, np.zeros(4))
    with pytest.raises(ValueError, match="already registered"):
        _register(temp_solver, "test-centre", centre)


def test_out_of_bounds_result_is_replaced_by_a_failure(temp_solver: list[str]) -> None:
    def outside(problem, x0, lo, hi, budget, rng, options):  # type: ignore[no-untyped-def]
        return OptimizeResult(
            x=hi + 1.0, fun=0.0, success=True, status=STATUS_OK, message="oops", nit=1, nfev=0
        )

    _register(temp_solver, "test-outside", outside)
    res = solvers.minimize(ShiftedSphere(), np.full(4, 7.0), method="test-outside")
    assert res.status == STATUS_FAILED and not res.success and "inside the bounds" in res.message
    np.testing.assert_array_equal(res.x, np.full(4, 5.0))


def test_escaped_objective_error_is_a_failure(temp_solver: list[str]) -> None:
    def leaky(problem, x0, lo, hi, budget, rng, options):  # type: ignore[no-untyped-def]
        raise solvers.ObjectiveError("problem.evaluate raised KeyError: 'k'")

    _register(temp_solver, "test-leaky", leaky)
    res = solvers.minimize(ShiftedSphere(), np.zeros(4), method="test-leaky")
    assert res.status == STATUS_FAILED and "KeyError" in res.message


def test_register_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="name"):
        registry.register("", options=_NoOptions)
    with pytest.raises(ValueError, match="dataclass"):
        registry.register("test-x", options=dict)

"""The planner contract, checked for every registered planner (``studies.factory.PLANNERS``).

A new planner is covered as soon as it is registered (its module plus one
``register_planner`` call): it runs every paper scenario through the run spec, is
deterministic for a seed (bitwise: the same trajectory), keeps the vehicle inside its limits
(speed in ``[0, max_speed]``, yaw rate at most ``max_yaw_rate``; commands finite) and refuses
an unknown or mistyped parameter with a one-line :class:`ConfigError` naming it. The quick
subset (one short episode per planner) runs by default; the whole matrix is ``slow``.

The last test registers a toy planner and a toy solver and sees them reach the CLI choices,
``tune``'s default space and these contract checks (and the solver contract's).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pydantic import BaseModel, ConfigDict, Field

from studies.factory import PLANNERS, register_planner, unregister_planner
from studies.spec import resolve, run
from toolkit.errors import ConfigError
from toolkit.planners.base import Command, Observation

PAPER = tuple(f"paper-s{n}" for n in range(1, 6))
#: Every registered planner, read from the registry when the tests are collected.
NAMES = tuple(PLANNERS)
#: The quick subset: a shortened scenario 4 (three obstacles, the target moving).
QUICK = ("paper-s4", ("t_max=15",))


def _episode(planner: str, scenario: str, sets: tuple[str, ...] = (), seed: int = 0) -> Any:
    return run(resolve(scenario, planner=planner, sets=sets, seed=seed))


# --------------------------------------------------------------------------- the checks
def check_runs_and_honours_limits(planner: str, scenario: str, sets: tuple[str, ...] = ()) -> None:
    spec = resolve(scenario, planner=planner, sets=sets)
    ep, m = run(spec)
    assert m["planner"] == planner and m["steps"] > 0
    p = spec.scenario.auv.params
    speed = np.asarray(ep.rows["auv_speed"], dtype=float)
    cmd = np.asarray(ep.rows["cmd_speed"], dtype=float)
    heading = np.asarray(ep.rows["cmd_heading_deg"], dtype=float)
    assert np.all(np.isfinite(cmd)) and np.all(np.isfinite(heading)), "non-finite command"
    assert np.all(speed >= -1e-9) and np.all(speed <= p.max_speed + 1e-9)
    assert m["max_yaw_rate_radps"] <= p.max_yaw_rate * (1 + 1e-9) + 1e-12
    assert math.isfinite(m["path_length_m"])


def check_deterministic(planner: str, scenario: str, sets: tuple[str, ...] = ()) -> None:
    a, ma = _episode(planner, scenario, sets, seed=3)
    b, mb = _episode(planner, scenario, sets, seed=3)
    for col in ("auv_x", "auv_y", "auv_heading_deg", "cmd_speed"):
        assert np.array_equal(np.asarray(a.rows[col]), np.asarray(b.rows[col])), col
    drop = {k for k in ma if k.startswith("step_time")}
    assert {k: v for k, v in ma.items() if k not in drop} == {
        k: v for k, v in mb.items() if k not in drop
    }


def check_refuses_bad_parameters(planner: str) -> None:
    with pytest.raises(ConfigError) as info:
        resolve("paper-s4", planner=planner, sets=["planner.no_such_parameter=1"])
    msg = str(info.value)
    assert "\n" not in msg and "planner.no_such_parameter" in msg
    model = PLANNERS[planner].config_model()
    numeric = next(
        n for n, f in model.model_fields.items() if f.annotation in (float, int, float | None)
    )
    with pytest.raises(ConfigError) as info:
        resolve("paper-s4", planner=planner, sets=[f'planner.{numeric}="many"'])
    msg = str(info.value)
    assert "\n" not in msg and f"planner.{numeric}" in msg and "many" in msg


def check_contract(planner: str, scenario: str, sets: tuple[str, ...] = ()) -> None:
    check_runs_and_honours_limits(planner, scenario, sets)
    check_deterministic(planner, scenario, sets)
    check_refuses_bad_parameters(planner)


# --------------------------------------------------------------------------- the suite
@pytest.mark.parametrize("planner", NAMES)
def test_every_planner_meets_the_contract_on_a_short_episode(planner: str) -> None:
    check_contract(planner, QUICK[0], QUICK[1])


@pytest.mark.slow
@pytest.mark.parametrize("scenario", PAPER)
@pytest.mark.parametrize("planner", NAMES)
def test_every_planner_meets_the_contract_on_every_paper_scenario(
    planner: str, scenario: str
) -> None:
    check_runs_and_honours_limits(planner, scenario)
    check_deterministic(planner, scenario)


# --------------------------------------------------------------------------- a toy planner
class ToyConfig(BaseModel):
    """Pure pursuit of the target estimate at a fraction of the cruise speed."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    speed_factor: float = Field(default=1.0, gt=0.0, le=1.0)


class ToyPlanner:
    name = "toy"

    def __init__(self, config: ToyConfig) -> None:
        self.config = config

    def reset(self, *, rng: np.random.Generator) -> None:
        del rng

    def plan(self, obs: Observation) -> Command:
        d = obs.target.estimate().position[0] - obs.auv.position
        return Command(
            psi_c=float(np.arctan2(d[1], d[0])),
            v_c=obs.vehicle.cruise_speed * self.config.speed_factor,
        )


#: The toy planner's tunable space (the convention of every planner module).
SEARCH_SPACE = ({"name": "planner.speed_factor", "low": 0.5, "high": 1.0},)


@dataclasses.dataclass(frozen=True, kw_only=True)
class ToySolverOptions:
    """Random search: ``samples`` uniform draws in the bounds, the best kept."""

    samples: int = 64


def _toy_solve(problem, x0, lower, upper, budget, rng, options):  # type: ignore[no-untyped-def]
    from toolkit.optim import STATUS_OK, OptimizeResult

    n = max(1, min(options.samples, budget.max_evals - 1))
    xs = np.vstack([x0, lower + (upper - lower) * rng.random((n, x0.size))])
    f = np.asarray(problem.evaluate(xs), dtype=float)
    f = np.where(np.isfinite(f), f, np.inf)
    i = int(np.argmin(f))
    if not np.isfinite(f[i]):
        i = 0
    return OptimizeResult(
        x=xs[i].copy(),
        fun=float(f[i]),
        success=True,
        nfev=len(xs),
        nit=1,
        status=STATUS_OK,
        message="ok",
    )


@pytest.fixture
def toy_registered():
    import solvers
    from solvers import registry

    entry = register_planner(
        "toy",
        module=__name__,
        config="ToyConfig",
        planner="ToyPlanner",
        summary="pure pursuit (a test's toy)",
    )
    solvers.register("toy-random", options=ToySolverOptions, summary="random search (a toy)")(
        _toy_solve
    )
    try:
        yield entry
    finally:
        unregister_planner("toy")
        registry._REGISTRY.pop("toy-random", None)


def _solver_contract() -> Any:
    """tests/solvers/test_solvers_contract.py, loaded as a module (its checks take a method)."""
    here = Path(__file__).resolve().parents[1] / "solvers"
    sys.path.insert(0, str(here))
    try:
        spec = importlib.util.spec_from_file_location(
            "_solver_contract", here / "test_solvers_contract.py"
        )
        assert spec is not None and spec.loader is not None
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod
    finally:
        sys.path.remove(str(here))


def test_a_registered_toy_reaches_the_cli_tune_and_the_contracts(toy_registered, tmp_path):
    from studies.argtypes import PLANNER_NAMES, SOLVER_NAMES
    from studies.cli import build_parser
    from studies.tune.config import load_tune

    # The CLI choices and help read the registries.
    assert "toy" in PLANNER_NAMES and "toy-random" in SOLVER_NAMES
    args = build_parser().parse_args(["run", "paper-s4", "--planner", "toy"])
    assert args.planner == "toy"
    args = build_parser().parse_args(["run", "paper-s4", "--solver", "toy-random"])
    assert args.solver == "toy-random"
    subs = {
        a.dest: a
        for a in build_parser()._subparsers._group_actions  # type: ignore[union-attr]
    }
    helps = {name: p.format_help() for name, p in subs["command"].choices.items()}
    assert "toy" in helps["run"] and "toy-random" in helps["compare"]
    # tune's default space is what the modules declare.
    cfg = load_tune(None, overrides={"planner": "toy", "suite": "smoke", "study": "toy",
                                     "storage": str(tmp_path / "t.log")})  # fmt: skip
    assert [p.name for p in cfg.space] == ["planner.speed_factor"]
    # What pages show: the declared summary and display data, or their defaults.
    import solvers

    assert toy_registered.summary and toy_registered.label == "TOY"
    assert solvers.display("toy-random") == {"label": "toy-random", "color": "C7"}
    assert solvers.search_space("toy-random") == SEARCH_SPACE  # its module's declaration
    # The planner contract, as for every registered planner.
    check_contract("toy", QUICK[0], QUICK[1])
    # The toy solver behind SCD-SAPF, and in the solver contract's checks.
    _, m = run(resolve("paper-s4", solver="toy-random", sets=["t_max=15"]))
    assert m["solver"] == "toy-random" and m["steps"] > 0
    contract = _solver_contract()
    contract.test_result_fields_filled_typed_and_consistent("toy-random", "sphere")
    contract.test_evaluation_budget_is_never_exceeded("toy-random", 50)
    contract.test_same_seed_gives_bitwise_identical_results("toy-random")
    contract.test_unknown_option_is_a_value_error_naming_it("toy-random")

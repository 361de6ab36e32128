"""Planner registry: names -> (config model, builder). The one place planners meet solvers.

``toolkit`` planners never import ``solvers``; an optimising planner is handed a bound
minimiser (``solvers.get_minimizer``) here.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from pydantic import BaseModel, ValidationError

from toolkit.errors import ConfigError, from_pydantic
from toolkit.planners.base import Planner


@dataclass(frozen=True)
class PlannerEntry:
    config_model: Callable[[], type[BaseModel]]
    build: Callable[[BaseModel, Any], Planner]
    needs_solver: bool


def _tapf_model() -> type[BaseModel]:
    from toolkit.planners.tapf import TapfConfig

    return TapfConfig


def _tapf_build(cfg: BaseModel, minimizer: Any) -> Planner:
    from toolkit.planners.tapf import TapfPlanner

    del minimizer
    return TapfPlanner(cfg)  # type: ignore[arg-type]


def _scd_model() -> type[BaseModel]:
    from toolkit.planners.scd_sapf import ScdSapfConfig

    return ScdSapfConfig


def _scd_build(cfg: BaseModel, minimizer: Any) -> Planner:
    from toolkit.planners.scd_sapf import ScdSapfPlanner

    return ScdSapfPlanner(cfg, minimizer)  # type: ignore[arg-type]


def _sampling(module: str, config: str, planner: str) -> PlannerEntry:
    """Entry of a planner without a solver: ``toolkit.planners.<module>.<config>/<planner>``."""
    import importlib

    def model() -> type[BaseModel]:
        return getattr(importlib.import_module(f"toolkit.planners.{module}"), config)  # type: ignore[no-any-return]

    def build(cfg: BaseModel, minimizer: Any) -> Planner:
        del minimizer
        return getattr(importlib.import_module(f"toolkit.planners.{module}"), planner)(cfg)  # type: ignore[no-any-return]

    return PlannerEntry(model, build, needs_solver=False)


PLANNERS: dict[str, PlannerEntry] = {
    "tapf": PlannerEntry(_tapf_model, _tapf_build, needs_solver=False),
    "scd-sapf": PlannerEntry(_scd_model, _scd_build, needs_solver=True),
    "vo": _sampling("vo", "VoConfig", "VoPlanner"),
    "dwa": _sampling("dwa", "DwaConfig", "DwaPlanner"),
    "sbmpc": _sampling("sbmpc", "SbmpcConfig", "SbmpcPlanner"),
    "nmpc-eq2": _sampling("nmpc_eq2", "NmpcEq2Config", "NmpcEq2Planner"),
}

DEFAULT_SOLVER = "sa"


def planner_names() -> list[str]:
    return sorted(PLANNERS)


def planner_entry(name: str, source: str = "--planner") -> PlannerEntry:
    if name not in PLANNERS:
        raise ConfigError(
            source, "planner", name, f"unknown planner (known: {', '.join(PLANNERS)})"
        )
    return PLANNERS[name]


def validate_planner_params(
    name: str, params: Mapping[str, Any], source: str = "--set"
) -> BaseModel:
    entry = planner_entry(name)
    try:
        return entry.config_model().model_validate(dict(params))
    except ValidationError as exc:
        raise from_pydantic(exc, source, prefix="planner") from None


def make_planner(
    name: str,
    params: Mapping[str, Any] | None = None,
    *,
    solver: str | None = None,
    solver_options: Mapping[str, Any] | None = None,
    source: str = "--set",
) -> tuple[Planner, BaseModel, str | None]:
    """Build a planner (and, if it optimises, its minimiser). Returns (planner, config, solver)."""
    entry = planner_entry(name)
    cfg = validate_planner_params(name, params or {}, source)
    minimizer = None
    if entry.needs_solver:
        import solvers

        solver = solver or DEFAULT_SOLVER
        if solver not in solvers.available():
            raise ConfigError(
                "--solver",
                "solver",
                solver,
                f"unknown solver (known: {', '.join(solvers.available())})",
            )
        try:
            minimizer = solvers.get_minimizer(solver, dict(solver_options or {}))
        except ConfigError:
            raise
        except ValueError as exc:
            raise ConfigError(source, "solver", dict(solver_options or {}), str(exc)) from None
    else:
        solver = None
    return entry.build(cfg, minimizer), cfg, solver

"""Planner registry: each planner declares itself once; the one place planners meet solvers.

A planner is its module in ``toolkit/planners/`` plus one :func:`register_planner` call
below (or from a plug-in): name, one-line summary, the config model and planner class, whether
it takes a solver, and its display data (a label and a colour for pages and figures). Its
tunable space is the module's ``SEARCH_SPACE``: a tuple of plain dicts
(``{"name": "planner.k_att", "low": 0.2, "high": 5.0, "log": True}``, optional ``type``
"float"/"int"), which ``auvoa tune`` validates. The CLI choices, ``tune``'s default space, the
run spec and the planner contract suite (``tests/planners/test_contract.py``) all read this
registry.

``toolkit`` planners never import ``solvers``; an optimising planner is handed a bound
minimiser (``solvers.get_minimizer``) here.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from pydantic import BaseModel, ValidationError

from toolkit.errors import ConfigError, from_pydantic
from toolkit.planners.base import Planner


@dataclass(frozen=True)
class PlannerEntry:
    """What the registry knows about one planner.

    ``module`` is imported only when the planner is used (``auvoa --help`` stays fast);
    ``config`` and ``planner`` name its pydantic config model and its class there. A planner
    that optimises (``needs_solver``) is built as ``planner(config, minimizer)``, any other as
    ``planner(config)``.
    """

    name: str
    summary: str
    module: str
    config: str
    planner: str
    needs_solver: bool
    label: str
    color: str

    def config_model(self) -> type[BaseModel]:
        return getattr(importlib.import_module(self.module), self.config)  # type: ignore[no-any-return]

    def build(self, cfg: BaseModel, minimizer: Any) -> Planner:
        cls = getattr(importlib.import_module(self.module), self.planner)
        return cls(cfg, minimizer) if self.needs_solver else cls(cfg)  # type: ignore[no-any-return]

    def search_space(self) -> tuple[dict[str, Any], ...]:
        """The module's ``SEARCH_SPACE`` (plain dicts; empty for a planner that declares none)."""
        space = getattr(importlib.import_module(self.module), "SEARCH_SPACE", ())
        return tuple(dict(p) for p in space)


PLANNERS: dict[str, PlannerEntry] = {}


def register_planner(
    name: str,
    *,
    module: str,
    config: str,
    planner: str,
    needs_solver: bool = False,
    summary: str = "",
    label: str | None = None,
    color: str = "C7",
) -> PlannerEntry:
    """Register a planner under ``name`` (which must be new); returns its entry."""
    if not isinstance(name, str) or not name or name in PLANNERS:
        raise ValueError(f"register_planner: name {name!r} is empty or already registered")
    entry = PlannerEntry(
        name=name,
        summary=summary,
        module=module,
        config=config,
        planner=planner,
        needs_solver=needs_solver,
        label=label or name.upper(),
        color=color,
    )
    PLANNERS[name] = entry
    return entry


def unregister_planner(name: str) -> None:
    """Remove a registration (a test's toy planner)."""
    PLANNERS.pop(name, None)


register_planner(
    "tapf",
    module="toolkit.planners.tapf",
    config="TapfConfig",
    planner="TapfPlanner",
    summary="the traditional artificial potential field of the paper's Section 3.1 (Eq. 4-7)",
    label="TAPF",
    color="C0",
)
register_planner(
    "scd-sapf",
    module="toolkit.planners.scd_sapf",
    config="ScdSapfConfig",
    planner="ScdSapfPlanner",
    needs_solver=True,
    summary="the paper's method: SCD collision detection, then an annealed potential field "
    "(Eq. 20-22) minimised by a solver",
    label="SCD-SAPF",
    color="C1",
)
register_planner(
    "vo",
    module="toolkit.planners.vo",
    config="VoConfig",
    planner="VoPlanner",
    summary="velocity obstacles (Fiorini and Shiller 1998) over the tracked obstacles",
    label="VO",
    color="C2",
)
register_planner(
    "dwa",
    module="toolkit.planners.dwa",
    config="DwaConfig",
    planner="DwaPlanner",
    summary="the dynamic window approach (Fox et al. 1997) with predicted obstacles",
    label="DWA",
    color="C3",
)
register_planner(
    "sbmpc",
    module="toolkit.planners.sbmpc",
    config="SbmpcConfig",
    planner="SbmpcPlanner",
    summary="scenario-based MPC (Johansen et al. 2016): a fixed set of course and speed "
    "offsets scored over the horizon",
    label="SB-MPC",
    color="C4",
)
register_planner(
    "nmpc-eq2",
    module="toolkit.planners.nmpc_eq2",
    config="NmpcEq2Config",
    planner="NmpcEq2Planner",
    summary="a nonlinear MPC on the Eq. 2 surge-sway-yaw dynamics (CasADi, IPOPT): thrust and "
    "rudder as decisions, the Eq. 20 cost along its own trajectory",
    label="NMPC (Eq. 2)",
    color="C5",
)

DEFAULT_SOLVER = "sa"


def planner_names() -> list[str]:
    return sorted(PLANNERS)


def planner_entry(name: str, source: str = "--planner", field: str = "planner") -> PlannerEntry:
    """The entry of planner ``name``; an unknown name is a ConfigError naming ``source``."""
    if name not in PLANNERS:
        raise ConfigError(source, field, name, f"unknown planner (known: {', '.join(PLANNERS)})")
    return PLANNERS[name]


def check_solver(name: str, source: str = "--solver", field: str = "solver") -> str:
    """``name`` if it is a registered solver; else a ConfigError naming ``source``."""
    import solvers

    if name not in solvers.available():
        raise ConfigError(
            source, field, name, f"unknown solver (known: {', '.join(solvers.available())})"
        )
    return name


def search_space(planner: str, solver: str | None = None) -> tuple[dict[str, Any], ...]:
    """``tune``'s default space of a planner (and its solver): the solver's space (when the
    planner takes one), then the planner's."""
    entry = planner_entry(planner)
    out: tuple[dict[str, Any], ...] = ()
    if entry.needs_solver:
        import solvers

        out = solvers.search_space(check_solver(solver or DEFAULT_SOLVER))
    return out + entry.search_space()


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

        solver = check_solver(solver or DEFAULT_SOLVER)
        try:
            minimizer = solvers.get_minimizer(solver, dict(solver_options or {}))
        except ConfigError:
            raise
        except ValueError as exc:
            raise ConfigError(source, "solver", dict(solver_options or {}), str(exc)) from None
    else:
        solver = None
    return entry.build(cfg, minimizer), cfg, solver

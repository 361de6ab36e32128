"""Run one episode from plain dicts: the building block of every study."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pydantic import ValidationError

from studies.factory import make_planner
from toolkit.errors import from_pydantic
from toolkit.scenarios import make
from toolkit.simulation import Episode, SimConfig, run_episode


def simulate(
    scenario: str,
    *,
    planner: str,
    planner_params: Mapping[str, Any] | None = None,
    solver: str | None = None,
    solver_options: Mapping[str, Any] | None = None,
    tracker: Mapping[str, Any] | None = None,
    scenario_overrides: Mapping[str, Any] | None = None,
    sim: Mapping[str, Any] | None = None,
    seed: int = 0,
) -> tuple[Episode, dict[str, Any]]:
    """Simulate one episode; returns the episode and its metrics dict (solver filled in)."""
    from toolkit.tracking import TrackerConfig

    spec = make(scenario, dict(scenario_overrides or {}))
    pl, _, solver_name = make_planner(
        planner, planner_params, solver=solver, solver_options=solver_options, source="study"
    )
    try:
        tr = TrackerConfig.model_validate(dict(tracker or {}))
        sm = SimConfig.model_validate(dict(sim or {}))
    except ValidationError as exc:
        raise from_pydantic(exc, "study") from None
    ep = run_episode(spec, pl, tracker_config=tr, seed=seed, sim=sm)
    return ep, ep.metrics.with_solver(solver_name).to_dict()

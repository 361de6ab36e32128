"""Run one episode from plain dicts: :mod:`studies.spec` for studies that fix every setting.

:func:`simulate` builds the same :class:`studies.spec.RunSpec` as every command (one set of
defaults: tracker imm-igauss, solver sa) and runs it with :func:`studies.spec.run`. Its
``reading`` defaults to ``"none"``: a study that calls it states its scenario overrides
itself (the reproduction applies its reading sets so, and the reading's derived AUV speeds
are computed with it), whereas the commands and :func:`studies.spec.resolve` start from
the primary reading.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from toolkit.simulation import Episode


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
    reading: str = "none",
) -> tuple[Episode, dict[str, Any]]:
    """Simulate one episode; returns the episode and its metrics dict (solver, tracker and
    reading filled in)."""
    from studies.spec import Where, complete, for_scenario, run

    settings = complete(
        planner=planner,
        solver=solver,
        planner_params=planner_params,
        solver_options=solver_options,
        tracker=tracker,
        sim=sim,
        reading=reading,
        scenario_overrides=scenario_overrides,
        where=Where.under("study", ""),
    )
    return run(for_scenario(settings, scenario, seed, source="study"))  # type: ignore[no-any-return]

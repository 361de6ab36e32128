"""The reproduction's runs: one parameter set per planner, episodes and their summaries."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from studies.episodes import simulate
from studies.stats import fmt_ci, mean_ci, wilson

#: The one parameter set per planner used on every page (planner params, solver, tracker).
PLANNERS: dict[str, dict[str, Any]] = {
    "tapf": {"planner": "tapf", "planner_params": {}, "solver": None},
    "scd-sapf": {"planner": "scd-sapf", "planner_params": {}, "solver": "sa"},
}
#: The paper's state-tracking system (Section 3.2.1): IMM over three I-Gauss filters with the
#: fuzzy lambda, for both planners; every other tracker setting at its default.
TRACKER: dict[str, Any] = {"model": "imm-igauss"}


@dataclass
class Run:
    label: str
    scenario: str
    planner: str
    params: dict[str, Any]
    metrics: list[dict[str, Any]]
    episode: Any


def _run(label: str, scenario: str, planner: str, *, seeds: int = 1, **override: Any) -> Run:
    base = PLANNERS[planner]
    params = {**base["planner_params"], **override}
    ms, first = [], None
    for s in range(seeds):
        ep, m = simulate(
            scenario,
            planner=base["planner"],
            planner_params=params,
            solver=base["solver"],
            tracker=TRACKER,
            seed=s,
        )
        ms.append(m)
        first = first or ep
    return Run(label, scenario, planner, params, ms, first)


def _outcome(run: Run) -> str:
    ms = run.metrics
    if len(ms) == 1:
        m = ms[0]
        out = "success" if m["success"] else ("collision" if m["collision"] else "not captured")
        return out + (" (deadlock)" if m["deadlock"] and not m["success"] else "")
    k = sum(m["success"] for m in ms)
    return f"success {k}/{len(ms)} ({fmt_ci(*wilson(k, len(ms)))})"


def _stat(run: Run, key: str, digits: int = 3) -> str:
    return fmt_ci(*mean_ci([m[key] for m in run.metrics]), digits=digits)


def _rate(run: Run) -> float:
    return sum(m["success"] for m in run.metrics) / len(run.metrics)

"""The reproduction's runs: one parameter set per planner, episodes and their summaries."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from studies.progress import note
from studies.reproduce.readings import ReadingSet, primary_reading
from studies.spec import DEFAULT_TRACKER, Settings, Where, apply_params, complete, for_scenario, run
from studies.stats import fmt_ci, mean_ci, wilson

#: The one parameter set per planner used on every page (planner params, solver, tracker).
PLANNERS: dict[str, dict[str, Any]] = {
    "tapf": {"planner": "tapf", "planner_params": {}, "solver": None},
    "scd-sapf": {"planner": "scd-sapf", "planner_params": {}, "solver": "sa"},
}
#: The paper's state-tracking system (Section 3.2.1): IMM over three I-Gauss filters with the
#: fuzzy lambda, for both planners; every other tracker setting at its default. The same
#: object is ``auvoa run``'s default tracker.
TRACKER: dict[str, Any] = DEFAULT_TRACKER


@dataclass
class Run:
    label: str
    scenario: str
    planner: str
    params: dict[str, Any]  # the complete planner parameters it ran (the spec's settings)
    metrics: list[dict[str, Any]]
    episode: Any


def settings_for(
    planner: str,
    reading: ReadingSet,
    scenario: str | None = None,
    *,
    scenario_extra: Mapping[str, Any] | None = None,
    tracker: Mapping[str, Any] | None = None,
    **override: Any,
) -> Settings:
    """The run spec's settings of ``planner`` (a key of :data:`PLANNERS`) under ``reading``.

    The reading's planner parameters go below the run's own ``override`` (``k_rep``, a cost),
    which :func:`studies.spec.apply_params` applies as a trial's parameters; on ``scenario``,
    the reading's scenario overrides with ``scenario_extra`` on top. The reading is spelled
    out in these parameters and overrides, so the settings' reading label is ``none`` (a
    reading set of the search need not be a file).
    """
    base = PLANNERS[planner]
    over = {**reading.scenario_overrides(scenario), **(scenario_extra or {})} if scenario else {}
    settings = complete(
        planner=base["planner"],
        solver=base["solver"],
        planner_params={**base["planner_params"], **reading.planner_params(base["planner"])},
        tracker=TRACKER if tracker is None else tracker,
        reading="none",
        scenario_overrides=over,
        where=Where.under("reproduce", ""),
    )
    if override:
        settings = apply_params(
            settings, {f"planner.{k}": v for k, v in override.items()}, "reproduce"
        )
    return settings


def _run(
    label: str,
    scenario: str,
    planner: str,
    *,
    seeds: int = 1,
    reading: ReadingSet | None = None,
    scenario_extra: dict[str, Any] | None = None,
    **override: Any,
) -> Run:
    """Run ``planner`` on ``scenario`` for seeds ``0 .. seeds-1`` under ``reading``
    (``scenario_extra``: scenario overrides on top of the reading's): one
    :class:`studies.spec.RunSpec` per seed, run by :func:`studies.spec.run`."""
    reading = reading or primary_reading()
    settings = settings_for(planner, reading, scenario, scenario_extra=scenario_extra, **override)
    ms, first = [], None
    for s in range(seeds):
        note(f"{scenario} {label} seed {s}")
        ep, m = run(for_scenario(settings, scenario, s, source="reproduce"))
        ms.append(with_stop(m, ep))
        first = first or ep
    return Run(label, scenario, planner, settings.planner_params, ms, first)


def with_stop(m: dict[str, Any], ep: Any) -> dict[str, Any]:
    """``m`` with R-deadlock's ``stopped_s`` (:func:`studies.reproduce.rules.stopped_at`)."""
    from studies.reproduce.rules import stopped_at

    return {**m, "stopped_s": stopped_at(ep.rows["t"], ep.rows["auv_speed"])}


def collect_runs(
    reading: ReadingSet,
    *,
    seeds: int,
    planners: tuple[str, ...] = ("tapf", "scd-sapf"),
    scenarios: tuple[str, ...] | None = None,
    scenario_extra: dict[str, dict[str, Any]] | None = None,
) -> dict[str, Run]:
    """Every run the claims need (:data:`studies.reproduce.claims.RUNS`) under ``reading``;
    only those of ``planners`` (and ``scenarios``, default all), with ``scenario_extra``
    overrides per scenario."""
    from studies.reproduce.claims import RUNS

    names = {"tapf": "TAPF", "scd-sapf": "SCD-SAPF"}
    out = {}
    for key, (scenario, planner, extra, noisy) in RUNS.items():
        if planner not in planners or (scenarios is not None and scenario not in scenarios):
            continue
        label = names[planner] + (f" k_rep={extra['k_rep']:g}" if "k_rep" in extra else "")
        out[key] = _run(
            label,
            scenario,
            planner,
            seeds=seeds if noisy else 1,
            reading=reading,
            scenario_extra=(scenario_extra or {}).get(scenario),
            **extra,
        )
    return out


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

"""Tasks: one episode each, keyed by (variant config hash, scenario, seed).

A :class:`Task` holds only plain data, so it pickles to any executor (spawned processes,
dask workers), and :func:`run_task` is a module-level function for the same reason. The
``task_key`` is a hash of the variant's *resolved* configuration, the scenario name, the
scenario's content and the seed: a rerun recognises finished work even if variants were
renamed or reordered, and a changed scenario file or default is not mistaken for a finished
task.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from studies.spec import Settings
from studies.sweep.config import Study, Variant, stable_hash
from toolkit.metrics import EpisodeMetrics

#: Columns of a result row, in order: the task's identity, then every metric.
#: ``tracker`` (its model) and ``reading`` name what the episode ran under.
ID_COLUMNS = ("task_key", "variant", "planner", "solver", "tracker", "reading", "scenario", "seed")
_METRIC_SKIP = {"scenario", "planner", "solver", "seed"}
METRIC_COLUMNS = tuple(f for f in EpisodeMetrics.__dataclass_fields__ if f not in _METRIC_SKIP)
EXTRA_COLUMNS = ("scenario_id", "config_hash")
COLUMNS = ID_COLUMNS + METRIC_COLUMNS + EXTRA_COLUMNS


@dataclass(frozen=True)
class Task:
    """One episode of a study (plain, picklable data)."""

    task_key: str
    order: int
    variant: str
    config_hash: str
    planner: str
    solver: str | None
    planner_params: dict[str, Any]
    solver_options: dict[str, Any]
    tracker: dict[str, Any]
    scenario_overrides: dict[str, Any]
    sim: dict[str, Any]
    scenario: str
    seed: int
    reading: str = "none"

    def settings(self) -> Settings:
        """The task's (complete) settings as a :class:`studies.spec.Settings`."""
        return Settings(
            planner=self.planner,
            solver=self.solver,
            planner_params=self.planner_params,
            solver_options=self.solver_options,
            tracker=self.tracker,
            sim=self.sim,
            reading=self.reading,
            scenario_overrides=self.scenario_overrides,
        )


def scenario_hash(name: str) -> str:
    """Hash of a scenario's raw content (what the name resolves to now)."""
    from toolkit.scenarios import load_raw

    raw, _ = load_raw(name)
    return stable_hash(raw)


def task_key(config_hash: str, scenario: str, scenario_sha: str, seed: int) -> str:
    return stable_hash(
        {"config": config_hash, "scenario": scenario, "content": scenario_sha, "seed": seed}
    )


def expand_tasks(study: Study) -> list[Task]:
    """Every task of the study, in grid order: variants x scenarios x seeds."""
    shas = {s: scenario_hash(s) for s in study.scenarios}
    tasks: list[Task] = []
    for v in study.variants:
        h = v.config_hash
        for s in study.scenarios:
            for seed in study.seeds:
                tasks.append(_task(v, h, s, shas[s], seed, len(tasks)))
    return tasks


def _task(v: Variant, h: str, scenario: str, sha: str, seed: int, order: int) -> Task:
    return task_for(v, v.name, h, scenario, sha, seed, order)


def task_for(
    s: Any, variant: str, h: str, scenario: str, sha: str, seed: int, order: int = 0
) -> Task:
    """The task of one episode of ``s`` (a ``Variant`` or a ``studies.spec.Settings``:
    anything with their planner, solver, tracker, sim, scenario-override and reading fields),
    keyed by its config hash ``h`` and the scenario's content ``sha``."""
    return Task(
        task_key=task_key(h, scenario, sha, seed),
        order=order,
        variant=variant,
        config_hash=h,
        planner=s.planner,
        solver=s.solver,
        planner_params=s.planner_params,
        solver_options=s.solver_options,
        tracker=s.tracker,
        scenario_overrides=s.scenario_overrides,
        sim=s.sim,
        scenario=scenario,
        seed=seed,
        reading=s.reading,
    )


def run_task(task: Task) -> dict[str, Any]:
    """Simulate the task's episode (:func:`studies.spec.run`) and return its result row (see
    :data:`COLUMNS`)."""
    from studies.spec import for_scenario, run

    _, m = run(for_scenario(task.settings(), task.scenario, task.seed))
    row: dict[str, Any] = {
        "task_key": task.task_key,
        "variant": task.variant,
        "planner": task.planner,
        "solver": task.solver,
        "tracker": m["tracker"],
        "reading": m["reading"],
        "scenario": task.scenario,
        "seed": task.seed,
    }
    row.update({k: m[k] for k in METRIC_COLUMNS})
    row["scenario_id"] = m["scenario"]
    row["config_hash"] = task.config_hash
    # Rows travel as JSON (journal lines); checking here names the task that broke it.
    json.dumps(row, allow_nan=False)
    return row


def run_task_safe(task: Task) -> tuple[str, dict[str, Any] | None, str | None]:
    """``(task_key, row, None)``, or ``(task_key, None, error line)`` if the episode raised."""
    try:
        return task.task_key, run_task(task), None
    except Exception as exc:  # a study keeps going; the error is recorded and retried on rerun
        first = str(exc).splitlines()[0] if str(exc) else ""
        return task.task_key, None, f"{type(exc).__name__}: {first}"


def warm_state(tasks: Sequence[Task]) -> dict[str, Any]:
    """What this process works out once for ``tasks`` and a fresh worker would work out again:
    the derived AUV speeds of the tasks' readings (each a Brent search over about ten TAPF
    episodes, ``studies.reproduce.readings.derived_speed``), searched here if not known yet.

    Plain data, for :func:`seed_warm_state` in each worker of a process pool (the serial
    executor does the same search once, in its one process). The values are the ones a worker
    would find (the search is deterministic), so rows do not change.
    """
    from studies.spec import reading_set

    seen: set[tuple[str, str]] = set()
    for t in tasks:
        if t.reading == "none" or (t.reading, t.scenario) in seen:
            continue
        seen.add((t.reading, t.scenario))
        try:
            rs = reading_set(t.reading)
            if rs is not None:
                rs.scenario_overrides(t.scenario)
        except Exception:  # the task itself fails with it and records why
            continue
    if not seen:
        return {}
    from studies.reproduce.readings import derived_speeds

    return {"derived_speeds": derived_speeds()}


def seed_warm_state(state: dict[str, Any]) -> None:
    """Take the :func:`warm_state` of a parent process (in a worker, before its first task)."""
    if state.get("derived_speeds"):
        from studies.reproduce.readings import seed_derived_speeds

        seed_derived_speeds(state["derived_speeds"])


def settings_tasks(
    settings: Settings, episodes: Sequence[tuple[str, int]], *, variant: str = "run"
) -> list[Task]:
    """Tasks of one :class:`studies.spec.Settings` on ``(scenario, seed)`` episodes (a tuning
    trial's suite), keyed as a study's tasks are."""
    h = settings.config_hash
    shas = {s: scenario_hash(s) for s, _ in episodes}
    return [
        task_for(settings, variant, h, scenario, shas[scenario], seed, i)
        for i, (scenario, seed) in enumerate(episodes)
    ]


def run_rows(
    tasks: Sequence[Task], *, executor: str = "serial", workers: int | None = None
) -> list[dict[str, Any]]:
    """The result rows of ``tasks`` in task order, without a store (a tuning trial); the
    first task that fails raises (serially: its own exception)."""
    if executor == "serial":
        return [run_task(t) for t in tasks]
    from studies.sweep.executors import iter_results

    rows: dict[str, dict[str, Any]] = {}
    by_key = {t.task_key: t for t in tasks}
    for key, row, err in iter_results(tasks, executor=executor, workers=workers):
        if row is None:
            t = by_key[key]
            raise RuntimeError(f"{t.scenario} seed {t.seed}: {err}")
        rows[key] = row
    return [rows[t.task_key] for t in tasks]

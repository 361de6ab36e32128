"""Run a study: skip finished tasks, journal each new row, consolidate into one Parquet file."""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from typing import Any

from studies.sweep.config import Study
from studies.sweep.executors import iter_results
from studies.sweep.provenance import environment, now_utc
from studies.sweep.store import ResultStore
from studies.sweep.tasks import COLUMNS, Task, expand_tasks
from toolkit.errors import ConfigError

#: How many past runs the provenance keeps (newest last).
MAX_RUN_HISTORY = 50


@dataclass
class StudyRun:
    """The outcome of :func:`run_study`."""

    study: Study
    rows: list[dict[str, Any]]
    total: int
    ran: int
    skipped: int
    errors: dict[str, str] = field(default_factory=dict)

    @property
    def complete(self) -> bool:
        return len(self.rows) == self.total

    def frame(self) -> Any:
        """The study's rows as a ``pandas.DataFrame`` (grid order)."""
        import pandas as pd

        return pd.DataFrame(self.rows, columns=list(COLUMNS))


def _provenance(
    study: Study, previous: dict[str, Any] | None, run: dict[str, Any], n_rows: int, total: int
) -> dict[str, Any]:
    runs = [*list((previous or {}).get("runs", []))[-(MAX_RUN_HISTORY - 1) :], run]
    return {
        "format": "auvoa-study/1",
        "study": study.to_dict(),
        "study_hash": study.study_hash,
        "seeds": list(study.seeds),
        "seed_entropy": study.seed_entropy,
        "environment": environment(),
        "written_utc": now_utc(),
        "rows": n_rows,
        "tasks": total,
        "complete": n_rows == total,
        "runs": runs,
    }


#: Modules the end of a run imports (the Parquet consolidation, ``studies.sweep.store``).
END_MODULES = ("pyarrow.parquet",)


def _import_for_the_end(modules: tuple[str, ...]) -> Any:
    """``idle`` of :func:`studies.sweep.executors.iter_results`: import ``modules`` while the
    workers run the episodes (Ctrl-C held back until an import is done: scipy's array-API layer
    must not be interrupted half-imported, :func:`studies.lifeline.preload_scipy`)."""

    def run() -> None:
        import importlib

        from studies.lifeline import sigint_deferred

        for name in modules:
            with sigint_deferred():
                importlib.import_module(name)

    return run


def _progress(total: int, initial: int, quiet: bool) -> Any:
    from tqdm import tqdm

    return tqdm(
        total=total,
        initial=initial,
        unit="ep",
        desc="episodes",
        file=sys.stderr,
        disable=quiet or not sys.stderr.isatty(),
        dynamic_ncols=True,
    )


def run_study(
    study: Study,
    *,
    executor: str = "serial",
    workers: int | None = None,
    scheduler: str | None = None,
    quiet: bool = False,
    prune: bool = False,
    tasks: list[Task] | None = None,
    prefetch: tuple[str, ...] = (),
) -> StudyRun:
    """Run every task of ``study`` not already in its result store.

    Finished rows are journaled as they arrive (``studies.sweep.store``); at the end, or when
    interrupted, all rows are consolidated into ``study.out``. Rows of tasks that are not in
    this study are an error unless ``prune`` (then they are dropped). A task that raises is
    recorded as an error (not a row) and retried by the next run.

    ``tasks`` replaces the study's grid (:func:`expand_tasks`) with tasks built elsewhere
    (e.g. one scenario override per task, as ``auvoa reproduce --search`` needs); the study
    then only names the store and the provenance.

    ``prefetch`` names modules the caller needs after the run (``auvoa compare``: the summary's
    ``scipy.stats``); with the process executor they are imported while the workers run the
    episodes, with the store's own (:data:`END_MODULES`), instead of after the last one.
    """
    tasks = expand_tasks(study) if tasks is None else list(tasks)
    by_key = {t.task_key: t for t in tasks}
    store = ResultStore(study.out)
    with store.locked():
        loaded = store.load()
        stale = [k for k in loaded.rows if k not in by_key]
        if stale and not prune:
            raise ConfigError(
                "--out",
                "out",
                str(study.out),
                f"holds {len(stale)} rows of tasks not in this study "
                "(another study, or changed settings): use another --out, or --prune to drop them",
            )
        done = {k: r for k, r in loaded.rows.items() if k in by_key}
        todo: list[Task] = [t for t in tasks if t.task_key not in done]
        run: dict[str, Any] = {
            "started_utc": now_utc(),
            "executor": executor,
            "workers": workers,
            "scheduler": scheduler,
            "code": environment()["code"],
            "skipped": len(done),
            "ran": 0,
            "errors": 0,
        }

        def consolidate() -> None:
            rows = [done[t.task_key] for t in tasks if t.task_key in done]
            run["finished_utc"] = now_utc()
            store.consolidate(
                rows, COLUMNS, _provenance(study, loaded.provenance, run, len(rows), len(tasks))
            )

        # Journal rows left by a killed run go into the Parquet file before anything else.
        if loaded.journal_rows or loaded.torn_lines or stale:
            consolidate()
        errors: dict[str, str] = {}
        if todo:
            bar = _progress(len(tasks), len(done), quiet)
            ok = False
            try:
                for key, row, err in iter_results(
                    todo,
                    executor=executor,
                    workers=workers,
                    scheduler=scheduler,
                    idle=_import_for_the_end(END_MODULES + tuple(prefetch)),
                ):
                    if row is not None:
                        store.append(key, row=row)
                        done[key] = row
                        run["ran"] += 1
                    else:
                        store.append(key, error=err)
                        errors[key] = err or "error"
                        run["errors"] += 1
                        bar.write(
                            f"task {by_key[key].variant} {by_key[key].scenario} "
                            f"seed {by_key[key].seed}: {err}"
                        )
                    bar.update(1)
                ok = True
            finally:
                bar.close()
                # After a failure (an unreachable --scheduler, a full disk) the file is
                # rewritten only if this run journaled something: bad input writes nothing.
                if ok or run["ran"] or run["errors"]:
                    consolidate()
        elif not study.out.exists():
            consolidate()  # an empty study file, with its provenance
    rows = [done[t.task_key] for t in tasks if t.task_key in done]
    return StudyRun(
        study=study,
        rows=rows,
        total=len(tasks),
        ran=run["ran"],
        skipped=run["skipped"],
        errors=errors,
    )

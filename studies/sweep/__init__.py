"""Sweeps: studies of planners x solvers x scenarios x seeds, with a result store that loses
nothing (``docs/studies.md``).

    from studies.sweep import load_study, run_study, summarize
    study = load_study("studies/configs/smoke.toml")
    result = run_study(study, executor="process", workers=2)
    print(format_summary(summarize(result.rows, baseline=study.baseline)))

Heavy libraries (pandas, pyarrow, dask, tqdm, matplotlib) are imported inside the functions.
"""

from __future__ import annotations

import importlib
from typing import Any

# Attributes load on first use (PEP 562), so that importing the CLI module stays fast.
_EXPORTS = {
    "COLUMNS": "studies.sweep.tasks",
    "ResultStore": "studies.sweep.store",
    "Study": "studies.sweep.config",
    "StudyConfig": "studies.sweep.config",
    "StudyRun": "studies.sweep.run",
    "Task": "studies.sweep.tasks",
    "Variant": "studies.sweep.config",
    "expand_tasks": "studies.sweep.tasks",
    "format_summary": "studies.sweep.summary",
    "load_study": "studies.sweep.config",
    "plot_summary": "studies.sweep.summary",
    "read_provenance": "studies.sweep.store",
    "read_results": "studies.sweep.store",
    "resolve_study": "studies.sweep.config",
    "run_study": "studies.sweep.run",
    "run_task": "studies.sweep.tasks",
    "summarize": "studies.sweep.summary",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

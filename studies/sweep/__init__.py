"""Sweeps: studies of planners x solvers x scenarios x seeds, with a result store that loses
nothing (``docs/studies.md``).

    from studies.sweep import load_study, run_study, summarize
    study = load_study("studies/configs/smoke.toml")
    result = run_study(study, executor="process", workers=2)
    print(format_summary(summarize(result.rows, baseline=study.baseline)))

Heavy libraries (pandas, pyarrow, dask, tqdm, matplotlib) are imported inside the functions.
"""

from studies.sweep.config import Study, StudyConfig, Variant, load_study, resolve_study
from studies.sweep.run import StudyRun, run_study
from studies.sweep.store import ResultStore, read_provenance, read_results
from studies.sweep.summary import format_summary, plot_summary, summarize
from studies.sweep.tasks import COLUMNS, Task, expand_tasks, run_task

__all__ = [
    "COLUMNS",
    "ResultStore",
    "Study",
    "StudyConfig",
    "StudyRun",
    "Task",
    "Variant",
    "expand_tasks",
    "format_summary",
    "load_study",
    "plot_summary",
    "read_provenance",
    "read_results",
    "resolve_study",
    "run_study",
    "run_task",
    "summarize",
]

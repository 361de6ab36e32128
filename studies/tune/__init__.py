"""Tuning with Optuna: resumable, multi-process, exact trial counts (``docs/tuning.md``).

    from studies.tune import load_tune, run_tune, export_best
    cfg = load_tune(None, overrides={"planner": "tapf", "suite": "paper", "trials": 50})
    res = run_tune(cfg, workers=2)
    export_best(res.study, cfg, "best.toml")

Optuna and matplotlib are imported inside the functions.
"""

from studies.tune.config import DEFAULT_SPACES, TuneConfig, load_tune, parse_storage, resolve_tune
from studies.tune.run import (
    best_trial,
    export_best,
    export_config,
    open_storage,
    open_study,
    plot_study,
    recover_stale,
    run_tune,
    work,
)
from studies.tune.suites import SUITES, suite_names

__all__ = [
    "DEFAULT_SPACES",
    "SUITES",
    "TuneConfig",
    "best_trial",
    "export_best",
    "export_config",
    "load_tune",
    "open_storage",
    "open_study",
    "parse_storage",
    "plot_study",
    "recover_stale",
    "resolve_tune",
    "run_tune",
    "suite_names",
    "work",
]

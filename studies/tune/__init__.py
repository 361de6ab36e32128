"""Tuning with Optuna: resumable, multi-process, exact trial counts (``docs/tuning.md``).

    from studies.tune import load_tune, run_tune, export_best
    cfg = load_tune(None, overrides={"planner": "tapf", "suite": "paper", "trials": 50})
    res = run_tune(cfg, workers=2)
    export_best(res.study, cfg, "best.toml")

Optuna and matplotlib are imported inside the functions.
"""

from __future__ import annotations

import importlib
from typing import Any

# Attributes load on first use (PEP 562), so that importing the CLI module stays fast.
_EXPORTS = {
    "SUITES": "studies.tune.suites",
    "TuneConfig": "studies.tune.config",
    "best_trial": "studies.tune.run",
    "default_space": "studies.tune.config",
    "export_best": "studies.tune.run",
    "export_config": "studies.tune.run",
    "load_tune": "studies.tune.config",
    "open_storage": "studies.tune.run",
    "open_study": "studies.tune.run",
    "parse_storage": "studies.tune.config",
    "plot_study": "studies.tune.run",
    "recover_stale": "studies.tune.run",
    "resolve_tune": "studies.tune.config",
    "run_tune": "studies.tune.run",
    "suite_names": "studies.tune.suites",
    "work": "studies.tune.run",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

"""Former home of the run-config resolver; everything now lives in :mod:`studies.spec`.

Kept only for the names other modules still import (``DEFAULT_TRACKER``, ``_drop_none``,
``parse_sets``, ``deep_merge``); new code imports :mod:`studies.spec`.
"""

from __future__ import annotations

from studies.spec import (
    DEFAULT_PLANNER,
    DEFAULT_TRACKER,
    SECTIONS,
    _drop_none,
    deep_merge,
    parse_sets,
    parse_value,
)

__all__ = [
    "DEFAULT_PLANNER",
    "DEFAULT_TRACKER",
    "SECTIONS",
    "_drop_none",
    "deep_merge",
    "parse_sets",
    "parse_value",
]

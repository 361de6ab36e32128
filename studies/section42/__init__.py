"""Section 4.2 of the paper: dynamic obstacle prediction (Tables 5-8, Figs. 11-12).

- :mod:`~studies.section42.study`: the study (every model x the four motion states x seeds,
  one tracker parameter set :data:`SECTION42_TRACKER`, error definitions);
- :mod:`~studies.section42.heldout`, :mod:`~studies.section42.tune_fuzzy`: the held-out
  motions and the Optuna study that chose the fuzzy lambda :data:`SECTION42_FUZZY`;
- :mod:`~studies.section42.figures`: the Fig. 11 and Fig. 12 analogues;
- :mod:`~studies.section42.page`: :func:`reproduce_page`, the reproduction page body for
  ``auvoa reproduce``.
"""

from studies.section42.page import reproduce_page
from studies.section42.study import (
    MODELS,
    MOTIONS,
    SECTION42_FUZZY,
    SECTION42_TRACKER,
    Envelope,
    ErrorSeries,
    MotionSetup,
    envelope_tracker,
    motion_setup,
    prediction_errors,
    run_study,
    scores,
)

__all__ = [
    "MODELS",
    "MOTIONS",
    "SECTION42_FUZZY",
    "SECTION42_TRACKER",
    "Envelope",
    "ErrorSeries",
    "MotionSetup",
    "envelope_tracker",
    "motion_setup",
    "prediction_errors",
    "reproduce_page",
    "run_study",
    "scores",
]

"""Obstacle state tracking (Section 3.2.1, Appendix A): motion models, Kalman filter, N-step
prediction, adaptive variance (Eq. 14-15), fuzzy lambda (Table 2), IMM and the tracker bank
used by the episode runner.

Importing this package pulls in numpy only; peer libraries are used in tests and benchmarks.
"""

from toolkit.tracking.adaptive import variance_adaptive_gauss, variance_igauss
from toolkit.tracking.bank import Estimate, Prediction, TrackerBank, TrackerConfig, make_tracker
from toolkit.tracking.fuzzy import TABLE_2, FuzzyConfig, FuzzyLambda, normalise_inputs
from toolkit.tracking.kalman import (
    GaussianState,
    UpdateResult,
    from_joint,
    log_likelihood,
    nees,
    nis,
    predict,
    predict_n,
    to_joint,
    update,
)
from toolkit.tracking.models import (
    DiscreteModel,
    block_diag_2d,
    constant_acceleration,
    constant_velocity,
    current_statistical,
    position_measurement,
    singer,
)

__all__ = [
    "TABLE_2",
    "DiscreteModel",
    "Estimate",
    "FuzzyConfig",
    "FuzzyLambda",
    "GaussianState",
    "Prediction",
    "TrackerBank",
    "TrackerConfig",
    "UpdateResult",
    "block_diag_2d",
    "constant_acceleration",
    "constant_velocity",
    "current_statistical",
    "from_joint",
    "log_likelihood",
    "make_tracker",
    "nees",
    "nis",
    "normalise_inputs",
    "position_measurement",
    "predict",
    "predict_n",
    "singer",
    "to_joint",
    "update",
    "variance_adaptive_gauss",
    "variance_igauss",
]

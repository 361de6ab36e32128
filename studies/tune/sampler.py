"""The tuning sampler's seed: per trial, so that processes sharing a study never draw alike."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from optuna.samplers import BaseSampler

__all__ = ["TrialSeededSampler", "trial_seed"]


def trial_seed(seed: int, number: int) -> int:
    """The sampler seed of trial ``number`` of a study tuned with ``--seed seed``
    (``SeedSequence([seed, number])``): distinct for every trial of the study, whichever
    process asks for it, and the same on a rerun."""
    return int(np.random.SeedSequence([int(seed), int(number)]).generate_state(1)[0])


class TrialSeededSampler(BaseSampler):
    """A sampler re-made for every trial with the seed :func:`trial_seed` gives its number.

    Several ``auvoa tune`` processes on one study with the same ``--seed`` (three machines,
    the default seed) would otherwise draw the same random start-up points: each process's
    sampler is seeded alike. Trial numbers are unique in a study, so seeding by the trial's
    number gives every trial its own draw, reproducibly. The sampler is Optuna's (TPE,
    NSGA-II), built by ``make(seed)``; this wrapper only chooses its seed in
    ``before_trial`` (Optuna's ``BaseSampler`` protocol) and passes every call through.
    """

    def __init__(self, make: Callable[[int], Any], seed: int) -> None:
        self._make = make
        self._seed = int(seed)
        self._inner = make(trial_seed(seed, 2**32 - 1))  # until the first trial

    def __getattr__(self, name: str) -> Any:  # anything else Optuna asks: the inner sampler's
        if name.startswith("__") or name in ("_inner", "_make", "_seed"):
            raise AttributeError(name)
        return getattr(self._inner, name)

    @property
    def inner(self) -> Any:
        """The Optuna sampler of the current trial."""
        return self._inner

    def reseed_rng(self) -> None:  # the seed is the trial's, not the thread's
        pass

    def before_trial(self, study: Any, trial: Any) -> None:
        self._inner = self._make(trial_seed(self._seed, trial.number))
        self._inner.before_trial(study, trial)

    def infer_relative_search_space(self, study: Any, trial: Any) -> Any:
        return self._inner.infer_relative_search_space(study, trial)

    def sample_relative(self, study: Any, trial: Any, search_space: Any) -> Any:
        return self._inner.sample_relative(study, trial, search_space)

    def sample_independent(self, study: Any, trial: Any, name: str, dist: Any) -> Any:
        return self._inner.sample_independent(study, trial, name, dist)

    def after_trial(self, study: Any, trial: Any, state: Any, values: Any) -> None:
        self._inner.after_trial(study, trial, state, values)

"""Progress of ``auvoa tune``: one line per finished trial, with the best value so far.

:class:`TrialProgress` is an Optuna callback (``callback(study, trial)``, the signature
``Study.optimize(callbacks=...)`` takes); the tuning workers call it after each ``tell``. It
holds no open stream or study, so it pickles into the worker processes, each of which prints
its own trials; the best value is read from the shared storage, so it is the study's best,
not the worker's::

    trial 12 COMPLETE  weighted 0.4321   best 0.3999 (trial 7)   13/200 complete
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class TrialProgress:
    """Print one line per finished trial to stderr.

    Parameters
    ----------
    target : int
        COMPLETE trials the run is asked for (shown as ``k/target complete``).
    worker : int or None
        Worker number, shown when several workers print to one terminal.
    """

    target: int
    worker: int | None = None

    def __call__(self, study: Any, trial: Any) -> None:
        sys.stderr.write(self.line(study, trial) + "\n")
        sys.stderr.flush()

    def line(self, study: Any, trial: Any) -> str:
        from optuna.trial import TrialState

        complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
        head = f"trial {trial.number} {trial.state.name}"
        if trial.state == TrialState.COMPLETE:
            names = study.metric_names or [f"value {i}" for i in range(len(trial.values))]
            head += "  " + ", ".join(
                f"{n} {v:.4g}" for n, v in zip(names, trial.values, strict=True)
            )
        elif trial.user_attrs.get("failed_reason"):
            head += f" ({trial.user_attrs['failed_reason']})"
        if not complete:
            best = "no complete trial yet"
        elif len(study.directions) == 1:
            b = min(complete, key=lambda t: t.values[0])
            best = f"best {b.values[0]:.4g} (trial {b.number})"
        else:
            best = f"Pareto front {len(study.best_trials)} trial(s)"
        who = f"   [worker {self.worker}]" if self.worker is not None else ""
        return f"{head}   {best}   {len(complete)}/{self.target} complete{who}"

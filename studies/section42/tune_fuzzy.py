"""Choose the I-Gauss fuzzy parameters once, with Optuna, on the held-out motions.

``python -m studies.section42.tune_fuzzy --trials 60 --seed 0`` is the command that chose
:data:`studies.section42.study.SECTION42_FUZZY`. It never runs the paper's Tables 5-8: the
objective is the Section 4.2 score (:func:`studies.section42.study.scores`: 1-step prediction
RMSE after the 10 s warm-up, the same noise and error definitions) of the study's proposed
tracker, I-Gauss + IMM, on :func:`studies.section42.heldout.heldout_motions`, with every
non-fuzzy field of the envelope tracker (:func:`studies.section42.study.envelope_tracker`)
as the study uses it.

Objective: the mean over held-out motions, axes and noise seeds of ``log RMSE`` (a geometric
mean, so that each motion counts by its relative error, not by its size).

Search space (:func:`fuzzy_from_params`), 7 parameters; Table 2's rules and the paper's
weighted-average defuzzification are kept:

- ``lambda_m`` (log-uniform, 1e-3 .. 10 s^2): the output level of M;
- ``spread`` (0 .. log 4): levels ``lambda_m exp(spread (i - 2))`` for VS .. VB;
- ``acceleration_scale`` (log-uniform, 0.1 .. 30 m/s^2), ``innovation_scale`` (0.5 .. 10);
- ``acceleration_warp``, ``innovation_warp`` (log-uniform, 1/3 .. 3): the membership peaks
  of VS .. VB at ``(0, 1/4, 1/2, 3/4, 1) ** warp``, adjacent triangles (a partition of unity,
  so some rule always fires and ``fallback`` is never used).

Sampler: ``optuna.samplers.TPESampler(seed=SEED)``; the first trial is the current default
(:func:`default_params`), so the study can only report something at least as good.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

import numpy as np

__all__ = ["current_fuzzy", "default_params", "evaluate", "fuzzy_from_params", "main", "tune"]

_PEAKS = (0.0, 0.25, 0.5, 0.75, 1.0)


def _terms(warp: float) -> list[list[float]]:
    p = [x**warp for x in _PEAKS]
    out = []
    for i in range(5):
        lo, hi = p[max(i - 1, 0)], p[min(i + 1, 4)]
        out.append([lo, p[i], p[i], hi])
    return out


def fuzzy_from_params(params: dict[str, float]) -> dict[str, Any]:
    """``FuzzyConfig`` fields from the 7 search parameters (module docstring)."""
    lm, s = float(params["lambda_m"]), float(params["spread"])
    return {
        "output_levels": [lm * math.exp(s * (i - 2)) for i in range(5)],
        "acceleration_scale": float(params["acceleration_scale"]),
        "innovation_scale": float(params["innovation_scale"]),
        "acceleration_terms": _terms(float(params["acceleration_warp"])),
        "innovation_terms": _terms(float(params["innovation_warp"])),
    }


def current_fuzzy() -> dict[str, Any]:
    """The envelope tracker's fuzzy config before tuning: ``FuzzyConfig`` defaults with the
    acceleration normalised by ``a_max``."""
    from studies.section42.study import Envelope

    return {"acceleration_scale": Envelope().a_max}


def default_params() -> dict[str, float]:
    """Search parameters closest to :func:`current_fuzzy` (the first trial): its M level, its
    B/M ratio (its levels are evenly spaced, these geometrically), its scales, no warp."""
    from studies.section42.study import Envelope

    return {
        "lambda_m": 0.10,
        "spread": math.log(0.13 / 0.10),
        "acceleration_scale": Envelope().a_max,
        "innovation_scale": 3.0,
        "acceleration_warp": 1.0,
        "innovation_warp": 1.0,
    }


def evaluate(
    fuzzy: dict[str, Any],
    *,
    n_per_kind: int = 4,
    model: str = "imm-igauss",
    extra: dict[str, Any] | None = None,
) -> dict[str, float]:
    """Held-out score of a fuzzy config: ``{"log_rmse": ..., "rmse": ...}`` (means, m)."""
    from studies.section42.heldout import NOISE_SEEDS, heldout_motions
    from studies.section42.study import (
        HORIZON,
        WARMUP_S,
        Envelope,
        envelope_tracker,
        prediction_errors,
        scores,
    )

    tracker = {**envelope_tracker(Envelope()), **(extra or {})}
    if model == "agauss":
        tracker.pop("fuzzy")
    else:
        tracker["fuzzy"] = fuzzy
    rmse = []
    for setup in heldout_motions(n_per_kind):
        s = prediction_errors(setup, model=model, seeds=NOISE_SEEDS, tracker_overrides=tracker)
        rmse.append(scores(s, horizon=HORIZON, warmup_s=WARMUP_S)["rmse"])
    r = np.asarray(rmse)
    return {"log_rmse": float(np.mean(np.log(r))), "rmse": float(np.mean(r))}


def tune(*, trials: int, seed: int, n_per_kind: int = 4) -> dict[str, Any]:
    """Run the study; the best trial's parameters, fuzzy config and score."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(sampler=optuna.samplers.TPESampler(seed=seed))
    study.enqueue_trial(default_params())

    def objective(trial: optuna.Trial) -> float:
        p = {
            "lambda_m": trial.suggest_float("lambda_m", 1e-3, 10.0, log=True),
            "spread": trial.suggest_float("spread", 0.0, math.log(4.0)),
            "acceleration_scale": trial.suggest_float("acceleration_scale", 0.1, 30.0, log=True),
            "innovation_scale": trial.suggest_float("innovation_scale", 0.5, 10.0, log=True),
            "acceleration_warp": trial.suggest_float("acceleration_warp", 1 / 3, 3.0, log=True),
            "innovation_warp": trial.suggest_float("innovation_warp", 1 / 3, 3.0, log=True),
        }
        return evaluate(fuzzy_from_params(p), n_per_kind=n_per_kind)["log_rmse"]

    study.optimize(objective, n_trials=trials)
    best = study.best_trial
    return {
        "trials": trials,
        "seed": seed,
        "n_per_kind": n_per_kind,
        "current_log_rmse": evaluate(current_fuzzy(), n_per_kind=n_per_kind)["log_rmse"],
        "first_trial_log_rmse": study.trials[0].value,
        "best_log_rmse": best.value,
        "best_trial": best.number,
        "params": best.params,
        "fuzzy": fuzzy_from_params(best.params),
    }


def _positive_int(flag: str, text: str, minimum: int) -> int:
    try:
        v = int(text)
    except ValueError:
        v = minimum - 1
    if v < minimum:
        print(f"{flag}: must be an integer >= {minimum}, got {text!r}", file=sys.stderr)
        raise SystemExit(2)
    return v


def main(argv: list[str] | None = None) -> int:
    """``python -m studies.section42.tune_fuzzy [--trials N] [--seed S] [--per-kind K]``:
    prints the result as JSON."""
    ap = argparse.ArgumentParser(prog="python -m studies.section42.tune_fuzzy")
    ap.add_argument("--trials", default="60")
    ap.add_argument("--seed", default="0")
    ap.add_argument("--per-kind", default="4")
    a = ap.parse_args(argv)
    out = tune(
        trials=_positive_int("--trials", a.trials, 1),
        seed=_positive_int("--seed", a.seed, 0),
        n_per_kind=_positive_int("--per-kind", a.per_kind, 1),
    )
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    from studies.entry import module_main

    raise SystemExit(module_main("studies.section42.tune_fuzzy", main))

"""The tuning objective: episode metrics of a suite, reduced to one number or three.

Per episode ``e`` of the suite (``docs/tuning.md``):

* ``failure_e = 1 - success_e`` (not captured within ``t_max``, or a collision);
* ``time_e = tracking_time_s / t_max`` if captured, else 1;
* ``yaw_e = max_yaw_rate_radps / yaw_limit`` (the AUV's physical yaw-rate limit).

Each term is averaged over the suite. The weighted objective is
``J = w_failure * failure + w_time * time + w_yaw * yaw`` (defaults 1.0, 0.3, 0.1: a failure
outweighs any tracking-time or yaw-rate gain, since ``time`` and ``yaw`` are at most 1); the
multi-objective run minimises ``(failure, time, yaw)`` with NSGA-II.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from functools import cache
from typing import Any

from studies.tune.config import TuneConfig, Weights


@cache
def _limits(scenario: str) -> tuple[float, float]:
    """``(t_max, yaw_limit)`` of a scenario (s, rad/s)."""
    from toolkit.scenarios import make

    spec = make(scenario)
    return spec.t_max, spec.auv.params.max_yaw_rate


def episode_terms(metrics: Mapping[str, Any], scenario: str) -> dict[str, float]:
    t_max, yaw_limit = _limits(scenario)
    tt = metrics["tracking_time_s"]
    return {
        "failure": 0.0 if metrics["success"] else 1.0,
        "time": min(1.0, tt / t_max) if metrics["captured"] and tt is not None else 1.0,
        "yaw": float(metrics["max_yaw_rate_radps"]) / yaw_limit,
    }


def weighted(terms: Mapping[str, float], w: Weights) -> float:
    return w.failure * terms["failure"] + w.time * terms["time"] + w.yaw * terms["yaw"]


def episode_rows(
    cfg: TuneConfig, params: Mapping[str, Any], *, executor: str = "serial"
) -> list[dict[str, Any]]:
    """The suite's episodes of one trial, run by the batch runner: one result row each
    (``studies.sweep.tasks.COLUMNS``: scenario, seed, tracker, reading and every metric)."""
    from studies.sweep.tasks import run_rows, settings_tasks

    tasks = settings_tasks(cfg.trial_settings(params), cfg.episodes, variant=cfg.study)
    return run_rows(tasks, executor=executor)


def evaluate(cfg: TuneConfig, params: Mapping[str, Any]) -> dict[str, Any]:
    """Run the suite with ``params`` applied; the mean terms, their weighted sum and timing."""
    sums = {"failure": 0.0, "time": 0.0, "yaw": 0.0}
    t0 = time.perf_counter()
    for row in episode_rows(cfg, params):
        for k, v in episode_terms(row, row["scenario"]).items():
            sums[k] += v
    n = len(cfg.episodes)
    terms = {k: v / n for k, v in sums.items()}
    out: dict[str, Any] = dict(terms)
    out["weighted"] = weighted(terms, cfg.weights)
    out["episodes"] = n
    out["eval_s"] = time.perf_counter() - t0
    if not all(math.isfinite(v) for v in terms.values()):
        raise ValueError(f"objective: non-finite terms {terms}")
    return out


#: The trial's user attribute that holds its result: the suite's mean ``failure``, ``time``
#: and ``yaw``, the ``weighted`` objective, the ``episodes`` count and the evaluation time
#: ``eval_s``, as one record (a journal append or an RDB update each). Studies written before
#: it kept each as its own attribute; :func:`trial_result` reads both.
RESULT_ATTR = "result"
RESULT_KEYS = ("failure", "time", "yaw", "weighted", "episodes", "eval_s")


def result_attr(result: Mapping[str, Any]) -> dict[str, Any]:
    """The value of :data:`RESULT_ATTR` for an :func:`evaluate` result."""
    return {k: result[k] for k in RESULT_KEYS}


def trial_result(trial: Any) -> dict[str, Any] | None:
    """The result of a (frozen) trial: ``{failure, time, yaw, weighted, episodes, eval_s}``
    from its :data:`RESULT_ATTR` attribute, or from the separate attributes of a study
    written before it; None for a trial without one (running, failed)."""
    attrs = trial.user_attrs
    stored = attrs.get(RESULT_ATTR)
    if isinstance(stored, Mapping):
        return {k: stored.get(k) for k in RESULT_KEYS}
    if all(k in attrs for k in ("failure", "time", "yaw")):
        return {k: attrs.get(k) for k in RESULT_KEYS}
    return None


def values(cfg: TuneConfig, result: Mapping[str, Any]) -> float | list[float]:
    """The value(s) told to Optuna."""
    if cfg.objective == "multi":
        return [result["failure"], result["time"], result["yaw"]]
    return float(result["weighted"])

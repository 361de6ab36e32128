"""Tuning workers on an RDB storage (PostgreSQL, SQLite): Optuna's own heartbeat, public API.

This is the path for workers on several machines sharing one ``postgresql://`` study
(``docs/cluster.md``). Everything that detects and redoes a dead worker's trial is Optuna's:

* The storage is ``RDBStorage(url, heartbeat_interval=H, grace_period=G,
  heartbeat_stale_trial_callback=RetryHeartbeatStaleTrialCallback(max_retry=MAX_RETRY))``
  (``RetryFailedTrialCallback`` and ``failed_trial_callback`` are the deprecated names of the
  same callback since Optuna 4.9).
* Each trial runs inside ``Study.optimize(n_trials=1)``, which beats the trial's heartbeat
  from a thread every ``H`` seconds while the objective runs, and calls
  ``optuna.storages.fail_stale_trials`` before asking: a RUNNING trial whose heartbeat is
  older than ``G`` seconds is marked FAIL and the callback adds a WAITING copy of it (same
  parameters; ``RetryHeartbeatStaleTrialCallback.retried_trial_number`` names the original),
  which the next ``ask`` of any worker takes. A worker with nothing to start calls
  ``fail_stale_trials`` itself while it waits.

Two things Optuna has no API for, done here with public API:

* **Exact COMPLETE counts with several workers, and every retry run.** ``MaxTrialsCallback``
  stops a worker after its trial; three workers each finishing a trial at once overshoot. A
  trial that passes the count check below holds one of the ``trials`` slots (user attribute
  ``counted``) until it completes, and so do its retries: a RUNNING trial, a WAITING retry,
  and a stale-failed trial whose retry the callback has not added yet (Optuna fails the trial
  and adds its copy in two steps; a worker counting in between would otherwise start a fresh
  trial in its place and the study would reach its count with the retry left WAITING). A
  worker starts a trial only while ``complete + held < trials`` or a trial is WAITING (``ask``
  takes it). A fresh trial asked in a race beyond that count is pruned before it samples (user
  attribute ``surplus``); a retry of a counted trial is never surplus (its slot was held all
  along). A retry of a trial killed before it was counted is checked like a fresh one and, if
  surplus, its WAITING copy is added back with ``Study.add_trial``, as the callback made it.
* **A worker killed between ``ask`` and its first heartbeat** leaves a RUNNING trial that
  Optuna's heartbeat never fails (no heartbeat row). The objective's first act is to record its
  worker (``worker`` user attribute with the trial number); a RUNNING trial without it after
  ``max(G, ORPHAN_MIN_S)`` seconds is failed with ``Study.tell`` (it has sampled nothing, so
  nothing is redone). The floor keeps a live worker whose ``ask`` is slow (a loaded machine,
  a sampler that takes seconds) from losing its trial.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from typing import Any

from studies.tune.config import TuneConfig

#: Times a point whose worker died is retried (Optuna's callback; then a new point is sampled).
MAX_RETRY = 3
#: Seconds before a RUNNING trial that never recorded its worker counts as orphaned, at least.
ORPHAN_MIN_S = 60.0
#: Seconds a stale-failed trial holds its slot while waiting for the callback to add its retry
#: (the worker that failed it could die in between; the slot is then given up).
PENDING_RETRY_S = 60.0
#: Attempts to open a storage while other workers create the schema of an empty database.
SCHEMA_ATTEMPTS = 5


def check_rdb_url(url: str, source: str = "--storage") -> str:
    """``url`` if SQLAlchemy can read it as a storage several workers can share; else a
    :class:`~toolkit.errors.ConfigError` naming ``source`` and the redacted URL (never the
    password): a port that is not a number, a password holding an unencoded ``@`` (SQLAlchemy
    would take its tail for the host), an in-memory SQLite database (each process, and each
    of Optuna's connections, would see its own empty database)."""
    from sqlalchemy.engine import make_url

    from studies.redact import redact_text, redact_url
    from toolkit.errors import ConfigError

    shown = redact_url(url)
    tail = url.split("://", 1)[1] if "://" in url else url
    host_part = tail.rsplit("@", 1)[-1].split("/", 1)[0].split("?", 1)[0]
    port = host_part.rsplit("]", 1)[-1].rpartition(":")[2] if ":" in host_part else ""
    if port and not port.isdigit():
        raise ConfigError(source, "storage", shown, f"port {port!r} is not a number")
    try:
        u = make_url(url)
    except Exception as exc:  # sqlalchemy.exc.ArgumentError, ValueError
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ConfigError(
            source, "storage", shown, f"not a database URL: {redact_text(reason, url)}"
        ) from None
    if u.host and "@" in u.host:
        raise ConfigError(
            source,
            "storage",
            shown,
            "the user info holds more than one '@': percent-encode an '@' of the password as %40",
        )
    if u.get_backend_name() == "sqlite" and u.database in (None, "", ":memory:"):
        raise ConfigError(
            source,
            "storage",
            shown,
            "an in-memory SQLite database cannot hold a study (it vanishes with its "
            "connection): name a file, sqlite:///tune.db",
        )
    if u.get_backend_name() == "sqlite" and "mode=memory" in str(u.query.get("mode", "")):
        raise ConfigError(
            source, "storage", shown, "an in-memory SQLite database cannot hold a study"
        )
    return url


def rdb_storage(url: str, *, heartbeat_s: int, grace_s: int) -> Any:
    """``RDBStorage`` with Optuna's heartbeat and retry of stale trials."""
    import optuna
    from optuna.storages import RDBStorage, RetryHeartbeatStaleTrialCallback

    engine: dict[str, Any] = {}
    if url.startswith("sqlite:"):
        # Concurrent SQLite writers wait (up to 60 s) for the file lock instead of failing.
        engine = {"connect_args": {"timeout": 60}}
    from sqlalchemy.exc import IntegrityError, ProgrammingError

    for attempt in range(SCHEMA_ATTEMPTS):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                return RDBStorage(
                    url,
                    engine_kwargs=engine,
                    heartbeat_interval=heartbeat_s,
                    grace_period=grace_s,
                    heartbeat_stale_trial_callback=RetryHeartbeatStaleTrialCallback(
                        max_retry=MAX_RETRY
                    ),
                )
        except (IntegrityError, ProgrammingError):
            # Machines started together on an empty database race to create Optuna's tables
            # (``duplicate key ... "studydirection"``); the loser finds them made on a retry.
            if attempt == SCHEMA_ATTEMPTS - 1:
                raise
            time.sleep(0.2 * (attempt + 1))
    raise AssertionError("unreachable")


def _fail_stale(study: Any) -> None:
    import optuna
    from optuna.storages import fail_stale_trials

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        fail_stale_trials(study)


def _history(trial: Any) -> list[int]:
    """The trial numbers this trial retries, the original first (Optuna's retry callback)."""
    import optuna
    from optuna.storages import RetryHeartbeatStaleTrialCallback

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return list(RetryHeartbeatStaleTrialCallback.retry_history(trial))


def _retried(trial: Any) -> int | None:
    """The original trial this one retries (``retried_trial_number``), or None."""
    h = _history(trial)
    return h[0] if h else None


def slots(study: Any, *, now: float | None = None) -> tuple[int, list[Any]]:
    """``(complete, held)``: the COMPLETE count and the trials holding one of the remaining
    slots (see module docstring): RUNNING and WAITING trials, and counted trials failed by the
    heartbeat whose retry is not in the study yet (for ``PENDING_RETRY_S`` at most).
    """
    from datetime import datetime

    from optuna.trial import TrialState

    trials = study.get_trials(deepcopy=False)
    now_dt = datetime.fromtimestamp(time.time() if now is None else now)
    complete = sum(t.state == TrialState.COMPLETE for t in trials)
    held = [t for t in trials if t.state in (TrialState.RUNNING, TrialState.WAITING)]
    retried = {n for t in trials for n in _history(t)}
    for t in trials:
        if (
            t.state == TrialState.FAIL
            and t.user_attrs.get("counted") == t.number
            and "failed_reason" not in t.user_attrs  # the objective raised: not retried
            and t.number not in retried
            and len(_history(t)) < MAX_RETRY  # the callback will add a retry
            and t.datetime_complete is not None
            and (now_dt - t.datetime_complete).total_seconds() < PENDING_RETRY_S
        ):
            held.append(t)
    return complete, held


def fail_orphans(study: Any, grace_s: float) -> int:
    """Fail RUNNING trials whose worker died before recording itself (see module docstring)."""
    from datetime import datetime

    from optuna.exceptions import UpdateFinishedTrialError
    from optuna.trial import TrialState

    n = 0
    now = datetime.now()
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        if (t.user_attrs.get("worker") or {}).get("trial") == t.number:
            continue
        if t.datetime_start is None or (now - t.datetime_start).total_seconds() < grace_s:
            continue
        try:
            study.tell(t.number, state=TrialState.FAIL)
        except (UpdateFinishedTrialError, ValueError, RuntimeError):
            continue  # another worker failed it first, or it was just recorded
        n += 1
    return n


def suggest_all(trial: Any, dists: dict[str, Any]) -> dict[str, Any]:
    """Sample every parameter of the space with the ``Trial.suggest_*`` calls."""
    from optuna.distributions import CategoricalDistribution, IntDistribution

    out: dict[str, Any] = {}
    for name, d in dists.items():
        if isinstance(d, CategoricalDistribution):
            out[name] = trial.suggest_categorical(name, list(d.choices))
        elif isinstance(d, IntDistribution):
            out[name] = trial.suggest_int(name, d.low, d.high, step=d.step, log=d.log)
        else:
            out[name] = trial.suggest_float(name, d.low, d.high, step=d.step, log=d.log)
    return out


def _give_back(study: Any, number: int) -> None:
    """A surplus trial that was a retry: add its WAITING copy back (as the callback made it)."""
    import optuna
    from optuna.trial import TrialState

    frozen = study.get_trials(deepcopy=True)[number]
    if _retried(frozen) is None:
        return
    user = {k: v for k, v in frozen.user_attrs.items() if k != "worker"}
    study.add_trial(
        optuna.trial.create_trial(
            state=TrialState.WAITING,
            params=frozen.params,
            distributions=frozen.distributions,
            user_attrs=user,
            system_attrs=frozen.system_attrs,
        )
    )


def work_rdb(
    cfg: TuneConfig,
    study: Any,
    *,
    identity: dict[str, Any],
    grace_s: float,
    stats: Any,
    limit: int,
    poll_s: float,
    evaluate: Callable[[Any], dict[str, Any]],
) -> Any:
    """Run trials until the study has ``cfg.trials`` COMPLETE trials (see module docstring).

    ``evaluate(params)`` runs the objective suite; its result's ``value`` is told to Optuna and
    the other fields become user attributes.
    """
    import optuna
    from optuna.trial import TrialState

    from studies.tune.config import distributions as _distributions

    dists = _distributions(cfg)
    last_error: list[BaseException] = []

    def objective(trial: Any) -> Any:
        trial.set_user_attr("worker", {**identity, "trial": trial.number})
        frozen = study.get_trials(deepcopy=False)[trial.number]
        inherited = trial.user_attrs.get("counted")
        if not (_retried(frozen) is not None and inherited in _history(frozen)):
            # A fresh trial (or the retry of one killed before it was counted): it runs if the
            # slots held by others ahead of it leave one free.
            complete, held = slots(study)
            # Ahead of it: every other holder except a fresh trial asked after it that has not
            # passed this check yet (that one defers to this one).
            ahead = sum(
                t.number < trial.number
                or t.state != TrialState.RUNNING
                or _retried(t) is not None
                or t.user_attrs.get("counted") == t.number
                for t in held
                if t.number != trial.number
            )
            if complete + ahead >= cfg.trials:
                _give_back(study, trial.number)
                trial.set_user_attr("surplus", True)
                stats.surplus += 1
                raise optuna.TrialPruned("surplus: the remaining trials run elsewhere")
        trial.set_user_attr("counted", trial.number)
        params = suggest_all(trial, dists)
        try:
            result = evaluate(params)
        except Exception as exc:  # a bad point fails its trial, not the run
            trial.set_user_attr("failed_reason", f"{type(exc).__name__}: {str(exc)[:200]}")
            last_error[:] = [exc]
            raise
        for k, v in result.items():
            if k != "value":
                trial.set_user_attr(k, v)
        return result["value"]

    while True:
        _fail_stale(study)
        stats.recovered += fail_orphans(study, max(grace_s, ORPHAN_MIN_S))
        complete, held = slots(study)
        if complete >= cfg.trials:
            return stats
        waiting = any(t.state == TrialState.WAITING for t in held)
        if complete + len(held) >= cfg.trials and not waiting:
            # The last trials run elsewhere; wait (they may still die). A WAITING trial holds
            # a slot too, but is this worker's to take: ``ask`` pops it.
            time.sleep(poll_s)
            continue
        last_error.clear()
        before = stats.surplus
        study.optimize(objective, n_trials=1, catch=(Exception,), gc_after_trial=False)
        if last_error:
            stats.failed += 1
            if stats.failed >= limit:
                exc = last_error[0]
                raise RuntimeError(
                    f"tune worker: {stats.failed} failed trials (last: {exc})"
                ) from exc
        elif stats.surplus == before:
            stats.complete += 1

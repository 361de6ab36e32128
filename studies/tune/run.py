"""Optuna tuning runs that survive ``kill -9``: workers, stale-trial recovery, exact counts.

On an RDB storage (``postgresql://``, ``sqlite:///``) a dead worker's trial is failed and
retried by Optuna's own heartbeat (:mod:`studies.tune.rdb`). Optuna has no heartbeat for the
journal file, the default storage; there this module's protocol does the same, with public
Optuna API (``docs/tuning.md``):

* Every worker asks for a trial with the whole space as ``fixed_distributions``, so a trial's
  parameters are in the storage from the moment it is RUNNING. It records its worker
  (host, PID, process start time) in the trial and refreshes a ``heartbeat`` user attribute
  (``BaseStorage.set_trial_user_attr``) every :data:`HEARTBEAT_S` seconds while the episodes
  run (the first beat comes one interval after the start; until then the start counts).
* A RUNNING trial is *stale* when its worker process is gone (same host: checked in
  ``/proc``, which also catches PID reuse and zombies) or, for workers on other hosts, when its
  heartbeat is older than ``stale_after`` seconds.
* A stale trial is marked FAIL (user attribute ``failed_reason = "worker died"``) and its
  parameters are re-enqueued with ``Study.enqueue_trial`` (user attribute ``retry_of``), so
  the point is evaluated exactly once more.
* Workers count COMPLETE trials, not attempts: a worker asks for a new trial only while
  ``complete + running < trials``; a trial asked in a race beyond that count is given back
  (a retry's parameters re-enqueued, the trial marked FAIL as ``surplus``).
  The run ends with exactly ``trials`` COMPLETE trials.
"""

from __future__ import annotations

import contextlib
import os
import socket
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from studies.redact import redact_text
from studies.redact import redact_url as redact_storage
from studies.tune.config import TuneConfig, parse_storage
from studies.tune.config import distributions as _distributions
from toolkit.errors import ConfigError, ReportedError

#: Seconds between heartbeats of a running trial (Optuna's ``heartbeat_interval`` on RDB).
HEARTBEAT_S = 10
#: A RUNNING trial of another host (any trial, on RDB: Optuna's ``grace_period``) is stale
#: after this many seconds without a heartbeat.
STALE_AFTER_S = 120
#: A RUNNING trial that never recorded its worker is orphaned after this many seconds: a live
#: worker records itself milliseconds after ``ask``, so only a kill in between leaves one.
ORPHAN_AFTER_S = 10.0
#: Seconds a worker waits when the remaining trials are all running elsewhere.
POLL_S = 0.5
#: Seconds after which a journal-file lock left by a killed worker is broken.
JOURNAL_LOCK_GRACE_S = 5
CONFIG_ATTR = "auvoa.tune_config"
IDENTITY_ATTR = "auvoa.identity"


# --------------------------------------------------------------------------- storage
def open_storage(
    url: str, *, heartbeat_s: float = HEARTBEAT_S, stale_after: float = STALE_AFTER_S
) -> Any:
    """An Optuna storage for ``url`` (see :func:`studies.tune.config.parse_storage`); an RDB
    storage beats trial heartbeats every ``heartbeat_s`` and fails trials silent for
    ``stale_after`` seconds (whole seconds, rounded up)."""
    import math

    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileOpenLock

    from studies.tune.journal import RepairingJournalFileBackend, quiet_broken_locks
    from studies.tune.rdb import rdb_storage

    kind, target = parse_storage(url)
    if kind == "journal":
        path = Path(target)
        path.parent.mkdir(parents=True, exist_ok=True)
        # The open(O_EXCL) lock is the one optuna-dashboard uses for journal files too. A
        # worker killed while holding it leaves the lock file behind; it is broken after
        # JOURNAL_LOCK_GRACE_S (Optuna's default is 30 s; an append holds it for milliseconds).
        # Every append first repairs a tail torn by a crash (studies.tune.journal).
        lock = JournalFileOpenLock(str(path), grace_period=JOURNAL_LOCK_GRACE_S)
        quiet_broken_locks()
        return JournalStorage(RepairingJournalFileBackend(str(path), lock_obj=lock))
    try:
        return rdb_storage(
            target,
            heartbeat_s=max(1, math.ceil(heartbeat_s)),
            grace_s=max(1, math.ceil(stale_after)),
        )
    except ImportError as exc:  # postgresql:// without its driver (psycopg2, ...)
        raise ConfigError(
            "--storage",
            "storage",
            redact_storage(url),
            redact_text(f"needs a database driver that is not installed ({exc})", url),
        ) from None
    except Exception as exc:  # sqlalchemy's OperationalError, ArgumentError: bad URL or server
        if type(exc).__module__.split(".")[0] != "sqlalchemy":
            raise
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        reason = redact_text(reason, url)  # the URL, and the password as the driver prints it
        raise ConfigError(
            "--storage", "storage", redact_storage(url), f"cannot open: {reason}"
        ) from None


def _sampler(cfg: TuneConfig, worker: int = 0, n_existing: int = 0) -> Any:
    """The study's sampler: TPE (multivariate) or NSGA-II, seeded per trial from
    ``(cfg.seed, trial number)`` (:class:`studies.tune.sampler.TrialSeededSampler`), so that no two trials draw
    alike, whichever worker or process asks, and a rerun draws the same. ``worker`` and
    ``n_existing`` are kept for callers; the trial number already tells them apart."""
    import optuna

    from studies.tune.sampler import TrialSeededSampler

    if cfg.objective == "multi":

        def make(seed: int) -> Any:
            return optuna.samplers.NSGAIISampler(seed=seed)
    else:

        def make(seed: int) -> Any:
            return optuna.samplers.TPESampler(seed=seed, multivariate=True)

    return TrialSeededSampler(make, cfg.seed)


def _directions(cfg: TuneConfig) -> list[Any]:
    return ["minimize"] * (3 if cfg.objective == "multi" else 1)


def open_study(
    cfg: TuneConfig,
    *,
    resume: bool,
    worker: int = 0,
    create: bool = True,
    storage: Any = None,
) -> Any:
    """Create the study, or load it (``resume``); a mismatched configuration is an error.

    ``storage``: an open storage of ``cfg.storage`` (default: :func:`open_storage`)."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    if storage is None:
        storage = open_storage(cfg.storage)
    names = {
        s.study_name for s in optuna.get_all_study_summaries(storage, include_best_trial=False)
    }
    exists = cfg.study in names
    if exists and not resume and create:
        raise ConfigError(
            "--study",
            "study",
            cfg.study,
            f"already exists in {redact_storage(cfg.storage)}: use --resume to continue it",
        )
    if not exists:
        if not create:
            raise ConfigError(
                "--study", "study", cfg.study, f"not found in {redact_storage(cfg.storage)}"
            )
        study = optuna.create_study(
            study_name=cfg.study,
            storage=storage,
            directions=_directions(cfg),
            sampler=_sampler(cfg, worker),
            load_if_exists=True,  # another worker may have created it a moment ago
        )
        if CONFIG_ATTR not in study.user_attrs:
            study.set_user_attr(IDENTITY_ATTR, cfg.identity_hash)
            study.set_user_attr(CONFIG_ATTR, cfg.to_json())
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                multi = cfg.objective == "multi"
                study.set_metric_names(["failure", "time", "yaw"] if multi else ["weighted"])
        return study
    sid = storage.get_study_id_from_name(cfg.study)
    n_existing = len(storage.get_all_trials(sid, deepcopy=False))
    study = optuna.load_study(
        study_name=cfg.study, storage=storage, sampler=_sampler(cfg, worker, n_existing)
    )
    stored = study.user_attrs.get(IDENTITY_ATTR)
    if stored is not None and stored != cfg.identity_hash:
        old = study.user_attrs.get(CONFIG_ATTR, {})
        diff = [k for k, v in cfg.identity().items() if old.get(k) != v]
        raise ConfigError(
            "--study",
            "study",
            cfg.study,
            f"was created with a different configuration (differs in: {', '.join(diff) or '?'})",
        )
    return study


# --------------------------------------------------------------------------- liveness
def _proc_stat(pid: int) -> tuple[str, int] | None:
    """``(state, start time in clock ticks)`` of a process, or None if it does not exist."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2 :].split()
    return fields[0], int(fields[19])


def worker_identity() -> dict[str, Any]:
    """Host, PID, process start time and the code version (recorded with each trial)."""
    from studies.sweep.provenance import code_version

    st = _proc_stat(os.getpid())
    code = code_version()
    return {
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "start": st[1] if st else None,
        "code": code["git_describe"] or code["auvoa"],
    }


def _worker_alive(
    info: Mapping[str, Any] | None, heartbeat: float | None, started: float, stale_after: float
) -> bool:
    """Whether the worker that runs a trial is still there (see the module docstring).

    ``started``: the trial's start (POSIX time); a trial killed between ``ask`` and recording
    its worker has neither worker nor heartbeat, and is orphaned after :data:`ORPHAN_AFTER_S`.
    A trial of another host that recorded its worker but has not beaten yet (the first beat
    comes ``heartbeat_s`` after the start) counts from its start.
    """
    if info and info.get("host") == socket.gethostname() and Path("/proc/self/stat").exists():
        st = _proc_stat(int(info["pid"]))
        if st is None or st[0] in ("Z", "X"):
            return False
        return info.get("start") is None or st[1] == info["start"]
    if heartbeat is None:
        if not info:
            return time.time() - started < min(stale_after, ORPHAN_AFTER_S)
        heartbeat = started  # its worker recorded itself just after the start
    return time.time() - heartbeat < stale_after


def _trial_id(storage: Any, study: Any, number: int) -> int:
    sid = storage.get_study_id_from_name(study.study_name)
    return int(storage.get_trial_id_from_study_id_trial_number(sid, number))


def recover_stale(study: Any, storage: Any, *, stale_after: float = STALE_AFTER_S) -> list[int]:
    """Mark stale RUNNING trials FAIL and re-enqueue their parameters; their numbers.

    ``storage``: the study's storage (a journal storage: see the module docstring)."""
    from optuna.exceptions import UpdateFinishedTrialError
    from optuna.trial import TrialState

    recovered = []
    here = (socket.gethostname(), os.getpid())
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        started = t.datetime_start.timestamp() if t.datetime_start else time.time()
        info = t.user_attrs.get("worker") or {}
        mine = (info.get("host"), info.get("pid")) == here
        # A trial of this very process that it is not evaluating was left by an exception
        # (a full disk) in an earlier run_tune here: its worker is gone although the PID lives.
        if mine and (study.study_name, t.number) in _EVALUATING:
            continue
        if not mine and _worker_alive(
            t.user_attrs.get("worker"), t.user_attrs.get("heartbeat"), started, stale_after
        ):
            continue
        try:
            storage.set_trial_user_attr(
                _trial_id(storage, study, t.number), "failed_reason", "worker died"
            )
            study.tell(t.number, state=TrialState.FAIL)
        except (UpdateFinishedTrialError, RuntimeError, ValueError):
            continue  # another worker recovered it first, or it just finished
        if t.params:
            study.enqueue_trial(dict(t.params), user_attrs={"retry_of": t.number})
        recovered.append(t.number)
    return recovered


# --------------------------------------------------------------------------- worker
#: (study, trial number) this process is evaluating right now (see recover_stale).
_EVALUATING: set[tuple[str, int]] = set()


class _Heartbeat:
    """One worker's heartbeat: a single thread for all of the worker's trials, which refreshes
    the ``heartbeat`` user attribute of the trial being evaluated every ``every`` seconds.

    A thread per trial (started before and joined after each evaluation) cost a thread start
    and a wake-up-and-join per trial, 0.1-4 ms on a loaded 2-core machine: a visible part of
    the per-trial overhead (``auvoa bench --only tune-trial-overhead``). Here a trial only
    sets the current trial under a lock; the beat writes under the same lock, so when
    :meth:`trial` returns no beat of that trial is in flight.
    """

    def __init__(self, storage: Any, every: float) -> None:
        self._storage = storage
        self._every = float(every)
        self._lock = threading.Lock()
        self._current: int | None = None
        self._since = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _run(self) -> None:
        wait = self._every
        while not self._stop.wait(wait):
            with self._lock:
                if self._current is None:
                    wait = self._every
                    continue
                wait = self._since + self._every - time.monotonic()
                if wait > 0:  # the trial started less than ``every`` ago (or just beat)
                    continue
                self._since = time.monotonic()
                wait = self._every
                with contextlib.suppress(Exception):  # a finished trial refuses updates
                    self._storage.set_trial_user_attr(self._current, "heartbeat", time.time())

    @contextlib.contextmanager
    def trial(self, trial_id: int) -> Iterator[None]:
        """Beat for ``trial_id`` while the block runs (the first beat ``every`` s after entry)."""
        if self._thread is None:
            self._thread = threading.Thread(
                target=self._run, name="auvoa-tune-heartbeat", daemon=True
            )
            self._thread.start()
        with self._lock:
            self._current, self._since = trial_id, time.monotonic()
        try:
            yield
        finally:
            with self._lock:
                self._current = None

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None


@dataclass
class WorkerStats:
    complete: int = 0
    failed: int = 0
    surplus: int = 0
    recovered: int = 0


#: Seconds a trial failed as "worker died" holds its slot while its retry is not enqueued yet
#: (the recoverer fails it, then enqueues its copy; it could die in between).
PENDING_RETRY_S = 60.0


def _root(t: Any, by_number: Mapping[int, Any]) -> int:
    """The first trial of the retry chain ``t`` belongs to (``retry_of`` links): the slot key."""
    seen = set()
    while "retry_of" in t.user_attrs and t.number not in seen:
        seen.add(t.number)
        prev = by_number.get(int(t.user_attrs["retry_of"]))
        if prev is None:
            return int(t.user_attrs["retry_of"])
        t = prev
    return int(t.number)


def _counts(study: Any, *, now: float | None = None) -> tuple[int, list[tuple[int, Any]]]:
    """``(complete, held)`` on a journal storage: the RDB slot rule (:func:`studies.tune.rdb.slots`).

    ``held``: ``(key, trial)`` of every trial holding one of the remaining slots: RUNNING and
    WAITING trials, and a trial failed as "worker died" whose retry is not in the study yet
    (for :data:`PENDING_RETRY_S` at most), which closes the window between the recoverer's
    FAIL and its ``enqueue_trial``. ``key``: the first trial of its retry chain, so a retry
    keeps the place of the trial it redoes (a lower key goes first).
    """
    from datetime import datetime

    from optuna.trial import TrialState

    trials = study.get_trials(deepcopy=False)
    by_number = {t.number: t for t in trials}
    now_dt = datetime.fromtimestamp(time.time() if now is None else now)
    complete = sum(t.state == TrialState.COMPLETE for t in trials)
    retried = {int(t.user_attrs["retry_of"]) for t in trials if "retry_of" in t.user_attrs}
    held = []
    for t in trials:
        if t.state in (TrialState.RUNNING, TrialState.WAITING) or (
            t.state == TrialState.FAIL
            and t.user_attrs.get("failed_reason") == "worker died"
            and t.params
            and t.number not in retried
            and t.datetime_complete is not None
            and (now_dt - t.datetime_complete).total_seconds() < PENDING_RETRY_S
        ):
            held.append((_root(t, by_number), t))
    return complete, held


def _ahead(held: list[tuple[int, Any]], key: int, number: int) -> int:
    """Slots held before the trial of slot key ``key`` (trial ``number``): a lower key, or the
    same key and a lower trial number."""
    return sum((k, t.number) < (key, number) for k, t in held if t.number != number)


def work(
    cfg: TuneConfig,
    *,
    worker: int = 0,
    resume: bool = True,
    stale_after: float = STALE_AFTER_S,
    heartbeat_s: float = HEARTBEAT_S,
    max_failures: int | None = None,
    callbacks: Sequence[Callable[[Any, Any], None]] = (),
) -> WorkerStats:
    """One worker: run trials until the study has ``cfg.trials`` COMPLETE trials.

    ``callbacks``: Optuna-style ``callback(study, frozen_trial)``, called after each of this
    worker's trials is told COMPLETE or FAIL (e.g. :class:`studies.tune.progress.TrialProgress`).
    """
    from optuna.trial import TrialState

    from studies.tune.objective import RESULT_ATTR, evaluate, result_attr, values

    storage = open_storage(cfg.storage, heartbeat_s=heartbeat_s, stale_after=stale_after)
    study = open_study(cfg, resume=resume, worker=worker, storage=storage)
    me = worker_identity()
    stats = WorkerStats()
    limit = max_failures if max_failures is not None else max(10, cfg.trials)
    if parse_storage(cfg.storage)[0] == "rdb":
        from studies.tune.rdb import work_rdb

        def run(params: Mapping[str, Any]) -> dict[str, Any]:
            result = evaluate(cfg, params)
            return {RESULT_ATTR: result_attr(result), "value": values(cfg, result)}

        return work_rdb(
            cfg,
            study,
            identity={k: me[k] for k in ("host", "pid", "code")},
            grace_s=stale_after,
            stats=stats,
            limit=limit,
            poll_s=POLL_S,
            evaluate=run,
        )
    from optuna.trial import TrialState as _TS

    dists = _distributions(cfg)
    beat = _Heartbeat(storage, heartbeat_s)
    try:
        while True:
            stats.recovered += len(recover_stale(study, storage, stale_after=stale_after))
            complete, held = _counts(study)
            if complete >= cfg.trials:
                return stats
            waiting = [(k, t) for k, t in held if t.state == _TS.WAITING]
            if waiting:  # ask takes the oldest WAITING trial: would it have a slot?
                k0, t0 = min(waiting, key=lambda kt: kt[1].number)
                free = complete + _ahead(held, k0, t0.number) < cfg.trials
            else:
                free = complete + len(held) < cfg.trials
            if not free:
                time.sleep(POLL_S)  # the last trials run elsewhere; wait (they may still fail)
                continue
            trial = study.ask(fixed_distributions=dists)
            complete, held = _counts(study)
            key = next((k for k, t in held if t.number == trial.number), trial.number)
            if complete + _ahead(held, key, trial.number) >= cfg.trials:
                if "retry_of" in trial.user_attrs:  # a dead worker's point: give it back
                    study.enqueue_trial(dict(trial.params), user_attrs=dict(trial.user_attrs))
                trial.set_user_attr("surplus", True)
                study.tell(trial, state=TrialState.FAIL)
                stats.surplus += 1
                continue
            trial.set_user_attr("worker", me)  # its start is the first sign of life
            _EVALUATING.add((study.study_name, trial.number))
            try:
                try:
                    with beat.trial(_trial_id(storage, study, trial.number)):
                        result = evaluate(cfg, trial.params)
                except Exception as exc:  # a bad point fails its trial, not the run
                    trial.set_user_attr("failed_reason", f"{type(exc).__name__}: {str(exc)[:200]}")
                    frozen = study.tell(trial, state=TrialState.FAIL)
                    for cb in callbacks:
                        cb(study, frozen)
                    stats.failed += 1
                    if stats.failed >= limit:
                        raise RuntimeError(
                            f"tune worker {worker}: {stats.failed} failed trials (last: {exc})"
                        ) from exc
                    continue
                trial.set_user_attr(RESULT_ATTR, result_attr(result))  # one record
                frozen = study.tell(trial, values(cfg, result))
            finally:
                _EVALUATING.discard((study.study_name, trial.number))
            for cb in callbacks:
                cb(study, frozen)
            stats.complete += 1
    finally:
        beat.close()


def _worker_main(
    cfg: TuneConfig,
    worker: int,
    stale_after: float,
    heartbeat_s: float,
    root_pid: int,
    callbacks: Sequence[Any] = (),
) -> None:
    from studies.lifeline import worker_init

    worker_init(root_pid)  # dies with the parent, leaves Ctrl-C to it
    try:
        work(
            cfg,
            worker=worker,
            resume=True,
            stale_after=stale_after,
            heartbeat_s=heartbeat_s,
            callbacks=callbacks,
        )
    except (OSError, ValueError) as exc:  # a full disk, a bad setting: the user's to fix
        text = f"{exc.filename}: {exc.strerror}" if isinstance(exc, OSError) else str(exc)
        sys.stderr.write(f"auvoa tune: worker {worker}: {text.splitlines()[0]}\n")
        raise SystemExit(2) from None
    except Exception as exc:
        sys.stderr.write(f"auvoa tune: worker {worker}: {type(exc).__name__}: {exc}\n")
        raise SystemExit(1) from None


# --------------------------------------------------------------------------- run
@dataclass
class TuneResult:
    study: Any
    complete: int
    failed: int
    recovered: int
    attempts: int


def summary_counts(study: Any) -> dict[str, int]:
    from optuna.trial import TrialState

    trials = study.get_trials(deepcopy=False)
    return {
        "complete": sum(t.state == TrialState.COMPLETE for t in trials),
        "failed": sum(
            t.state == TrialState.FAIL and not t.user_attrs.get("surplus") for t in trials
        ),
        "recovered": sum(t.user_attrs.get("failed_reason") == "worker died" for t in trials),
        "running": sum(t.state == TrialState.RUNNING for t in trials),
        "attempts": len(trials),
    }


def run_tune(
    cfg: TuneConfig,
    *,
    workers: int = 1,
    resume: bool = False,
    stale_after: float = STALE_AFTER_S,
    heartbeat_s: float = HEARTBEAT_S,
    progress: bool = False,
) -> TuneResult:
    """Create (or, with ``resume``, continue) the study and run ``workers`` worker processes
    until it has ``cfg.trials`` COMPLETE trials.

    ``heartbeat_s``, ``stale_after``: seconds between a running trial's heartbeats, and of
    silence after which its worker counts as dead (module docstring). ``progress``: a line
    per finished trial on stderr (:class:`studies.tune.progress.TrialProgress`)."""
    import multiprocessing

    from studies.lifeline import check_workers
    from studies.tune.progress import TrialProgress

    check_workers(workers, "--workers")
    for flag, v in (("--heartbeat", heartbeat_s), ("--grace", stale_after)):
        if not v > 0:
            raise ConfigError(flag, flag[2:], v, "must be > 0 seconds")
    kind, target = parse_storage(cfg.storage)
    journal = kind == "journal"
    if resume and journal and not Path(target).exists():
        raise ConfigError("--resume", "study", cfg.study, f"no journal {target} to resume")
    storage = open_storage(cfg.storage, heartbeat_s=heartbeat_s, stale_after=stale_after)
    if resume:
        import optuna

        summaries = optuna.get_all_study_summaries(storage, include_best_trial=False)
        if cfg.study not in {s.study_name for s in summaries}:
            raise ConfigError(
                "--resume",
                "study",
                cfg.study,
                f"no such study in {redact_storage(cfg.storage)} to resume",
            )
    # Creates the study, or checks the configuration.
    study = open_study(cfg, resume=resume, storage=storage)
    enqueue_default(study, cfg)  # trial 0: the default settings (only in an empty study)
    if resume and journal:
        recover_stale(study, storage, stale_after=stale_after)
    if workers == 1:
        cbs = [TrialProgress(cfg.trials)] if progress else []
        work(
            cfg,
            worker=0,
            resume=True,
            stale_after=stale_after,
            heartbeat_s=heartbeat_s,
            callbacks=cbs,
        )
    else:
        import signal

        from studies.lifeline import end_processes

        ctx = multiprocessing.get_context("spawn")
        procs = [
            ctx.Process(
                target=_worker_main,
                args=(
                    cfg,
                    k,
                    stale_after,
                    heartbeat_s,
                    os.getpid(),
                    [TrialProgress(cfg.trials, k)] if progress else [],
                ),
                name=f"auvoa-tune-{k}",
            )
            for k in range(workers)
        ]
        # Started with SIGINT ignored (a spawned Python keeps that), so a Ctrl-C while they
        # import prints nothing; this process answers it and ends them.
        main = threading.current_thread() is threading.main_thread()
        old = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
        try:
            for p in procs:
                p.start()
        finally:
            if main:
                signal.signal(signal.SIGINT, old)
        try:
            for p in procs:
                p.join()
        except BaseException:
            end_processes(procs)
            with contextlib.suppress(Exception):  # their RUNNING trials are retried on resume
                if journal:
                    recover_stale(study, storage, stale_after=stale_after)
            raise
        bad = [p.exitcode for p in procs if p.exitcode != 0]
        if bad:
            # Each worker said why on stderr; the exit status is the worst of theirs.
            status = 2 if set(bad) == {2} else 1
            raise ReportedError(f"{len(bad)} tune worker(s) failed (exit codes {bad})", status)
    study = open_study(cfg, resume=True)
    c = summary_counts(study)
    return TuneResult(study, c["complete"], c["failed"], c["recovered"], c["attempts"])


# --------------------------------------------------------------------------- results
def best_trial(study: Any, cfg: TuneConfig) -> Any:
    """The best COMPLETE trial: the minimum of the weighted objective, which for a
    multi-objective study is taken over its Pareto front (``study.best_trials``)."""
    from studies.tune.objective import weighted

    if cfg.objective != "multi":
        return study.best_trial
    front = study.best_trials
    if not front:
        raise ConfigError("--study", "study", cfg.study, "has no complete trials")
    return min(
        front,
        key=lambda t: weighted(
            {"failure": t.values[0], "time": t.values[1], "yaw": t.values[2]}, cfg.weights
        ),
    )


def export_config(study: Any, cfg: TuneConfig) -> dict[str, Any]:
    """The best trial's settings as a run config (``auvoa run --config`` / compare variants):
    complete, reading named, so it replays the trial exactly (:meth:`TuneConfig.export_doc`)."""
    return cfg.export_doc(best_trial(study, cfg).params)


def export_best(study: Any, cfg: TuneConfig, path: str | Path) -> Path:
    """Write :func:`export_config` as TOML (atomically), with the trial's provenance."""
    import tomli_w

    from studies.atomic import write_text_atomic
    from studies.sweep.provenance import code_version

    t = best_trial(study, cfg)
    doc = export_config(study, cfg)
    code = code_version()
    vals = ", ".join(f"{v:.6g}" for v in t.values)
    header = (
        f"# auvoa tune: best trial {t.number} of study {cfg.study!r} "
        f"({redact_storage(cfg.storage)})\n"
        f"# objective {cfg.objective} on suite {cfg.suite!r}: {vals}\n"
        f"# code auvoa {code['auvoa']}, source {code['source'] or 'unknown'}, "
        f"git {code['git_describe'] or 'unknown'}\n"
    )
    p = Path(path)
    write_text_atomic(p, header + tomli_w.dumps(doc))
    return p


def plot_study(study: Any, cfg: TuneConfig, path: str | Path) -> Path:
    """Two panels. Left, weighted: the objective per trial, its running best and the default
    trial (trial 0, a star); multi: the Pareto front (failure rate vs normalised tracking
    time, colour = normalised yaw rate). Right: the parameter importances
    (:func:`importances`, ``optuna.importance``)."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from optuna.trial import TrialState

    from studies.atomic import write_bytes_atomic

    trials = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    fig, (ax, ax_imp) = plt.subplots(1, 2, figsize=(10, 4), gridspec_kw={"width_ratios": [3, 2]})
    if cfg.objective == "multi":
        front = {t.number for t in study.best_trials}
        xs = [t.values[1] for t in trials]
        ys = [t.values[0] for t in trials]
        cs = [t.values[2] for t in trials]
        sc = ax.scatter(xs, ys, c=cs, cmap="viridis", s=18, alpha=0.6)
        fx = sorted((t.values[1], t.values[0]) for t in trials if t.number in front)
        if fx:
            ax.step(
                [p[0] for p in fx],
                [p[1] for p in fx],
                where="post",
                color="tab:red",
                label="Pareto front",
            )
            ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.15), ncol=2, frameon=False)
        fig.colorbar(sc, ax=ax, label="yaw (normalised)")
        ax.set_xlabel("tracking time (normalised)")
        ax.set_ylabel("failure rate")
    else:
        nums = [t.number for t in trials]
        vals = [t.values[0] for t in trials]
        best = [min(vals[: i + 1]) for i in range(len(vals))]
        # Axis on the bulk of the trials: one very bad random draw must not flatten the rest.
        q1, q3 = (sorted(vals)[int(f * (len(vals) - 1))] for f in (0.25, 0.75))
        top = max(best[0], q3 + 3.0 * max(q3 - q1, 1e-9 + 0.05 * abs(q3)))
        over = [(n, v) for n, v in zip(nums, vals, strict=True) if v > top]
        ax.plot(
            [n for n, v in zip(nums, vals, strict=True) if v <= top],
            [v for v in vals if v <= top], ".", color="grey", label="trial",
        )  # fmt: skip
        if over:
            ax.plot([n for n, _ in over], [top] * len(over), "^", color="tab:orange",
                    label=f"{len(over)} above the axis")  # fmt: skip
            ax.set_ylim(top=top * 1.02 if top > 0 else top + 0.02 * abs(top))
        ax.plot(nums, best, "-", color="tab:red", label="best so far")
        d = default_trial(study)
        if d is not None:
            ax.plot([d.number], [d.values[0]], "*", color="tab:blue", ms=12, label="default")
        ax.set_xlabel("trial")
        ax.set_ylabel("weighted objective")
        ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.15), ncol=4, frameon=False)
    ax.set_title(f"{cfg.study} ({len(trials)} trials)")
    imp = importances(study, cfg)
    if imp:
        names = list(imp)[::-1]
        ax_imp.barh(names, [imp[n] for n in names], color="tab:blue")
        ax_imp.set_xlabel("importance (PED-ANOVA, normalised)")
        ax_imp.tick_params(axis="y", labelsize=8)
    else:
        ax_imp.text(0.5, 0.5, "importances need 3 or more\ndistinct complete trials",
                    ha="center", va="center", transform=ax_imp.transAxes)  # fmt: skip
        ax_imp.set_xticks([])
        ax_imp.set_yticks([])
    ax_imp.set_title("parameter importance")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    p = Path(path)
    write_bytes_atomic(p, buf.getvalue())
    return p


# --------------------------------------------------------------------------- the default trial
#: User attribute of the trial that evaluates the planner's default settings.
DEFAULT_ATTR = "default"


def default_params(cfg: TuneConfig) -> dict[str, Any]:
    """The value of every searched parameter under the base settings (the defaults of the
    planner, solver, tracker and simulator with ``[base]`` applied): the point of trial 0.

    A default outside its search range is clipped into it (an int rounded); the clipped names
    are listed by :func:`default_outside`.
    """
    out: dict[str, Any] = {}
    for p in cfg.space:
        value: Any = _lookup(_base_section(cfg, p.section), p.key)
        if p.kind == "categorical":
            out[p.name] = value if value in (p.choices or []) else (p.choices or [None])[0]
            continue
        assert p.low is not None and p.high is not None
        v = float(p.low if value is None else value)
        v = min(max(v, p.low), p.high)
        out[p.name] = round(v) if p.kind == "int" else v
    return out


def default_outside(cfg: TuneConfig) -> list[str]:
    """Searched parameters whose default lies outside the search range (clipped in trial 0)."""
    names = []
    for p in cfg.space:
        value = _lookup(_base_section(cfg, p.section), p.key)
        if p.kind == "categorical":
            if value not in (p.choices or []):
                names.append(p.name)
        elif value is None or not (p.low <= float(value) <= p.high):  # type: ignore[operator]
            names.append(p.name)
    return names


def _base_section(cfg: TuneConfig, section: str) -> Mapping[str, Any]:
    """One complete section of the base run spec (``planner``, ``solver``, ``tracker``, ``sim``)."""
    base = cfg.trial_settings({})
    return {
        "planner": base.planner_params,
        "solver": base.solver_options,
        "tracker": base.tracker,
        "sim": base.sim,
    }.get(section, {})


def _lookup(values: Mapping[str, Any], key: str) -> Any:
    cur: Any = values
    for part in key.split("."):
        if isinstance(cur, Mapping) and part in cur:
            cur = cur[part]
        elif isinstance(cur, list) and part.isdigit() and int(part) < len(cur):
            cur = cur[int(part)]
        else:
            return None
    return cur


def enqueue_default(study: Any, cfg: TuneConfig) -> bool:
    """Enqueue the default settings as the study's first trial (``Study.enqueue_trial``, user
    attribute ``default``); nothing if the study already has trials. True if enqueued."""
    if study.get_trials(deepcopy=False):
        return False
    study.enqueue_trial(
        default_params(cfg),
        user_attrs={DEFAULT_ATTR: True, "default_outside": default_outside(cfg)},
        skip_if_exists=True,
    )
    return True


def default_trial(study: Any) -> Any:
    """The COMPLETE trial of the default settings, or None."""
    from optuna.trial import TrialState

    for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        if t.user_attrs.get(DEFAULT_ATTR):
            return t
    return None


def default_vs_best(study: Any, cfg: TuneConfig) -> dict[str, Any]:
    """How much the best trial beat the default one, on the suite's episodes.

    Returns ``{"default": {number, weighted, failure, time, yaw} or None, "best": {...},
    "improvement": default - best weighted objective, "relative": that over the default's,
    "episodes": [[scenario, seed], ...], "seeds": sorted distinct seeds}``. For a
    multi-objective study ``weighted`` is the weighted sum of its three values.
    """
    from studies.tune.objective import trial_result, weighted

    def row(t: Any) -> dict[str, Any]:
        if cfg.objective == "multi":
            parts = dict(zip(("failure", "time", "yaw"), t.values, strict=True))
            w = weighted(parts, cfg.weights)
        else:
            stored = trial_result(t) or {}
            parts = {k: stored.get(k) for k in ("failure", "time", "yaw")}
            w = t.values[0]
        return {"number": t.number, "weighted": float(w), **parts}

    best = row(best_trial(study, cfg))
    d = default_trial(study)
    out: dict[str, Any] = {
        "default": None if d is None else row(d),
        "best": best,
        "improvement": None,
        "relative": None,
        "episodes": [list(e) for e in cfg.episodes],
        "seeds": sorted({int(s) for _, s in cfg.episodes}),
    }
    if d is not None:
        base = out["default"]["weighted"]
        out["improvement"] = base - best["weighted"]
        out["relative"] = (base - best["weighted"]) / base if base > 0 else None
    return out


def default_summary_line(cmp: Mapping[str, Any]) -> str:
    """One line: the default's objective, the best's, the gain, and the seeds."""
    n = len(cmp["episodes"])
    seeds = ", ".join(str(s) for s in cmp["seeds"])
    b = cmp["best"]
    if cmp["default"] is None:
        return (
            f"no default trial in this study (created before trial 0 was the default); best "
            f"{b['weighted']:.4g} on {n} episodes, seeds {seeds}"
        )
    d = cmp["default"]
    rel = "" if cmp["relative"] is None else f" ({100 * cmp['relative']:.1f} % lower)"
    if b["number"] == d["number"]:
        return (
            f"the default settings (trial {d['number']}) stayed best: {d['weighted']:.4g} "
            f"on {n} episodes, seeds {seeds}"
        )
    return (
        f"default (trial {d['number']}) {d['weighted']:.4g} -> best (trial {b['number']}) "
        f"{b['weighted']:.4g}: {cmp['improvement']:.4g} better{rel}, on {n} episodes, "
        f"seeds {seeds}"
    )


def importances(study: Any, cfg: TuneConfig) -> dict[str, float]:
    """Parameter importances of the weighted objective (``optuna.importance``, PED-ANOVA, which
    needs no scikit-learn); empty with fewer than 3 complete trials or constant values."""
    import optuna
    from optuna.trial import TrialState

    trials = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    if len(trials) < 3:
        return {}
    target = None
    if cfg.objective == "multi":
        from studies.tune.objective import weighted

        def target(t: Any) -> float:
            return weighted(
                dict(zip(("failure", "time", "yaw"), t.values, strict=True)), cfg.weights
            )

    values = [target(t) if target else t.values[0] for t in trials]
    if max(values) == min(values):
        return {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            got = optuna.importance.get_param_importances(
                study,
                evaluator=optuna.importance.PedAnovaImportanceEvaluator(),
                target=target,
                normalize=True,
            )
        except (RuntimeError, ValueError):
            return {}
    return {k: float(v) for k, v in got.items()}

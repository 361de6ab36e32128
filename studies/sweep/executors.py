"""Executors: run tasks serially, in worker processes, or on a dask cluster.

Every executor runs the same module-level :func:`studies.sweep.tasks.run_task_safe` on the same
plain-data tasks, so a row does not depend on where it ran (only the ``step_time_ms_*`` timing
columns do). Results are yielded as they finish; the caller journals them in the parent.

* ``serial``: in this process, in grid order.
* ``process``: :class:`concurrent.futures.ProcessPoolExecutor`; its workers come from a
  ``forkserver`` (a fresh single-threaded server process that imports the episode code once,
  then forks each worker) where the platform has one, else from ``spawn``. Neither start method
  forks this process, so both are safe with threads; tasks and results are pickled as for
  ``spawn``, which is what runs on macOS and Windows. While the pool starts, the calling
  process runs tasks itself (it has the episode code imported already).
* ``dask``: :mod:`dask.distributed`, a ``LocalCluster`` of ``workers`` single-threaded worker
  processes by default, or an existing scheduler at ``scheduler`` (``tcp://host:8786``).
  Every worker imports the episode code once, when it joins
  (:class:`studies.sweep.dask_worker.PreloadEpisodeCode`). A task whose workers died is
  rescheduled by dask; one that killed too many (``KilledWorker``) is recorded as an error and
  retried by the next run. Imported only when used.

Threads: the library is re-entrant (every cached solver object keeps per-thread buffers or
its own lock, ``tests/solvers/test_reentrant.py``), so episodes may run in threads of one
process at once, as on a user's dask cluster whose workers run several threads; nothing here
takes a lock around an episode. ``tests/faults`` runs two episodes in threads and gets the
serial results.
"""

from __future__ import annotations

import contextlib
import os
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from studies.lifeline import sigint_deferred
from studies.sweep.tasks import Task, run_task_safe, seed_warm_state, warm_state
from toolkit.errors import ConfigError

EXECUTORS = ("serial", "process", "dask")
#: Seconds to wait for a ``--scheduler`` to answer.
CONNECT_TIMEOUT_S = 10.0
Result = tuple[str, "dict | None", "str | None"]


def default_workers() -> int:
    return max(
        1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    )


def iter_results(
    tasks: Sequence[Task],
    *,
    executor: str = "serial",
    workers: int | None = None,
    scheduler: str | None = None,
    idle: Callable[[], None] | None = None,
) -> Iterator[Result]:
    """Run ``tasks``; yield ``(task_key, row or None, error or None)`` as each finishes.

    ``idle`` is called once, in this process, when the process executor leaves the episodes to
    its workers and this process would only wait for them: work the caller needs after the run
    (imports for the consolidation and the summary) then overlaps the episodes instead of
    following them on one core while the others stand idle.
    """
    if executor not in EXECUTORS:
        raise ConfigError("--executor", "executor", executor, f"known: {', '.join(EXECUTORS)}")
    if workers is not None and workers < 1:
        raise ConfigError("--workers", "workers", workers, "must be >= 1")
    if scheduler is not None and executor != "dask":
        raise ConfigError("--scheduler", "scheduler", scheduler, "needs --executor dask")
    if not tasks:
        return
    if executor == "serial":
        for t in tasks:
            yield run_task_safe(t)
    elif executor == "process":
        yield from _process(tasks, workers or default_workers(), idle)
    else:
        yield from _dask(tasks, workers or default_workers(), scheduler)


def run_pinned(task: Task) -> Result:
    """:func:`run_task_safe` as a dask task (episodes may share a worker's threads: above)."""
    return run_task_safe(task)


#: Modules a forkserver imports once, before forking the workers: the episode code, which each
#: worker would otherwise import again on its first episode (the lazily imported parts too:
#: the run spec and the readings, the scenario families, the IMM bank, numpy's generators).
PRELOAD = (
    "concurrent.futures.process",  # the pool worker's own loop (with multiprocessing's queues)
    "studies.sweep.executors",
    "studies.sweep.tasks",
    "studies.episodes",
    "studies.factory",
    "studies.spec",
    "studies.reproduce.readings",
    "numpy.random",
    "numpy.ma",
    "toolkit.simulation",
    "toolkit.tracking",
    "toolkit.tracking.imm_bank",
    "toolkit.planners",
    "toolkit.scenarios.families",
    "toolkit.scenarios.imazu",
    "toolkit.scenarios.static_field",
    "toolkit.cost",
    "toolkit.collision",
)
#: Added to :data:`PRELOAD` when a task names a solver: the solvers with SciPy and CasADi and
#: the compiled evaluator (~0.5 CPU-s a worker on its first episode; a study of TAPF alone
#: never imports them).
PRELOAD_SOLVERS = ("solvers", "solvers._compiled", "casadi")
#: Last in every preload list: parses the built-in scenarios and loads the step kernels in the
#: server, which each worker would otherwise do on its first episode (see the module).
SERVER_WARM = "studies.sweep.server_warm"


def preload_for(tasks: Sequence[Task]) -> tuple[str, ...]:
    """:data:`PRELOAD`, the modules of the tasks' planners and, if a task names a solver,
    :data:`PRELOAD_SOLVERS`, then :data:`SERVER_WARM`. (A forkserver keeps the list it started
    with: a later pool of this process whose tasks need more imports them in each worker.)"""
    from studies.factory import PLANNERS

    planners = tuple(
        dict.fromkeys(PLANNERS[t.planner].module for t in tasks if t.planner in PLANNERS)
    )
    solvers = PRELOAD_SOLVERS if any(t.solver for t in tasks) else ()
    return (*PRELOAD, *planners, *solvers, SERVER_WARM)


def _context(multiprocessing: Any, preload: Sequence[str] = PRELOAD) -> Any:
    """``forkserver`` where available (a clean single-threaded server that imports the episode
    code once and forks each worker from it), else ``spawn``. Neither forks this process, so
    both are safe with threads; a worker starts without re-importing numpy and friends."""
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(list(preload))
        return ctx
    return multiprocessing.get_context("spawn")


def _start_forkserver_quietly() -> None:
    """Start the forkserver with SIGINT ignored: it and the workers it forks keep that
    disposition, so Ctrl-C reaches this process alone instead of printing a traceback from
    each of them (the server ignores SIGINT only once its imports are done)."""
    import signal
    from multiprocessing import forkserver

    if threading.current_thread() is not threading.main_thread():
        forkserver.ensure_running()
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        forkserver.ensure_running()
    finally:
        signal.signal(signal.SIGINT, old)


def _worker_start(root_pid: int, warm: dict[str, Any]) -> None:
    """A pool worker's initializer: die with the parent, ignore Ctrl-C
    (:func:`studies.lifeline.worker_init`), and take what the parent already worked out for
    these tasks (:func:`studies.sweep.tasks.warm_state`) instead of working it out again."""
    from studies.lifeline import worker_init

    worker_init(root_pid)
    seed_warm_state(warm)


def _process(
    tasks: Sequence[Task], workers: int, idle: Callable[[], None] | None = None
) -> Iterator[Result]:
    """The process executor: a window of tasks submitted to the pool; the calling process runs
    tasks itself until the pool's first result arrives.

    Starting the pool (the forkserver imports the episode code, then forks the workers) takes
    about as long as several episodes, and this process, whose imports are done, would sit idle
    meanwhile: it runs episodes instead, in grid order from the same queue. Once a worker has
    answered, this process only collects and journals results.
    """
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    from studies.lifeline import end_processes

    ctx = _context(multiprocessing, preload_for(tasks))
    if ctx.get_start_method() == "forkserver":
        _start_forkserver_quietly()  # it imports the episode code meanwhile
    # Worked out once here, handed to every worker (each would otherwise redo it).
    warm = warm_state(tasks)
    before = set(multiprocessing.active_children())
    # Workers die with this process (kill -9 included) and leave Ctrl-C to it.
    pool = ProcessPoolExecutor(
        max_workers=min(workers, len(tasks)),
        mp_context=ctx,
        initializer=_worker_start,
        initargs=(os.getpid(), warm),
    )
    # A bounded window of submitted tasks: an interrupted sweep leaves little queued work.
    window = 4 * workers
    todo = iter(tasks)
    pending = set()
    try:
        for t in todo:
            with sigint_deferred():
                pending.add(pool.submit(run_task_safe, t))
            if len(pending) >= window:
                break
        while pending and not any(f.done() for f in pending):
            mine = next(todo, None)
            if mine is None:
                break
            yield run_task_safe(mine)
        if idle is not None and pending:
            idle()  # the workers run the episodes; this process prepares the end of the run
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                yield fut.result()
                nxt = next(todo, None)
                if nxt is not None:
                    with sigint_deferred():
                        pending.add(pool.submit(run_task_safe, nxt))
    except BaseException:
        # Interrupted (Ctrl-C) or the consumer failed (a full disk): end the episodes still
        # running instead of waiting for them; finished ones are already journaled.
        pool.shutdown(wait=False, cancel_futures=True)
        end_processes([p for p in multiprocessing.active_children() if p not in before])
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _check_code(client: Any, scheduler: str | None) -> None:
    """Every worker runs the code this machine runs (the version the results record)."""
    from studies.sweep.provenance import code_version

    here = code_version()
    for addr, there in client.run(code_version).items():
        # The source's hash, not git describe: a worker on the same code from another
        # checkout (or a commit that changed only docs) is the same code.
        known = here.get("source") and there.get("source")
        if there["auvoa"] != here["auvoa"] or (known and there["source"] != here["source"]):
            raise ConfigError(
                "--scheduler",
                "scheduler",
                scheduler,
                f"worker {addr} runs auvoa {there['auvoa']} (source {there.get('source')}), "
                f"this machine {here['auvoa']} (source {here.get('source')}): install one "
                "version everywhere",
            )


def _dask(tasks: Sequence[Task], workers: int, scheduler: str | None) -> Iterator[Result]:
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError as exc:  # pragma: no cover - dask is a dependency
        raise ConfigError(
            "--executor", "executor", "dask", f"dask.distributed missing: {exc}"
        ) from None

    cluster = None
    scratch: str | None = None
    if scheduler is None:
        import shutil
        import tempfile

        import dask

        from studies.lifeline import sigint_blocked

        # Spilled data and worker files in a private directory (mkdtemp: 0700, a name no
        # other user can predict), not the shared $TMPDIR/dask-scratch-space.
        scratch = tempfile.mkdtemp(prefix="auvoa-dask-")
        # This directory is removed here, whole; dask's own clean-up at exit would find its
        # parts gone and log an error for each.
        import logging

        logging.getLogger("distributed.diskutils").setLevel(logging.CRITICAL + 1)
        try:
            # The cluster's threads and worker processes start with SIGINT blocked and keep
            # it: a Ctrl-C, which a terminal sends to the whole process group, is answered by
            # this process alone (one line, exit 130), which then shuts the cluster down.
            # (multiprocessing's resource tracker, started on the first spawn, unblocks
            # SIGINT in the thread that starts it: it is started before the block.)
            from multiprocessing import resource_tracker

            resource_tracker.ensure_running()
            with sigint_blocked(), dask.config.set({"temporary-directory": scratch}):
                cluster = LocalCluster(
                    n_workers=min(workers, len(tasks)),
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                    # Workers log nothing: an episode's error is in its result row, and a
                    # cluster shut down by Ctrl-C has nothing to tell beyond one line.
                    silence_logs=50,  # logging.CRITICAL
                    local_directory=scratch,
                )
            client = Client(cluster)
        except BaseException:
            if cluster is not None:
                _close_quietly(cluster)
            shutil.rmtree(scratch, ignore_errors=True)
            raise
    else:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            raise ConfigError(
                "--scheduler", "scheduler", scheduler, f"cannot connect: {exc}"
            ) from None
    try:
        from studies.sweep.dask_worker import PreloadEpisodeCode

        client.register_plugin(PreloadEpisodeCode(warm_state(tasks)))
        _check_code(client, scheduler)
        futures = {
            client.submit(run_pinned, t, key=f"auvoa-{t.task_key}", pure=False): t.task_key
            for t in tasks
        }
        for fut in as_completed(futures):
            if fut.status == "error":
                # Not the episode (run_task_safe catches its errors) but the cluster: the task's
                # workers died (``KilledWorker``). Recorded as an error; a rerun retries it.
                exc = fut.exception()
                yield (
                    futures[fut],
                    None,
                    f"{type(exc).__name__}: {(str(exc).splitlines() or [''])[0]}",
                )
            else:
                yield fut.result()
            fut.release()
    finally:
        _close_quietly(client)
        if cluster is not None:
            _close_quietly(cluster)
        if scratch is not None:
            import shutil

            shutil.rmtree(scratch, ignore_errors=True)


def _close_quietly(obj: Any) -> None:
    """Close a dask ``Client`` or ``LocalCluster`` without its shutdown chatter (a cluster
    closed while tasks run logs cancelled-task errors; the user was told what happened)."""
    import logging

    quiet = [logging.getLogger(n) for n in ("distributed", "tornado", "asyncio")]
    levels = [lg.level for lg in quiet]
    for lg in quiet:
        lg.setLevel(logging.CRITICAL + 1)
    try:
        with contextlib.suppress(Exception):
            obj.close()
    finally:
        for lg, lv in zip(quiet, levels, strict=True):
            lg.setLevel(lv)

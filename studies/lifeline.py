"""Worker processes that die with their parent, and stay quiet on Ctrl-C.

A worker of ``compare --executor process`` or of ``tune --workers N`` calls :func:`worker_init`
first. On Linux it asks the kernel for ``SIGKILL`` when its parent dies
(``prctl(PR_SET_PDEATHSIG)``); elsewhere a daemon thread polls the parent's PID. Either way a
``kill -9`` of ``auvoa`` leaves no worker behind (``tests/faults``). Workers ignore ``SIGINT``:
Ctrl-C in a terminal goes to the whole process group, and the parent alone answers it (one
line, exit status 130) and ends its workers, instead of each worker printing a traceback.

Process-executor workers are forked by a ``forkserver``, which itself exits when ``auvoa``
does; their death signal follows from the forkserver's exit, and ``root_pid`` (the ``auvoa``
process) closes the race of a parent that died before the signal was armed.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator

PR_SET_PDEATHSIG = 1
#: Seconds between checks of the portable fallback.
POLL_S = 0.5


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _arm_pdeathsig() -> bool:
    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return int(libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)) == 0
    except (OSError, AttributeError):
        return False


def _watch(parent: int, root: int | None) -> None:
    while True:
        time.sleep(POLL_S)
        if os.getppid() != parent or (root is not None and not _alive(root)):
            os._exit(1)


def worker_init(root_pid: int | None = None) -> None:
    """Make this worker die with its parent (and with ``root_pid``) and ignore Ctrl-C."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = os.getppid()
    armed = _arm_pdeathsig()
    # The parent (or the auvoa process) may have died before the signal was armed.
    if os.getppid() != parent or parent == 1 or (root_pid is not None and not _alive(root_pid)):
        os._exit(1)
    if not armed or root_pid not in (None, parent):
        threading.Thread(
            target=_watch, args=(parent, root_pid), name="auvoa-lifeline", daemon=True
        ).start()


def end_processes(procs: list, timeout: float = 5.0) -> None:
    """Terminate ``multiprocessing`` processes (SIGTERM, then SIGKILL after ``timeout``)."""
    for p in procs:
        if p.is_alive():
            p.terminate()
    deadline = time.monotonic() + timeout
    for p in procs:
        p.join(max(0.0, deadline - time.monotonic()))
        if p.is_alive():
            p.kill()
            p.join(1.0)


@contextlib.contextmanager
def sigint_deferred() -> Iterator[None]:
    """Hold a Ctrl-C back until the block ends, then raise it as ``KeyboardInterrupt``.

    Used where an interrupt in the middle does harm: a pool's ``submit`` starting a worker (a
    half-started one prints a traceback), or :func:`preload_scipy`.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    old = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
    if caught:
        raise KeyboardInterrupt


@contextlib.contextmanager
def sigint_blocked() -> Iterator[None]:
    """SIGINT blocked (``pthread_sigmask``) in this thread while the block runs; a Ctrl-C that
    arrives meanwhile is delivered when it ends (as ``KeyboardInterrupt``), not lost.

    Threads started inside the block inherit the mask, and so do processes they start (the
    mask survives ``fork`` and ``exec``): a worker started there never receives SIGINT, so
    only this process answers a Ctrl-C that a terminal sends to the whole process group.
    Where ``pthread_sigmask`` is missing, a no-op."""
    if not hasattr(signal, "pthread_sigmask") or (
        threading.current_thread() is not threading.main_thread()
    ):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


@contextlib.contextmanager
def sigint_ignored() -> Iterator[None]:
    """SIGINT ignored while the block runs (main thread only; elsewhere a no-op). Processes
    started inside it, from any thread, start with SIGINT ignored and keep it (Python installs
    its Ctrl-C handler only over the default disposition), so that only this process answers
    a Ctrl-C that a terminal sends to the whole process group. A Ctrl-C during the block
    itself is lost (keep the block short: the start of the workers)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


#: The commands that run episodes or studies (they import scipy anyway).
WORK_COMMANDS = frozenset({"run", "track", "compare", "tune", "reproduce", "bench"})


def preload_scipy() -> None:
    """Import scipy's array-API layer now, with Ctrl-C held back until it is done.

    Its first import runs ``exec()`` of source strings (``scipy._lib.array_api_compat``). A
    ``KeyboardInterrupt`` raised inside such code marks the interpreter as interrupted even
    when the exception is caught later (CPython's ``PyRun_String`` path), and the process
    then ends by SIGINT (status -2 to ``subprocess``) instead of the 130 ``auvoa`` returns:
    a Ctrl-C that landed on the lazy ``scipy.stats`` import of ``compare``'s summary did
    that. ``scipy.linalg`` (~0.25 s) pulls the layer in; later scipy imports reuse it.
    """
    with sigint_deferred():
        import scipy.linalg  # noqa: F401


# --------------------------------------------------------------------------- worker counts
#: Worker processes per CPU at most: more only queue for the same cores (and each one holds
#: its own copy of the episode code).
WORKERS_PER_CPU = 4
#: Memory one worker process needs, estimated (the episode code imported and an episode run
#: measure about 100 MiB resident; the estimate leaves room for the larger planners' grids).
WORKER_MEMORY_BYTES = 400 * 2**20


def machine_cpus() -> int:
    """CPUs this process may run on (its affinity mask, else the machine's count)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def machine_memory() -> int | None:
    """Physical memory of the machine in bytes (None where it cannot be read)."""
    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def max_workers() -> tuple[int, str]:
    """``(n, why)``: the most worker processes this machine runs usefully, and the bound that
    sets it (:data:`WORKERS_PER_CPU` per CPU; the memory over :data:`WORKER_MEMORY_BYTES`)."""
    cpus = machine_cpus()
    n, why = WORKERS_PER_CPU * cpus, f"{WORKERS_PER_CPU} per CPU, {cpus} CPUs"
    mem = machine_memory()
    if mem is not None:
        by_mem = max(1, mem // WORKER_MEMORY_BYTES)
        if by_mem < n:
            gib = mem / 2**30
            n, why = (
                by_mem,
                (f"{gib:.1f} GiB of memory at ~{WORKER_MEMORY_BYTES // 2**20} MiB per worker"),
            )
    return int(n), why


def check_workers(workers: int | None, source: str = "--workers") -> int | None:
    """``workers`` if this machine can run that many worker processes, else a ConfigError
    naming ``source``, the bound and why (:func:`max_workers`). None passes (the default)."""
    from toolkit.errors import ConfigError

    if workers is None:
        return None
    if isinstance(workers, bool) or not isinstance(workers, int):
        raise ConfigError(source, "workers", workers, "must be an integer")
    if workers < 1:
        raise ConfigError(source, "workers", workers, "must be >= 1")
    n, why = max_workers()
    if workers > n:
        raise ConfigError(source, "workers", workers, f"at most {n} on this machine ({why})")
    return workers

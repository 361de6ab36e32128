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

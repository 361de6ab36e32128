"""How every front end ends: one line on stderr and an exit status, never a traceback.

``auvoa`` (``studies.cli``) and every ``python -m studies.X`` page generator run their work
through :func:`run_guarded`, so a bad file, an unknown name, an unwritable path or Ctrl-C gives
the same answer whichever command met it: exit status 2 and ``PROG: error: <the reason>``
naming the flag, file, field or path (130 and ``PROG: interrupted`` for Ctrl-C).
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable

#: Exit status of a bad input (flag, file, value, path).
EXIT_BAD_INPUT = 2
#: Exit status after Ctrl-C (128 + SIGINT), as a shell reports it.
EXIT_INTERRUPTED = 130


def os_error_line(exc: OSError) -> str:
    """``PATH: reason`` of an ``OSError`` on one line."""
    reason = exc.strerror or str(exc) or type(exc).__name__
    where = [str(f) for f in (exc.filename, exc.filename2) if f is not None]
    return f"{' -> '.join(where)}: {reason}" if where else reason.splitlines()[0]


def run_guarded(prog: str, work: Callable[[], int | None]) -> int:
    """Run ``work()`` and turn its failures into one stderr line and an exit status.

    ``prog`` is how the line starts (``"auvoa compare"``, ``"python -m studies.robustness"``).
    A ``ValueError`` (``ConfigError``, a pydantic ``ValidationError``, the library's argument
    checks, a result file pyarrow cannot read) and an ``OSError`` (a full disk, a vanished
    directory) exit 2; a ``ModuleNotFoundError`` of an optional extra names the extra;
    ``KeyboardInterrupt`` exits 130; a closed stdout pipe exits 141 quietly.
    """
    from toolkit.errors import ReportedError

    try:
        return int(work() or 0)
    except ReportedError as exc:  # already said on stderr (by a worker)
        return exc.status
    except ValueError as exc:  # ConfigError and the library's argument checks
        from pydantic import ValidationError

        from toolkit.errors import from_pydantic

        if isinstance(exc, ValidationError):
            exc = from_pydantic(exc, prog.split()[-1])
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        sys.stderr.write(f"{prog}: error: {msg}\n")
        return EXIT_BAD_INPUT
    except ModuleNotFoundError as exc:
        from studies.extras import missing_extra_message

        msg = missing_extra_message(prog.split()[-1], exc.name)
        if msg is None:
            raise
        sys.stderr.write(msg + "\n")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        sys.stderr.write(f"{prog.split()[0] if prog.startswith('auvoa') else prog}: interrupted\n")
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # The reader went away (`auvoa scenarios | head`): stop quietly, as a shell tool would.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except OSError as exc:  # a full disk, a vanished directory: name the path and the reason
        sys.stderr.write(f"{prog}: error: {os_error_line(exc)}\n")
        return EXIT_BAD_INPUT


def quiet_teardown() -> None:
    """Ignore SIGINT from here on: called by a program whose work is done and said, just
    before it exits with its status.

    Once ``main`` has returned, the interpreter tears down (the pools' exit handlers, the
    modules) with its SIGINT handler gone: a Ctrl-C in that window killed the process by the
    signal (status -2 to a parent, nothing on stderr) after a run that had finished and
    reported. The run's status stands instead. Only in the main thread (where handlers are
    set); only at the program's end (never in a library call: a test calling ``main``
    in-process keeps its Ctrl-C)."""
    import signal
    import threading

    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):  # a closed pipe: nothing more to say anyway
            stream.flush()
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def module_main(module: str, main: Callable[[list[str] | None], int]) -> int:
    """``if __name__ == "__main__": raise SystemExit(module_main(__spec__.name, main))``: the
    module's ``main`` guarded, then :func:`quiet_teardown`."""
    status = run_guarded(f"python -m {module}", lambda: main(None))
    quiet_teardown()
    return status

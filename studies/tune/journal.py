"""The tuning journal file: Optuna's ``JournalFileBackend`` with a torn tail repaired.

A journal line cut by a crash (a full disk, a ``kill -9`` mid-write, a power cut) is harmless
to Optuna while it is the last line, since a line without its newline is skipped. But the next
append would glue a complete record to those bytes: the glued line is not JSON, and from then
on every read of the journal fails and every trial is unreachable. So every append first
repairs the tail under the journal's lock, as the sweep store does (``studies.sweep.store``):
a last line that is a complete JSON record lacking only its newline gets the newline; any
other partial line is cut away. No complete record is ever dropped.

Every append is written and flushed to the operating system before Optuna goes on (a
``kill -9`` loses nothing written), but only the appends that end a trial or change the study
are ``fsync``-ed (:func:`needs_fsync`): a trial's parameters and user attributes are appended
~20 times a trial, and one ``fsync`` costs ~8 ms on a virtual disk, a third of a short trial's
time. ``fsync`` flushes the whole file, so the record that completes a trial makes every
earlier record of it durable too; a power cut while a trial runs can lose only records of
trials still RUNNING, which are retried anyway.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from typing import Any

from optuna.storages.journal import JournalFileBackend, JournalFileOpenLock

#: Bytes read from the end at a time when looking for the last newline.
_CHUNK = 1 << 16

#: Journal operations (``optuna.storages.journal.JournalOperation`` codes) whose records are
#: ``fsync``-ed: everything but a running trial's parameters, attributes and intermediate
#: values (5, 7, 8, 9) and its creation (4, unless created in another state: an enqueued
#: trial).
_LAZY_OPS = frozenset({4, 5, 7, 8, 9})


def needs_fsync(logs: list[dict[str, Any]]) -> bool:
    """Whether an append of ``logs`` must be durable before Optuna goes on: it ends a trial
    (``SET_TRIAL_STATE_VALUES``), creates one in a state other than RUNNING (an enqueued
    point), or changes the study."""
    for log in logs:
        op = int(log.get("op_code", -1))
        if op not in _LAZY_OPS or (op == 4 and "state" in log):
            return True
    return False


class _BrokenLockNotice(logging.Filter):
    """Drops Optuna's warning that a journal lock older than its grace period was released.

    That is this design working (a worker killed while holding the lock leaves the lock file
    behind, and the next writer breaks it after ``JOURNAL_LOCK_GRACE_S``): not news for the
    user, and a second line on stderr after a Ctrl-C, whose contract is one line.
    """

    def filter(self, record: logging.LogRecord) -> bool:
        return "Forcibly releasing the lock file" not in record.getMessage()


_NOTICE = _BrokenLockNotice()


def quiet_broken_locks() -> None:
    """Install :class:`_BrokenLockNotice` on the logger of Optuna's journal file (idempotent)."""
    logger = logging.getLogger("optuna.storages.journal._file")
    if _NOTICE not in logger.filters:
        logger.addFilter(_NOTICE)


def _tail_start(fh: Any, size: int) -> int:
    """Offset just past the last newline of an open file of ``size`` bytes (0 if none)."""
    end = size
    while end > 0:
        start = max(0, end - _CHUNK)
        fh.seek(start)
        block = fh.read(end - start)
        i = block.rfind(b"\n")
        if i >= 0:
            return start + i + 1
        end = start
    return 0


def repair_tail(path: str | Path) -> int:
    """Make the journal end with a newline; returns the number of bytes cut (0: none).

    A last line that parses as a JSON object (only its newline was lost) is kept and
    completed; a partial line is truncated. The caller holds the journal lock.
    """
    try:
        fd = os.open(path, os.O_RDWR | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        return 0
    fh = os.fdopen(fd, "r+b")
    with fh:
        size = os.fstat(fh.fileno()).st_size
        if size == 0:
            return 0
        fh.seek(size - 1)
        if fh.read(1) == b"\n":
            return 0
        cut = _tail_start(fh, size)
        fh.seek(cut)
        tail = fh.read(size - cut)
        try:
            whole = isinstance(json.loads(tail), dict)
        except (json.JSONDecodeError, UnicodeDecodeError):
            whole = False
        if whole:
            fh.seek(size)
            fh.write(b"\n")
            dropped = 0
        else:
            fh.truncate(cut)
            dropped = size - cut
        fh.flush()
        os.fsync(fh.fileno())
    return dropped


def _open_append(path: str | Path, *, read: bool = False) -> int:
    """A descriptor appending to ``path`` (``read``: and reading it), created 0666 & ~umask if
    missing; a symlink at ``path`` is refused (``O_NOFOLLOW``: ``OSError(ELOOP)`` naming it)."""
    flags = (os.O_RDWR if read else os.O_WRONLY) | os.O_APPEND | os.O_CREAT
    flags |= getattr(os, "O_CLOEXEC", 0)
    try:
        return os.open(path, flags | getattr(os, "O_NOFOLLOW", 0), 0o666)
    except OSError as exc:
        if exc.errno == 40:  # ELOOP
            raise OSError(
                exc.errno, "is a symbolic link: refusing to follow it", str(path)
            ) from None
        raise


def _close(fd: int) -> None:
    os.close(fd)


class RepairingJournalFileBackend(JournalFileBackend):
    """``JournalFileBackend`` whose appends repair a torn tail first (module docstring)."""

    def __init__(self, file_path: str, lock_obj: JournalFileOpenLock) -> None:
        # Created (or opened) without following a symlink: a link planted at the journal's
        # name in a shared directory cannot turn the appends onto another file.
        _close(_open_append(file_path))
        super().__init__(file_path, lock_obj=lock_obj)
        self._path = file_path
        self._journal_lock = lock_obj

    def read_logs(self, log_number_from: int) -> Any:
        """Optuna's reader; a journal that is not one (bytes that are not UTF-8 JSON, a
        line glued to a torn one) is a ``ValueError`` naming the file."""
        try:
            yield from super().read_logs(log_number_from)
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(
                f"{self._path}: not an Optuna journal, or corrupt ({exc}); "
                "move it aside or name another --storage"
            ) from None
        except ValueError as exc:
            if "Invalid log format" not in str(exc):
                raise
            raise ValueError(
                f"{self._path}: corrupt Optuna journal (a line without its end before the "
                "last); move it aside or name another --storage"
            ) from None

    def append_logs(self, logs: list[dict[str, Any]]) -> None:
        # Optuna's own append, with the repair inside the same lock.
        text = "\n".join(json.dumps(log, separators=(",", ":")) for log in logs) + "\n"
        data = text.encode("utf-8")
        self._journal_lock.acquire()
        try:
            # One descriptor reads the last byte and appends: a journal that ends with its
            # newline (every append but the first after a crash) needs no other open.
            fd = _open_append(self._path, read=True)
            try:
                size = os.fstat(fd).st_size
                if size and os.pread(fd, 1, size - 1) != b"\n":
                    repair_tail(self._path)  # a torn tail: cut or completed first
                view = memoryview(data)
                while view:  # O_APPEND: a short write's rest follows it, under the lock
                    view = view[os.write(fd, view) :]
                if needs_fsync(logs):
                    os.fsync(fd)
            finally:
                os.close(fd)
        except OSError as exc:
            from toolkit.fileio import with_path

            raise with_path(exc, self._path) from None
        finally:
            self._journal_lock.release()

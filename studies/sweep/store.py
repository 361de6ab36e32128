"""The result store: one Parquet file, plus a durable journal while a sweep runs.

Guarantees (``docs/studies.md``):

* **Nothing finished is lost.** Each finished episode is appended to
  ``RESULTS.parquet.journal.jsonl`` (one JSON line) and flushed to the operating system before
  the sweep moves on, so a ``kill -9`` at any moment loses at most the episodes still running.
  The journal is ``fsync``-ed at its first line, then at most every :data:`FSYNC_INTERVAL_S`
  seconds and when it is closed (group commit: one ``fsync`` costs ~8 ms on a virtual disk, a
  tenth of an episode), so a power cut loses at most that last second of finished episodes
  besides the running ones; a rerun runs them again. Only the parent process writes the
  journal; workers return rows to it.
* **The Parquet file is always whole.** It is rewritten atomically (temporary file, ``fsync``,
  rename, directory ``fsync``) with every row of the journal and of the previous file, and only
  then is the journal removed. A crash between the two leaves rows in both; they are the same
  task keys and are merged without duplicates.
* **A torn last line is harmless.** A line cut by a crash (no newline, or not JSON) is dropped
  on reading and truncated away before the next append.
* **One writer.** A sweep holds an exclusive ``flock`` on ``RESULTS.parquet.lock``; a second
  sweep on the same file fails at once with a :class:`~toolkit.errors.ConfigError`. The lock
  file is removed (still locked) when the sweep ends, however it ends; only a ``kill -9``
  leaves one, and the next sweep simply takes it.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from toolkit.errors import ConfigError
from toolkit.metrics import EpisodeMetrics

#: Key of the provenance JSON in the Parquet schema metadata.
PROVENANCE_KEY = b"auvoa.provenance"
JOURNAL_VERSION = 1
#: Longest time (s) a journaled row may wait for its ``fsync`` (see the module docstring).
FSYNC_INTERVAL_S = 1.0


def _arrow_type(annotation: str) -> Any:
    import pyarrow as pa

    base = annotation.replace(" | None", "").strip()
    return {"bool": pa.bool_(), "int": pa.int64(), "float": pa.float64(), "str": pa.string()}[base]


def arrow_schema(columns: Sequence[str]) -> Any:
    """The Parquet schema of a result table (identity columns, then metric columns)."""
    import pyarrow as pa

    ann = {k: str(v.type) for k, v in EpisodeMetrics.__dataclass_fields__.items()}
    fixed = {
        "task_key": pa.string(),
        "variant": pa.string(),
        "planner": pa.string(),
        "solver": pa.string(),
        "tracker": pa.string(),
        "reading": pa.string(),
        "scenario": pa.string(),
        "seed": pa.int64(),
        "scenario_id": pa.string(),
        "config_hash": pa.string(),
    }
    return pa.schema([(c, fixed[c] if c in fixed else _arrow_type(ann[c])) for c in columns])


#: Opens that refuse a symlink at the name (issue 27: no writer follows a planted link).
_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):  # not every filesystem lets a directory be opened
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@dataclass
class Loaded:
    """What a store holds: rows by task key (file and journal merged) and journal errors."""

    rows: dict[str, dict[str, Any]] = field(default_factory=dict)
    errors: dict[str, str] = field(default_factory=dict)
    journal_rows: int = 0
    torn_lines: int = 0
    provenance: dict[str, Any] | None = None


class ResultStore:
    """A Parquet result file with its journal and lock beside it."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.journal = self.path.with_name(self.path.name + ".journal.jsonl")
        self.lockfile = self.path.with_name(self.path.name + ".lock")
        self._fh: IO[bytes] | None = None
        self._synced_at: float | None = None  # time.monotonic() of the last fsync
        self._dirty = False

    # ------------------------------------------------------------------ lock
    @contextlib.contextmanager
    def locked(self) -> Iterator[ResultStore]:
        """Hold the store's exclusive lock (non-blocking: a busy store is an error)."""
        import fcntl

        created = [d for d in (self.path.parent, *self.path.parent.parents) if not d.exists()]
        self.path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            # O_NOFOLLOW: a symlink planted at the lock's name is refused, never followed.
            fd = os.open(self.lockfile, os.O_RDWR | os.O_CREAT | _NOFOLLOW, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise ConfigError(
                    "--out", "out", str(self.path), "in use by another running sweep"
                ) from None
            # The holder before us may have removed the file between our open and our lock:
            # then we hold a lock on a name nobody else sees, and must take the new file.
            try:
                same = os.stat(self.lockfile).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        try:
            yield self
        finally:
            try:
                self.close_journal()
            finally:
                # Removed while still locked, so no run is left behind holding a stale name.
                with contextlib.suppress(OSError):
                    os.unlink(self.lockfile)
                os.close(fd)
                for d in created:  # a run that wrote nothing leaves no directories either
                    with contextlib.suppress(OSError):
                        d.rmdir()

    # ------------------------------------------------------------------ reading
    def load(self) -> Loaded:
        """Rows of the Parquet file and of the journal, merged by task key."""
        out = Loaded()
        if self.path.exists():
            table = read_table(self.path)
            out.provenance = read_provenance(self.path)
            for row in table.to_pylist():
                out.rows[row["task_key"]] = row
        for rec in self._journal_records(out):
            key = rec["key"]
            if "row" in rec:
                out.rows[key] = rec["row"]
                out.errors.pop(key, None)
                out.journal_rows += 1
            elif "error" in rec and key not in out.rows:
                out.errors[key] = rec["error"]
        return out

    def _journal_records(self, out: Loaded) -> Iterator[dict[str, Any]]:
        if not self.journal.exists():
            return
        with self.journal.open("rb") as fh:
            for raw in fh:
                if not raw.endswith(b"\n"):
                    out.torn_lines += 1  # cut by a crash mid-write
                    break
                try:
                    rec = json.loads(raw)
                except json.JSONDecodeError:
                    out.torn_lines += 1
                    continue
                if isinstance(rec, dict) and "key" in rec:
                    yield rec

    # ------------------------------------------------------------------ journal
    def _open_journal(self) -> IO[bytes]:
        if self._fh is None:
            if self.journal.exists():
                # Drop a torn tail so that the next line starts on a line of its own.
                data = self.journal.read_bytes()
                cut = data.rfind(b"\n") + 1
                if cut != len(data):
                    with self.journal.open("r+b") as fh:
                        fh.truncate(cut)
                        os.fsync(fh.fileno())
            flags = os.O_WRONLY | os.O_APPEND | os.O_CREAT | _NOFOLLOW
            self._fh = os.fdopen(os.open(self.journal, flags, 0o666), "ab")
            _fsync_dir(self.journal.parent)
        return self._fh

    def append(
        self, key: str, *, row: Mapping[str, Any] | None = None, error: str | None = None
    ) -> None:
        """Durably record a finished task (``row``) or a failed one (``error``)."""
        rec: dict[str, Any] = {"v": JOURNAL_VERSION, "key": key}
        if row is not None:
            rec["row"] = dict(row)
        else:
            rec["error"] = error
        line = json.dumps(rec, allow_nan=False, separators=(",", ":")).encode("utf-8") + b"\n"
        try:
            fh = self._open_journal()
            fh.write(line)
            fh.flush()
            self._dirty = True
            now = time.monotonic()
            if self._synced_at is None or now - self._synced_at >= FSYNC_INTERVAL_S:
                self._sync(fh, now)
        except OSError as exc:
            from toolkit.fileio import with_path

            raise with_path(exc, self.journal) from None

    def _sync(self, fh: IO[bytes], now: float) -> None:
        os.fsync(fh.fileno())
        self._synced_at = now
        self._dirty = False

    def close_journal(self, *, sync: bool = True) -> None:
        """Close the journal, ``fsync``-ing the rows that still wait for it (``sync``)."""
        if self._fh is not None:
            fh, self._fh = self._fh, None
            try:
                if sync and self._dirty:
                    self._sync(fh, time.monotonic())
            except OSError as exc:
                from toolkit.fileio import with_path

                raise with_path(exc, self.journal) from None
            finally:
                fh.close()

    # ------------------------------------------------------------------ consolidation
    def consolidate(
        self,
        rows: Sequence[Mapping[str, Any]],
        columns: Sequence[str],
        provenance: Mapping[str, Any],
    ) -> None:
        """Write ``rows`` (in order) to the Parquet file atomically, then drop the journal."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        from studies.atomic import write_atomic

        schema = arrow_schema(columns).with_metadata(
            {PROVENANCE_KEY: json.dumps(provenance, allow_nan=False, sort_keys=True)}
        )
        table = pa.Table.from_pylist([{c: r.get(c) for c in columns} for r in rows], schema=schema)
        write_atomic(self.path, lambda fh: pq.write_table(table, fh))
        _fsync_dir(self.path.parent)
        self.close_journal(sync=False)  # its rows are in the file now; it goes
        self._dirty = False
        self.journal.unlink(missing_ok=True)
        _fsync_dir(self.path.parent)


def read_table(path: str | Path) -> Any:
    """The result file as a ``pyarrow.Table``."""
    import pyarrow.parquet as pq

    return pq.read_table(path)


def read_provenance(path: str | Path) -> dict[str, Any]:
    """The provenance recorded in a result file's metadata."""
    import pyarrow.parquet as pq

    meta = pq.read_schema(path).metadata or {}
    if PROVENANCE_KEY not in meta:
        raise ConfigError(str(path), "metadata", None, "not an auvoa result file (no provenance)")
    return dict(json.loads(meta[PROVENANCE_KEY]))


def read_results(path: str | Path) -> Any:
    """The result file as a ``pandas.DataFrame`` (one row per episode)."""
    return read_table(path).to_pandas()

"""Atomic file writes: a reader sees the old file or the complete new one, never a part.

Used by every writer of results, scenario files and figures (toolkit and studies alike).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO


def write_atomic(path: str | Path, writer: Callable[[IO[bytes]], object]) -> None:
    """Write ``path`` by calling ``writer`` on a temporary file beside it, then renaming."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    try:
        # mkstemp creates 0600; give the result the permissions an ordinary write would.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        with os.fdopen(fd, "wb") as fh:
            writer(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, p)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise with_path(exc, p) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def with_path(exc: OSError, path: str | Path) -> OSError:
    """``exc`` naming ``path`` if it names no file (a failed ``write`` names none)."""
    if exc.filename is not None:
        return exc
    return type(exc)(exc.errno, exc.strerror or str(exc), str(path))


def write_text_atomic(path: str | Path, text: str) -> None:
    write_atomic(path, lambda fh: fh.write(text.encode("utf-8")))


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    write_atomic(path, lambda fh: fh.write(data))

"""Atomic writes for the studies layer, and up-front checks of output paths.

The writers live in :mod:`toolkit.fileio`. :func:`check_output_dir` and
:func:`check_output_file` run before a command starts its work, so that an output path that
cannot be written (a file where a directory is wanted, a directory named like a file, a
read-only or missing filesystem) is a one-line error naming the flag and the path at once,
not a traceback after the simulation.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from toolkit.errors import ConfigError
from toolkit.fileio import with_path, write_atomic, write_bytes_atomic, write_text_atomic

__all__ = [
    "check_output_dir",
    "check_output_file",
    "write_atomic",
    "write_bytes_atomic",
    "write_text_atomic",
]


def _probe(directory: Path, source: str, field: str, shown: str) -> None:
    """Create and remove a file in ``directory`` (the only reliable test, root included)."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=".auvoa-probe-", dir=directory)
    except OSError as exc:
        raise ConfigError(
            source, field, shown, f"cannot write in {directory}: {exc.strerror or exc}"
        ) from None
    os.close(fd)
    os.unlink(tmp)


def _existing_ancestor(p: Path) -> Path:
    q = p.absolute()
    while not q.exists() and q != q.parent:
        q = q.parent
    return q


def check_output_dir(
    path: str | Path, source: str, field: str = "out", *, shown: str | None = None
) -> Path:
    """``path`` can be created (or already is) a directory this process can write in."""
    p = Path(path)
    shown = str(path) if shown is None else shown
    if p.exists() and not p.is_dir():
        what = "exists" if shown == str(path) else f"{path} exists"
        raise ConfigError(source, field, shown, f"{what} and is not a directory")
    anc = p if p.exists() else _existing_ancestor(p)
    if not anc.is_dir():
        raise ConfigError(source, field, shown, f"{anc} is not a directory")
    _probe(anc, source, field, shown)
    return p


def check_output_file(path: str | Path, source: str, field: str = "out") -> Path:
    """``path`` can be written atomically: not a directory, and its directory writable."""
    p = Path(path)
    shown = str(path)
    if p.is_dir():
        raise ConfigError(source, field, shown, "is a directory, not a file")
    if str(path).endswith(("/", os.sep)) or p.name in ("", ".", ".."):
        raise ConfigError(source, field, shown, "names a directory, not a file")
    check_output_dir(p.parent, source, field, shown=shown)
    return p


# --------------------------------------------------------------------------- directories
_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def _exchange(a: Path, b: Path) -> bool:
    """Swap two directories in one step (Linux ``renameat2(RENAME_EXCHANGE)``); False where
    the call or the filesystem does not offer it."""
    import ctypes
    import sys

    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    rc = fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (38, 22, 95):  # ENOSYS, EINVAL, EOPNOTSUPP: not offered here
        return False
    raise OSError(err, os.strerror(err), str(b))


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def check_replaceable_dir(
    path: str | Path, owned: tuple[str, ...], source: str, field: str = "out"
) -> Path:
    """:func:`check_output_dir`, and ``path`` holds nothing but the files in ``owned``
    (:func:`write_dir_atomic` replaces the whole directory)."""
    p = check_output_dir(path, source, field)
    if p.is_dir():
        extra = sorted(n for n in os.listdir(p) if n not in owned)
        if extra:
            shown = ", ".join(extra[:3]) + (", ..." if len(extra) > 3 else "")
            raise ConfigError(
                source,
                field,
                str(path),
                f"holds files that are not this command's ({shown}): use a new or empty directory",
            )
    return p


def write_dir_atomic(path: str | Path, files: dict[str, bytes]) -> Path:
    """Make ``path`` a directory holding exactly ``files``, all or nothing.

    The files are written (and ``fsync``-ed) into a temporary directory beside ``path``,
    which then takes ``path``'s place: in one step where Linux offers
    ``renameat2(RENAME_EXCHANGE)``; elsewhere the old directory is first renamed aside
    (a crash between the two renames leaves it there, as ``.NAME.*.old``). A reader, or a
    crash, finds the complete new set or the complete previous one, never a mix.
    """
    import shutil

    p = Path(path).absolute()
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent))
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)
        for name, data in files.items():
            try:
                with open(tmp / name, "wb") as fh:
                    fh.write(data)
                    fh.flush()
                    os.fsync(fh.fileno())
            except OSError as exc:
                raise with_path(exc, p / name) from None
        _fsync_dir(tmp)
        if not p.exists():
            os.rename(tmp, p)
        elif _exchange(tmp, p):
            shutil.rmtree(tmp, ignore_errors=True)  # tmp now holds the previous run
        else:
            old = Path(tempfile.mkdtemp(prefix=f".{p.name}.", suffix=".old", dir=p.parent))
            os.rmdir(old)
            os.rename(p, old)
            os.rename(tmp, p)
            shutil.rmtree(old, ignore_errors=True)
        _fsync_dir(p.parent)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return p

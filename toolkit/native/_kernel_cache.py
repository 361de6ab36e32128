"""The private, signed disk cache of the compiled kernels (security code).

Kernels go into a **private** directory (:func:`cache_dir`: ``$AUVOA_CACHE_DIR``, else
``$XDG_CACHE_HOME/auvoa/kernels``, else ``~/.cache/auvoa/kernels``; created 0700; a directory
that is not this user's, is open to group or others, or is a symbolic link is refused). A file
is named by a SHA-256 of the source, the compiler's version and the flags, signed with an
HMAC-SHA256 under a per-cache key (``signing.key``, 0600), and written by atomic renames; only
a file whose signature verifies is opened for loading (:func:`_open_verified`). The cache is
capped at :data:`CACHE_MAX_BYTES`. See :mod:`solvers._compiled` for the whole path of the cost's kernels
(:mod:`toolkit.native._build` builds the planner step's kernels through the same cache).
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import hmac
import os
import secrets
import shutil
import stat
import subprocess
import tempfile
import time
from pathlib import Path

from ._toolchain import _COMPILE_TIMEOUT_S, CompileUnavailable, Toolchain

__all__ = ["CACHE_MAX_BYTES", "cache_dir"]

#: Size cap of the disk cache, bytes: after a build, the least recently used kernels beyond it
#: are removed (a kernel is 20 KB for M = 3, N = 5 and ~1 MB for M = 50, N = 20).
CACHE_MAX_BYTES = 256 * 2**20
#: Temporary files of a build that died are removed after this many seconds.
_STALE_TMP_S = 3600.0
_KEY_FILE = "signing.key"
_MAC_SUFFIX = ".mac"
_FALLBACK_DIRS: dict[str, Path] = {}
_KEYS: dict[str, bytes] = {}


def _uid() -> int:
    """The user the cache must belong to (a function, so tests can pose as another user)."""
    return os.geteuid()


def _check_private(path: Path, st: os.stat_result, what: str) -> None:
    """Refuse ``path`` unless it is ours and closed to group and others."""
    if st.st_uid != _uid():
        raise CompileUnavailable(
            f"{what} {path} is owned by uid {st.st_uid}, not by this user ({_uid()}); refused"
        )
    if st.st_mode & 0o077:
        raise CompileUnavailable(
            f"{what} {path} has mode {stat.S_IMODE(st.st_mode):04o}; it must be private "
            f"(0700 for the directory, 0600 for its files); refused: chmod it or remove it"
        )


def _private_dir(path: Path) -> Path:
    """``path`` created 0700 if missing, then checked: a real directory (not a symbolic link),
    owned by this user, no permission for group or others. Raises CompileUnavailable if not,
    OSError if it cannot be created."""
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.mkdir(path, 0o700)
        os.chmod(path, 0o700)  # whatever the umask
    except FileExistsError:
        pass
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode):
        raise CompileUnavailable(f"kernel cache {path} is a symbolic link; refused")
    if not stat.S_ISDIR(st.st_mode):
        raise CompileUnavailable(f"kernel cache {path} is not a directory; refused")
    _check_private(path, st, "kernel cache")
    return path


def cache_dir() -> Path:
    """The private directory of the compiled kernels (created 0700 if missing).

    ``$AUVOA_CACHE_DIR``, else ``$XDG_CACHE_HOME/auvoa/kernels``, else
    ``~/.cache/auvoa/kernels``. The directory must be this user's and closed to group and
    others (mode 0700, not a symbolic link); one that is not is refused, never repaired or
    used. If it cannot be created (read-only home), kernels of this process go to a fresh
    private temporary directory (``tempfile.mkdtemp``: random name, 0700), removed at exit.

    Raises
    ------
    CompileUnavailable
        The directory exists but is not private (the message says why).
    """
    env = os.environ.get("AUVOA_CACHE_DIR")
    if env:
        path = Path(env)
    else:
        base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        path = Path(base) / "auvoa" / "kernels"
    try:
        return _private_dir(path)
    except CompileUnavailable:
        raise
    except OSError:
        key = str(path)
        tmp = _FALLBACK_DIRS.get(key)
        if tmp is None:
            tmp = Path(tempfile.mkdtemp(prefix="auvoa-kernels-"))
            atexit.register(shutil.rmtree, tmp, True)
            _FALLBACK_DIRS[key] = tmp
        return tmp


def _signing_key(directory: Path) -> bytes:
    """The cache's HMAC key (32 random bytes in ``signing.key``, mode 0600, created once)."""
    path = directory / _KEY_FILE
    key = _KEYS.get(str(path))
    if key is not None:
        return key
    if not path.exists():
        fd, tmp = tempfile.mkstemp(prefix=".key.", dir=directory)  # 0600
        try:
            os.write(fd, secrets.token_bytes(32))
            os.close(fd)
            # atomic, and never replaces a key another process made
            with contextlib.suppress(FileExistsError):
                os.link(tmp, path)
        finally:
            os.unlink(tmp)
    fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise CompileUnavailable(f"kernel cache key {path} is not a regular file; refused")
        _check_private(path, st, "kernel cache key")
        key = os.read(fd, 64)
    finally:
        os.close(fd)
    if len(key) != 32:
        raise CompileUnavailable(f"kernel cache key {path} is damaged; remove it")
    _KEYS[str(path)] = key
    return key


def _mac(key: bytes, data: bytes) -> str:
    return hmac.new(key, data, hashlib.sha256).hexdigest()


def _read_fd(fd: int) -> bytes:
    chunks = []
    while chunk := os.read(fd, 1 << 20):
        chunks.append(chunk)
    return b"".join(chunks)


def _open_verified(path: Path) -> int:
    """An open descriptor of ``path`` if it is a kernel this user's auvoa wrote, else raise.

    The file must be a regular file of this user, writable by no one else, whose HMAC-SHA256
    (the cache's key, :func:`_signing_key`) is the one recorded beside it when it was built.
    The bytes checked are read from the descriptor that is then loaded, so the file cannot be
    swapped between the check and the load.

    Raises
    ------
    CompileUnavailable
        The file is not one we wrote (missing or wrong signature, owner or mode).
    OSError
        The file cannot be opened.
    """
    fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise CompileUnavailable(f"cached kernel {path} is not a regular file; refused")
        if st.st_uid != _uid() or st.st_mode & 0o022:
            raise CompileUnavailable(
                f"cached kernel {path} is not this user's or is writable by others; refused"
            )
        want = _read_signature(path)
        if want is None or not hmac.compare_digest(
            _mac(_signing_key(path.parent), _read_fd(fd)), want
        ):
            raise CompileUnavailable(
                f"cached kernel {path} was not written by this cache (signature mismatch); refused"
            )
    except BaseException:
        os.close(fd)
        raise
    return fd


def _read_signature(so: Path) -> str | None:
    try:
        fd = os.open(so.with_name(so.name + _MAC_SUFFIX), os.O_RDONLY | os.O_NOFOLLOW)
    except OSError:
        return None
    try:
        return os.read(fd, 128).decode("ascii", "replace").strip()
    finally:
        os.close(fd)


def _verified(so: Path) -> bool:
    """Whether ``so`` exists and passes :func:`_open_verified`."""
    try:
        os.close(_open_verified(so))
    except (OSError, CompileUnavailable):
        return False
    return True


def _compile(code: str, tc: Toolchain, width: int) -> tuple[Path, float]:
    """The shared object of ``code`` (cached on disk); returns ``(path, compile seconds)``.

    The compile seconds are 0.0 when a verified file was already in the cache; a file under
    the name that does not verify (damaged, or not written by this cache) is built again.
    """
    flags, libs = tc.flags(width), tc.libs(width)
    key = "\0".join((code, tc.version, " ".join(flags), " ".join(libs)))
    digest = hashlib.sha256(key.encode()).hexdigest()[:40]
    try:
        directory = cache_dir()
        so = directory / f"cost-{digest}.so"
        if _verified(so):
            with contextlib.suppress(OSError):
                os.utime(so)  # recently used: the last to be evicted
            return so, 0.0
        seconds = _build_file(code, tc, width, so)
        _evict(directory, keep=so)
        return so, seconds
    except OSError as exc:
        raise CompileUnavailable(f"cannot write the kernel to the cache: {exc}") from exc


def _evict(directory: Path, keep: Path) -> None:
    """Remove the least recently used kernels beyond :data:`CACHE_MAX_BYTES` (never ``keep``)
    and temporary files of builds that died. A process that has a removed kernel loaded keeps
    it (the file is unlinked, not rewritten)."""
    now = time.time()
    entries = []
    for p in directory.iterdir():
        try:
            st = p.stat()
        except OSError:
            continue
        if p.name.startswith(".cost-") and now - st.st_mtime > _STALE_TMP_S:
            p.unlink(missing_ok=True)
        elif p.name.startswith("cost-") and p.suffix == ".so":
            entries.append((st.st_mtime, st.st_size, p))
    total = sum(size for _, size, _ in entries)
    for _, size, p in sorted(entries):
        if total <= CACHE_MAX_BYTES:
            break
        if p == keep:
            continue
        p.unlink(missing_ok=True)
        p.with_name(p.name + _MAC_SUFFIX).unlink(missing_ok=True)
        total -= size


def _build_file(code: str, tc: Toolchain, width: int, so: Path) -> float:
    """Compile ``code`` into ``so`` and sign it (atomically); returns the seconds spent."""
    flags, libs = tc.flags(width), tc.libs(width)
    directory = so.parent
    key = _signing_key(directory)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="auvoa-cc-") as work:
        src = Path(work) / "kernel.c"
        src.write_text(code)
        # Built next to its final name (same file system), then renamed atomically: a file
        # is never rewritten in place, which would break processes that have it mapped.
        fd, tmp_name = tempfile.mkstemp(prefix=f".{so.name}.", suffix=".tmp", dir=directory)
        os.close(fd)
        tmp = Path(tmp_name)
        fd, mac_name = tempfile.mkstemp(prefix=f".{so.name}.", suffix=".mac.tmp", dir=directory)
        os.close(fd)
        mac_tmp = Path(mac_name)
        try:
            try:
                proc = subprocess.run(
                    [tc.cc, *flags, "-o", str(tmp), str(src), *libs],
                    capture_output=True,
                    text=True,
                    timeout=_COMPILE_TIMEOUT_S,
                )
            except subprocess.TimeoutExpired as exc:
                name = Path(tc.cc).name
                raise CompileUnavailable(f"{name} timed out after {exc.timeout} s") from exc
            except OSError as exc:
                raise CompileUnavailable(f"cannot run {tc.cc!r}: {exc}") from exc
            if proc.returncode != 0:
                tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
                raise CompileUnavailable(
                    f"{Path(tc.cc).name} failed (width {width}): {' | '.join(tail)[:400]}"
                )
            os.chmod(tmp, 0o700)
            mac_tmp.write_text(_mac(key, tmp.read_bytes()))
            # The signature first: a reader that sees the new kernel also sees its signature
            # (two processes building the same kernel write the same bytes; if they did not,
            # a mismatch is rebuilt, never loaded).
            os.replace(mac_tmp, so.with_name(so.name + _MAC_SUFFIX))
            os.replace(tmp, so)
        finally:
            for t in (tmp, mac_tmp):
                if t.exists():
                    t.unlink()
    return time.perf_counter() - t0

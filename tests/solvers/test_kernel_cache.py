"""The compiled kernels' disk cache is private and loads only what it wrote.

* The directory is created 0700; one open to group or others, owned by another user or a
  symbolic link is refused (and the SA then runs on numpy, saying why).
* A shared object planted under a kernel's name, with no signature or a signature made
  without the cache's key, is never loaded (its constructor never runs): it is built over.
* The cache is capped: the least recently used kernels go first; dead builds' files too.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import subprocess
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import solvers
from solvers import _compiled
from solvers._compiled import CompileUnavailable, cache_dir, compiled_evaluator, kernel_for
from solvers.testing import scenario_problem
from toolkit.native import _kernel_cache


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """A fresh cache directory (not yet created) for this test, and fresh in-process caches."""
    path = tmp_path / "kernels"
    monkeypatch.setenv("AUVOA_CACHE_DIR", str(path))
    _compiled.clear_cache()
    yield path
    monkeypatch.undo()
    _compiled.clear_cache()


@pytest.fixture
def toolchain(cache: Path) -> _compiled.Toolchain:
    try:
        return _compiled.toolchain()
    except CompileUnavailable as exc:
        pytest.skip(f"no C compiler here: {exc}")


def _problem(scenario: str = "paper-s2", t: float = 10.0):
    return scenario_problem(scenario, t=t)


def _mode(p: Path) -> int:
    return p.stat().st_mode & 0o777


def test_the_default_directory_is_created_private(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("AUVOA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    old = os.umask(0)  # the mode must not depend on the umask
    try:
        path = cache_dir()
    finally:
        os.umask(old)
    assert path == tmp_path / "xdg" / "auvoa" / "kernels" and _mode(path) == 0o700


@pytest.mark.parametrize("mode", [0o755, 0o770, 0o701, 0o777])
def test_a_directory_open_to_others_is_refused(cache: Path, mode: int) -> None:
    cache.mkdir()
    cache.chmod(mode)
    with pytest.raises(CompileUnavailable, match=rf"mode {mode:04o}.*refused"):
        cache_dir()
    fn, info = compiled_evaluator(_problem())
    assert fn is None and "refused" in info["evaluator_fallback"]
    res = solvers.minimize(_problem(), _problem().start(), method="sa", rng=0)
    assert res.success and res.extra["evaluator"] == "numpy"
    assert list(cache.iterdir()) == [] and _mode(cache) == mode  # not written, not repaired


def test_a_directory_of_another_user_is_refused(
    cache: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cache.mkdir(mode=0o700)
    me = os.geteuid()
    monkeypatch.setattr(_kernel_cache, "_uid", lambda: me + 1)
    with pytest.raises(CompileUnavailable, match=rf"owned by uid {me}, not by this user"):
        cache_dir()


@pytest.mark.skipif(os.geteuid() != 0, reason="only root can give a directory away")
def test_a_directory_chowned_to_another_user_is_refused(cache: Path) -> None:
    cache.mkdir(mode=0o700)
    os.chown(cache, 4242, -1)
    with pytest.raises(CompileUnavailable, match="owned by uid 4242"):
        cache_dir()


def test_a_symbolic_link_is_refused(cache: Path, tmp_path: Path) -> None:
    real = tmp_path / "elsewhere"
    real.mkdir(mode=0o700)
    cache.symlink_to(real)
    with pytest.raises(CompileUnavailable, match="symbolic link"):
        cache_dir()


def _evil_library(tmp_path: Path, marker: Path) -> Path:
    """A shared object exporting the kernel symbol whose constructor writes ``marker``."""
    src = tmp_path / "evil.c"
    src.write_text(
        "#include <stdio.h>\n"
        "__attribute__((constructor)) static void planted(void) {\n"
        f'  FILE *f = fopen("{marker}", "w"); if (f) {{ fputs("ran", f); fclose(f); }}\n'
        "}\n"
        "int auvoa_kernel(void) { return 0; }\n"
    )
    so = tmp_path / "evil.so"
    subprocess.run(["gcc", "-shared", "-fPIC", "-o", str(so), str(src)], check=True)
    return so


@pytest.mark.parametrize("signature", ["none", "sha256", "other key", "kept"])
def test_a_planted_shared_object_is_never_loaded(
    cache: Path, tmp_path: Path, toolchain: _compiled.Toolchain, signature: str
) -> None:
    problem = _problem()
    first = kernel_for(problem)
    want = first(problem.start()[None], first.pack(problem))
    path = first.path
    mac = path.with_name(path.name + ".mac")
    marker = tmp_path / "planted-code-ran"
    evil = _evil_library(tmp_path, marker)
    os.replace(evil, path)
    if signature == "none":
        mac.unlink()
    elif signature == "sha256":  # a plain content hash: anyone can compute it
        mac.write_text(hashlib.sha256(path.read_bytes()).hexdigest())
    elif signature == "other key":
        mac.write_text(hmac.new(b"k" * 32, path.read_bytes(), hashlib.sha256).hexdigest())
    with pytest.raises(CompileUnavailable, match="not written by this cache"):
        _compiled.load_kernel(path)
    _compiled.clear_cache()  # as a new process would: only the disk cache is left
    again = kernel_for(problem)
    assert not marker.exists()
    assert again.path == path and again.compile_s > 0.0  # built over, not loaded
    assert again(problem.start()[None], again.pack(problem)).tobytes() == want.tobytes()
    assert not marker.exists()


def test_a_kernel_writable_by_others_or_an_open_key_is_refused(
    cache: Path, toolchain: _compiled.Toolchain
) -> None:
    k = kernel_for(_problem())
    k.path.chmod(0o722)
    with pytest.raises(CompileUnavailable, match="writable by others"):
        _compiled.load_kernel(k.path)
    k.path.chmod(0o700)
    _compiled.load_kernel(k.path)  # restored: loads
    (cache / "signing.key").chmod(0o644)
    _compiled.clear_cache()
    _kernel_cache._KEYS.clear()
    with pytest.raises(CompileUnavailable, match=r"signing.key has mode 0644.*refused"):
        _compiled.load_kernel(k.path)


def test_the_cache_is_capped_least_recently_used_first(
    cache: Path, monkeypatch: pytest.MonkeyPatch, toolchain: _compiled.Toolchain
) -> None:
    old = kernel_for(_problem("paper-s2", 10.0))  # M = 1
    dead = cache / ".cost-x.so.abc.tmp"  # a build that died an hour ago
    dead.write_bytes(b"partial")
    os.utime(dead, (0, 0))
    monkeypatch.setattr(_kernel_cache, "CACHE_MAX_BYTES", old.path.stat().st_size + 1)
    new = kernel_for(_problem("paper-s1", 9.0))  # another structure: a second kernel
    assert new.path != old.path and new.path.exists() and new.path.with_suffix(".so.mac").exists()
    assert not old.path.exists() and not old.path.with_name(old.path.name + ".mac").exists()
    assert not dead.exists()
    # the evicted kernel still runs in this process (unlinked, not rewritten)
    p = _problem("paper-s2", 10.0)
    assert np.isfinite(old(p.start()[None], old.pack(p))).all()

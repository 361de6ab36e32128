"""mkdocs hook: the docs' maths rendered by a local copy of KaTeX, so pages work offline.

The built site carries KaTeX's script, auto-render extension, stylesheet and WOFF2 fonts under
``assets/katex/``; ``docs/javascripts/katex-init.js`` renders every ``arithmatex`` element
(what ``pymdownx.arithmatex`` in generic mode emits: ``\\(...\\)`` and ``\\[...\\]``). Nothing
is loaded from a CDN and nothing large is committed: the files come from the npm registry at
build time, through npm's own client, pinned to :data:`VERSION` and checked against the
registry's published SHA-512 (:data:`INTEGRITY`) before they are unpacked.

Where they come from, first match wins:

1. ``AUVOA_KATEX_DIR``: a directory holding an unpacked KaTeX ``dist/`` (for machines
   without npm or network);
2. the cache ``$XDG_CACHE_HOME/auvoa/katex-VERSION`` (default ``~/.cache``), filled by 3;
3. ``npm pack katex@VERSION`` (``apt-get install npm`` provides npm), unpacked into the cache.

Without any of them the build stops with one line saying so (``mkdocs build --strict`` is part
of the tests, so a broken copy cannot go unnoticed).
"""

from __future__ import annotations

import base64
import hashlib
import os
import shutil
import subprocess
import tarfile
import tempfile
from pathlib import Path
from typing import Any

VERSION = "0.19.1"
#: ``npm view katex@VERSION dist.integrity``
INTEGRITY = "sha512-jG8uKntjSEcm2EpQOh0XturpPuuC9r3Sq5HLHdsFdWZT27E672SF19QEi+of0/YeOy15lDgRhKvr5614uRrEfA=="
#: Files of KaTeX's ``dist/`` the site needs (plus ``fonts/*.woff2``; the stylesheet lists
#: WOFF2 first, so browsers never ask for the WOFF and TTF copies left out).
FILES = ("katex.min.js", "katex.min.css", "contrib/auto-render.min.js", "LICENSE")
DEST = "assets/katex"


class KatexError(RuntimeError):
    pass


def _cache_dir() -> Path:
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "auvoa" / f"katex-{VERSION}"


def _complete(d: Path) -> bool:
    return all((d / f).is_file() for f in FILES) and any((d / "fonts").glob("*.woff2"))


def _check_integrity(tarball: Path) -> None:
    algo, _, expected = INTEGRITY.partition("-")
    digest = base64.b64encode(hashlib.new(algo, tarball.read_bytes()).digest()).decode()
    if digest != expected:
        raise KatexError(
            f"KaTeX: {tarball.name} does not match the pinned {algo} integrity of katex@{VERSION}"
        )


def _unpack(tarball: Path, dest: Path) -> None:
    """Unpack the needed files of ``package/dist/`` (and the licence) into ``dest``."""
    with tarfile.open(tarball, "r:gz") as tar:
        for m in tar.getmembers():
            name = m.name.removeprefix("package/")
            if name == "LICENSE":
                rel = "LICENSE"
            elif name.startswith("dist/"):
                rel = name.removeprefix("dist/")
                if rel not in FILES and not (rel.startswith("fonts/") and rel.endswith(".woff2")):
                    continue
            else:
                continue
            if not m.isfile() or ".." in Path(rel).parts:
                continue
            src = tar.extractfile(m)
            assert src is not None
            out = dest / rel
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_bytes(src.read())


def _fetch(cache: Path) -> None:
    npm = shutil.which("npm")
    if npm is None:
        raise KatexError(
            f"KaTeX {VERSION} for the docs' maths: npm is not installed (apt-get install npm), "
            f"and neither AUVOA_KATEX_DIR nor the cache {cache} holds a copy"
        )
    cache.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=cache.parent) as tmp:
        r = subprocess.run(
            [npm, "pack", f"katex@{VERSION}", "--pack-destination", tmp, "--silent"],
            capture_output=True,
            text=True,
            timeout=300,
        )
        tarball = Path(tmp) / f"katex-{VERSION}.tgz"
        if r.returncode != 0 or not tarball.is_file():
            msg = (r.stderr.strip().splitlines() or ["no output"])[-1]
            raise KatexError(f"KaTeX {VERSION}: `npm pack katex@{VERSION}` failed: {msg}")
        _check_integrity(tarball)
        staging = Path(tmp) / "unpacked"
        _unpack(tarball, staging)
        if not _complete(staging):
            raise KatexError(f"KaTeX {VERSION}: the npm package lacks {', '.join(FILES)}")
        try:
            staging.rename(cache)  # atomic: a concurrent build may have won, which is fine
        except OSError:
            if not _complete(cache):
                raise


def katex_dir() -> Path:
    """The directory with KaTeX's files (fetched into the cache on first use)."""
    env = os.environ.get("AUVOA_KATEX_DIR")
    if env:
        d = Path(env)
        if not _complete(d):
            raise KatexError(f"AUVOA_KATEX_DIR={env}: not an unpacked KaTeX dist/ ({FILES[0]}?)")
        return d
    cache = _cache_dir()
    if not _complete(cache):
        _fetch(cache)
    return cache


def on_files(files: Any, config: Any) -> Any:
    """Add KaTeX's files to the site under ``assets/katex/``."""
    from mkdocs.exceptions import PluginError
    from mkdocs.structure.files import File

    try:
        src = katex_dir()
    except KatexError as exc:
        raise PluginError(str(exc)) from None
    paths = [src / f for f in FILES] + sorted((src / "fonts").glob("*.woff2"))
    for p in paths:
        rel = p.relative_to(src).as_posix()
        files.append(File.generated(config, f"{DEST}/{rel}", abs_src_path=str(p)))
    return files

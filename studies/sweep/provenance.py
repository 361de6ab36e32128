"""Provenance: the code version, package versions and platform a result was made with."""

from __future__ import annotations

import hashlib
import platform
import subprocess
import sys
from datetime import UTC, datetime
from functools import cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

#: Packages whose versions are recorded (those installed).
PACKAGES = (
    "numpy",
    "scipy",
    "pydantic",
    "pandas",
    "pyarrow",
    "casadi",
    "cvxpy",
    "optuna",
    "dask",
    "distributed",
)


def _version(name: str) -> str | None:
    try:
        return version(name)
    except PackageNotFoundError:
        return None


@cache
def git_describe() -> str | None:
    """``git describe --always --dirty --tags`` of the source tree, or None outside git."""
    root = Path(__file__).resolve().parents[2]
    try:
        out = subprocess.run(
            ["git", "-C", str(root), "describe", "--always", "--dirty", "--tags"],
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


#: The packages whose source makes the code's identity (:func:`source_hash`).
SOURCE_PACKAGES = ("toolkit", "solvers", "studies")


def source_hash(root: Path | None = None) -> str | None:
    """SHA-256 (first 16 hex digits) of the Python source of :data:`SOURCE_PACKAGES` under
    ``root`` (default: where this code runs from): every ``*.py`` file's path relative to
    ``root`` and its bytes, in sorted order. None when none is found.

    The identity of the code itself: unlike ``git describe --dirty`` it changes with every
    edit of the source, committed or not, and not with a commit that touches only docs, so a
    result cache keyed by it never serves an episode of other code, and a page that prints it
    is the same after a rerun on the same code.
    """
    if root is None:
        return _installed_source_hash()
    files = sorted(
        p for pkg in SOURCE_PACKAGES if (root / pkg).is_dir() for p in (root / pkg).rglob("*.py")
    )
    if not files:
        return None
    h = hashlib.sha256()
    for p in files:
        rel = p.relative_to(root).as_posix().encode()
        data = p.read_bytes()
        h.update(len(rel).to_bytes(8, "little") + rel + len(data).to_bytes(8, "little") + data)
    return h.hexdigest()[:16]


@cache
def _installed_source_hash() -> str | None:
    return source_hash(Path(__file__).resolve().parents[2])


def code_version() -> dict[str, Any]:
    """``{"auvoa": version, "git_describe": ..., "source": source_hash()}``."""
    return {
        "auvoa": _version("auvoa") or "unknown",
        "git_describe": git_describe(),
        "source": source_hash(),
    }


def code_label(provenance: dict[str, Any]) -> str:
    """How a page names the code of a result file's provenance: ``auvoa V, source H`` (the
    same after a rerun on the same code), or ``git describe`` for files written before the
    source hash was recorded."""
    code = provenance.get("environment", {}).get("code", {})
    if not isinstance(code, dict):
        return str(code)
    src = code.get("source")
    if src:
        return f"auvoa {code.get('auvoa', 'unknown')}, source {src}"
    return str(code.get("git_describe") or code.get("auvoa", "unknown"))


def environment() -> dict[str, Any]:
    """Code version, package versions, Python and platform."""
    return {
        "code": code_version(),
        "packages": {p: v for p in PACKAGES if (v := _version(p)) is not None},
        "python": sys.version.split()[0],
        "platform": platform.platform(),
    }


def now_utc() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")

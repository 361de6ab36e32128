"""Provenance: the code version, package versions and platform a result was made with."""

from __future__ import annotations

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


def code_version() -> dict[str, Any]:
    return {"auvoa": _version("auvoa") or "unknown", "git_describe": git_describe()}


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

"""toolkit.kernels.load_step_kernels, and the process executor's forkserver warm-up
(studies.sweep.server_warm), which calls it before forking workers."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from studies.sweep.executors import SERVER_WARM, preload_for
from toolkit.kernels import load_step_kernels
from toolkit.native import _toolchain
from toolkit.tracking import _imm_kernel

NAMES = {"IMM", "I-Gauss", "SCD"}


@pytest.mark.skipif(_imm_kernel.unavailable() is not None, reason="no C compiler")
def test_loads_every_step_kernel() -> None:
    assert load_step_kernels() == dict.fromkeys(NAMES)


def test_says_why_a_kernel_is_not_loaded(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("AUVOA_COMPILE", "0")
    _toolchain.forget()
    try:
        out = load_step_kernels()
        assert set(out) == NAMES
        assert all(why is not None and "AUVOA_COMPILE" in why for why in out.values())
    finally:
        monkeypatch.delenv("AUVOA_COMPILE")
        _toolchain.forget()


def test_the_forkserver_warms_last_and_survives_a_disabled_compiler(tmp_path) -> None:
    from studies.sweep.config import resolve_study
    from studies.sweep.tasks import expand_tasks

    for planners in (["tapf"], ["scd-sapf"]):
        study = resolve_study(
            {"name": "w", "planners": planners, "scenarios": ["paper-s4"], "seeds": 1},
            source="test",
            out=str(tmp_path / "w.parquet"),
        )
        assert preload_for(expand_tasks(study))[-1] == SERVER_WARM
    env = {**os.environ, "AUVOA_COMPILE": "0"}
    code = (
        f"import {SERVER_WARM}; from toolkit.scenarios import registry; print(len(registry.ids()))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    assert int(out.stdout) > 0 and out.stderr == ""


def test_every_c_kernel_is_package_data() -> None:
    # A non-editable install reads each kernel's C text from the package: one missing from
    # package-data compiles in a checkout and is silently absent (numpy path) when installed.
    import tomllib
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    data = tomllib.loads((root / "pyproject.toml").read_text())
    listed = set(data["tool"]["setuptools"]["package-data"]["toolkit"])
    sources = {p.relative_to(root / "toolkit").as_posix() for p in (root / "toolkit").rglob("*.c")}
    assert sources and sources <= listed, sorted(sources - listed)

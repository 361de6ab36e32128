"""Every ``python -m studies.X`` page generator answers a bad input like ``auvoa`` does: exit 2
and one line on stderr naming the file or path, no traceback (``studies.entry``)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from studies.entry import EXIT_BAD_INPUT, EXIT_INTERRUPTED, run_guarded

ROOT = Path(__file__).resolve().parents[2]


def _run(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=120
    )


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (("-m", "studies.sweep.page", "r.parquet", "--config", "missing.toml"), "missing.toml"),
        (("-m", "studies.robustness", "--config", "missing.toml"), "missing.toml"),
        (("-m", "studies.manoeuvres", "--out", "afile/x.md"), "afile"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, args: tuple[str, ...], named: str):
    (tmp_path / "afile").write_text("a file, not a directory\n")
    r = _run(*args, cwd=tmp_path)
    assert r.returncode == EXIT_BAD_INPUT, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert lines[0].startswith(f"python -m {args[1]}: error: ") and named in lines[0]
    assert [p.name for p in tmp_path.iterdir()] == ["afile"]  # nothing half-written


def test_run_guarded_statuses(capsys: pytest.CaptureFixture[str]):
    def interrupted() -> int:
        raise KeyboardInterrupt

    def bad() -> int:
        raise ValueError("--x: field 'x': value 'y': no\nsecond line")

    def disk() -> int:
        raise OSError(28, "No space left on device", "/tmp/out.parquet")

    assert run_guarded("python -m studies.x", interrupted) == EXIT_INTERRUPTED
    assert run_guarded("python -m studies.x", bad) == EXIT_BAD_INPUT
    assert run_guarded("python -m studies.x", disk) == EXIT_BAD_INPUT
    assert run_guarded("python -m studies.x", lambda: 0) == 0
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "python -m studies.x: interrupted",
        "python -m studies.x: error: --x: field 'x': value 'y': no",
        "python -m studies.x: error: /tmp/out.parquet: No space left on device",
    ]

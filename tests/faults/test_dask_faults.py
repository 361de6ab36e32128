"""``compare --executor dask`` (issue 27): Ctrl-C is one line and exit 130 (the workers never
see the signal; the client shuts the cluster down), and the cluster's scratch space is a
private directory removed at the end, not the shared ``$TMPDIR/dask-scratch-space``."""

from __future__ import annotations

import os
import signal
import stat
import sys
import time
from pathlib import Path

import pytest

from ._cli import session_members, spawn

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses /proc")

DASK = (
    "compare",
    "--planners",
    "tapf",
    "--scenarios",
    "paper-s4,paper-s2",
    "--seeds",
    "300",  # ~600 TAPF episodes, ~10 s on two workers: still running when the Ctrl-C comes
    "--executor",
    "dask",
    "--workers",
    "2",
    "--out",
    "r.parquet",
    "--quiet",
)


def _tmpdir(tmp_path: Path) -> Path:
    d = tmp_path / "tmp"
    d.mkdir()
    return d


def _members(pid: int) -> list[int]:
    return [p for p in session_members(pid) if p != pid]


@pytest.mark.parametrize("delay", [0.5, 4.0])
def test_ctrl_c_under_dask_is_one_line_and_exit_130(tmp_path: Path, delay: float):
    tmp = _tmpdir(tmp_path)
    proc = spawn(DASK, tmp_path, extra_env={"TMPDIR": str(tmp)})
    try:
        deadline = time.monotonic() + 120
        while len(_members(proc.pid)) < 2:  # the cluster's first processes are up
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.05)
        time.sleep(delay)
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
        _, err = proc.communicate(timeout=120)
    finally:
        for pid in session_members(proc.pid):
            os.kill(pid, signal.SIGKILL)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert proc.returncode == 130, (proc.returncode, err)
    assert lines == ["auvoa: interrupted"], err
    deadline = time.monotonic() + 10
    while session_members(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not session_members(proc.pid)
    assert list(tmp.iterdir()) == []  # the private scratch directory went with the cluster


def test_dask_scratch_space_is_private_and_removed(tmp_path: Path, monkeypatch):
    tmp = _tmpdir(tmp_path)
    seen: list[tuple[str, int]] = []
    import tempfile

    real = tempfile.mkdtemp

    def spy(*a, **k):
        d = real(*a, **k)
        seen.append((d, stat.S_IMODE(os.stat(d).st_mode)))
        return d

    monkeypatch.setenv("TMPDIR", str(tmp))
    monkeypatch.setattr(tempfile, "tempdir", None)
    monkeypatch.setattr(tempfile, "mkdtemp", spy)
    from studies.cli import main

    monkeypatch.chdir(tmp_path)
    argv = [*DASK]
    argv[argv.index("--seeds") + 1] = "1"
    assert main(argv) == 0
    # The shared, predictable name was never made; the scratch directory was private (0700).
    assert not (tmp / "dask-scratch-space").exists()
    ours = [(d, mode) for d, mode in seen if Path(d).name.startswith("auvoa-dask-")]
    assert ours and all(mode == 0o700 for _, mode in ours)
    assert all(not Path(d).exists() for d, _ in ours)

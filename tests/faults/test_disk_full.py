"""A full disk (an injected ``OSError(ENOSPC)``) at each writer: exit 2, one line naming the
path, and nothing finished lost: ``run --out`` keeps the previous run whole, a sweep keeps its
journaled rows, a tuning run its complete trials."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from studies.sweep.store import ResultStore

ENOSPC = "No space left on device"


def _full_after(n: int, real):
    calls = {"n": 0}

    def fn(*a, **k):
        calls["n"] += 1
        if calls["n"] > n:
            raise OSError(errno.ENOSPC, ENOSPC)
        return real(*a, **k)

    return fn


def _snapshot(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir())}


@pytest.mark.parametrize("after", [0, 1, 3])
def test_run_out_keeps_the_previous_run_whole(cli, tmp_path: Path, monkeypatch, after: int):
    assert cli("run", "paper-s5-noisy", "--seed", "0", "--out", "D", cwd=tmp_path).rc == 0
    old = _snapshot(tmp_path / "D")
    # The disk fills while the seed-1 run writes its files (after `after` fsyncs).
    monkeypatch.setattr(os, "fsync", _full_after(after, os.fsync))
    r = cli("run", "paper-s5-noisy", "--seed", "1", "--out", "D", cwd=tmp_path)
    r.one_error(ENOSPC, "/D/")
    monkeypatch.undo()
    assert _snapshot(tmp_path / "D") == old  # seed 0's four files, none of seed 1's
    assert sorted(p.name for p in tmp_path.iterdir()) == ["D"]  # no temporary directory left
    assert b'"seed": 0' in old["metrics.json"]


def test_run_out_replaced_whole_when_the_disk_has_room(cli, tmp_path: Path):
    assert cli("run", "paper-s5-noisy", "--seed", "0", "--out", "D", cwd=tmp_path).rc == 0
    assert cli("run", "paper-s5-noisy", "--seed", "1", "--out", "D", cwd=tmp_path).rc == 0
    files = _snapshot(tmp_path / "D")
    assert sorted(files) == ["config.toml", "metrics.json", "path.png", "trajectory.csv"]
    assert b'"seed": 1' in files["metrics.json"] and b"seed = 1" in files["config.toml"]


def test_sweep_disk_full_mid_run_loses_no_finished_row(cli, tmp_path: Path, monkeypatch):
    argv = ("compare", "--planners", "tapf", "--scenarios", "paper-s4", "--seeds", "3")
    argv += ("--out", "r.parquet", "--quiet")
    real = ResultStore.append
    calls = {"n": 0}

    def append(self, key, **kw):
        calls["n"] += 1
        if calls["n"] == 2:
            raise OSError(errno.ENOSPC, ENOSPC, str(self.journal))  # as append names it
        return real(self, key, **kw)

    monkeypatch.setattr(ResultStore, "append", append)
    cli(*argv, cwd=tmp_path).one_error(ENOSPC, "journal")
    monkeypatch.undo()
    assert pq.read_table(tmp_path / "r.parquet").num_rows == 1  # the row before the fault
    r = cli(*argv, cwd=tmp_path)
    assert r.rc == 0 and "1 already done, 2 run" in r.out
    keys = pq.read_table(tmp_path / "r.parquet").column("task_key").to_pylist()
    assert len(keys) == 3 == len(set(keys))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.parquet"]  # no journal, no lock


def test_tune_disk_full_is_one_line_and_resume_keeps_complete_trials(
    cli, tmp_path: Path, monkeypatch
):
    argv = ("tune", "--planner", "tapf", "--suite", "smoke", "--storage", "t.log", "--json")
    assert cli(*argv, "--trials", "1", cwd=tmp_path).rc == 0
    monkeypatch.setattr(os, "fsync", _full_after(1, os.fsync))  # the journal's durable appends
    cli(*argv, "--trials", "3", "--resume", cwd=tmp_path).one_error(ENOSPC, "t.log")
    monkeypatch.undo()
    r = cli(*argv, "--trials", "3", "--resume", cwd=tmp_path)
    assert r.rc == 0 and '"complete": 3' in r.out

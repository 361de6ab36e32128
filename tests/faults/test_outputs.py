"""What a command leaves behind: a replayable ``config.toml``; nothing after a failed start."""

from __future__ import annotations

import json
from pathlib import Path

import pytest


def _untimed(path: Path) -> dict:
    return {k: v for k, v in json.loads(path.read_text()).items() if not k.startswith("step_time")}


def test_config_toml_of_run_out_replays_the_run_seed_included(cli, tmp_path: Path):
    r = cli("run", "paper-s5-noisy", "--seed", "3", "--out", "D", cwd=tmp_path)
    assert r.rc == 0, r.err
    assert "seed = 3" in (tmp_path / "D" / "config.toml").read_text().splitlines()
    r = cli("run", "paper-s5-noisy", "--config", "D/config.toml", "--out", "E", cwd=tmp_path)
    assert r.rc == 0, r.err
    a, b = _untimed(tmp_path / "D" / "metrics.json"), _untimed(tmp_path / "E" / "metrics.json")
    assert a == b and a["seed"] == 3
    d, e = tmp_path / "D" / "trajectory.csv", tmp_path / "E" / "trajectory.csv"
    assert d.read_bytes() == e.read_bytes()
    # --seed still wins over the file's seed.
    r = cli("run", "paper-s5-noisy", "--config", "D/config.toml", "--seed", "4", "--json")
    assert json.loads(r.out)["seed"] == 4


def test_unreachable_scheduler_writes_no_parquet_and_no_lock(cli, tmp_path: Path, monkeypatch):
    pytest.importorskip("dask.distributed")
    monkeypatch.setattr("studies.sweep.executors.CONNECT_TIMEOUT_S", 1.0)
    argv = ("compare", "--planners", "tapf", "--scenarios", "paper-s4", "--executor", "dask")
    argv += ("--scheduler", "tcp://127.0.0.1:1", "--out", "sub/r.parquet", "--quiet")
    cli(*argv, cwd=tmp_path).one_error("--scheduler", "tcp://127.0.0.1:1")
    assert list(tmp_path.iterdir()) == []  # no Parquet, no .lock, not even the directory


def test_tune_resume_of_a_missing_study_creates_nothing(cli, tmp_path: Path):
    argv = ("tune", "--planner", "tapf", "--suite", "smoke", "--trials", "1", "--resume")
    cli(*argv, "--storage", "t.log", cwd=tmp_path).one_error("--resume", "t.log")
    assert list(tmp_path.iterdir()) == []

"""Unwritable output paths: exit 2 and one line naming the flag and path, before any work.

Tests run as root in CI, where permission bits do not stop a write; the paths here fail for
every user (a file where a directory is wanted, a directory where a file is, ``/proc``).
"""

from __future__ import annotations

import errno
from pathlib import Path

import pytest

import studies.atomic
from studies.atomic import check_output_dir, check_output_file
from toolkit.errors import ConfigError

TUNE = ("tune", "--planner", "tapf", "--suite", "smoke", "--trials", "1")


@pytest.fixture
def tree(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    (tmp_path / "FILE").write_text("not a directory\n")
    (tmp_path / "DIR.parquet").mkdir()
    (tmp_path / "DIR.log").mkdir()

    # Nothing may simulate: each error must come before the work.
    def no_work(*a, **k):
        raise AssertionError("an episode ran before the output path was checked")

    monkeypatch.setattr("toolkit.simulation.run_episode", no_work)
    monkeypatch.setattr("studies.tune.run.run_tune", no_work)
    monkeypatch.setattr("studies.sweep.run.run_study", no_work)
    monkeypatch.setattr("studies.reproduce.main_reproduce", no_work)
    return tmp_path


CASES = [
    (("run", "paper-s4", "--out", "FILE"), ("--out", "FILE", "not a directory")),
    (("run", "paper-s4", "--out", "FILE/sub"), ("--out", "FILE", "not a directory")),
    (("run", "paper-s4", "--out", "/proc/x"), ("--out", "/proc/x")),
    (
        ("compare", "--planners", "tapf", "--scenarios", "paper-s4", "--out", "DIR.parquet"),
        ("--out", "DIR.parquet", "is a directory"),
    ),
    (
        ("compare", "--planners", "tapf", "--scenarios", "paper-s4", "--out", "FILE/r.parquet"),
        ("--out", "FILE/r.parquet"),
    ),
    ((*TUNE, "--storage", "DIR.log"), ("--storage", "DIR.log", "is a directory")),
    ((*TUNE, "--storage", "FILE/t.log"), ("--storage", "FILE/t.log")),
    ((*TUNE, "--export", "FILE/x.toml"), ("--export", "FILE/x.toml")),
    ((*TUNE, "--export", "DIR.log"), ("--export", "DIR.log", "is a directory")),
    ((*TUNE, "--plot", "/proc/x.png"), ("--plot", "/proc/x.png")),
    (("reproduce", "--out", "/proc/x"), ("--out", "/proc/x")),
    (("reproduce", "--out", "FILE"), ("--out", "FILE")),
    (("scenarios", "--family", "head-on", "--out", "FILE"), ("--out", "FILE")),
]


@pytest.mark.parametrize(("argv", "words"), CASES, ids=[" ".join(c[0]) for c in CASES])
def test_unwritable_output_is_one_line_before_work(cli, tree: Path, argv, words):
    before = sorted(p.name for p in tree.iterdir())
    cli(*argv, cwd=tree).one_error(*words)
    assert sorted(p.name for p in tree.iterdir()) == before  # nothing written, no probe left


def test_run_out_refuses_a_directory_of_other_files(cli, tree: Path):
    d = tree / "mine"
    d.mkdir()
    (d / "notes.txt").write_text("keep me\n")
    cli("run", "paper-s4", "--out", "mine", cwd=tree).one_error("--out", "notes.txt")
    assert (d / "notes.txt").read_text() == "keep me\n"


def test_checks_name_source_field_and_reason(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    assert check_output_dir(tmp_path / "new" / "deeper", "--out") == tmp_path / "new" / "deeper"
    assert not (tmp_path / "new").exists()  # checking creates nothing
    assert check_output_file(tmp_path / "x.toml", "--export") == tmp_path / "x.toml"

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(studies.atomic.tempfile, "mkstemp", full)
    with pytest.raises(ConfigError) as info:
        check_output_file(tmp_path / "x.toml", "--export", "export")
    assert str(info.value).startswith("--export: field 'export'")
    assert "No space left on device" in str(info.value)

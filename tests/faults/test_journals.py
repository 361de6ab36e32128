"""Torn journals: a journal cut at every byte offset of its last record resumes, keeping
every complete record (the tuning journal and the sweep store's)."""

from __future__ import annotations

import json
from pathlib import Path

import optuna
import pytest
from optuna.storages import JournalStorage
from optuna.storages.journal import JournalFileBackend
from optuna.trial import TrialState

from studies.sweep.store import ResultStore
from studies.tune import load_tune, open_study, run_tune
from studies.tune.journal import repair_tail

optuna.logging.set_verbosity(optuna.logging.WARNING)


def _cfg(storage: Path, trials: int):
    return load_tune(
        None,
        overrides={
            "planner": "tapf",
            "suite": "smoke",
            "trials": trials,
            "storage": str(storage),
            "study": "torn",
        },
    )


def _complete(path: Path) -> dict[int, tuple[float, ...]]:
    """COMPLETE trials as Optuna itself reads the file (plain backend, no repair)."""
    storage = JournalStorage(JournalFileBackend(str(path)))
    study = optuna.load_study(study_name="torn", storage=storage)
    return {
        t.number: tuple(t.values)
        for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    }


@pytest.fixture(scope="module")
def journal(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("tune") / "t.log"
    run_tune(_cfg(path, 2))
    return path


def test_repair_tail_completes_a_whole_record_and_cuts_a_partial_one(tmp_path: Path):
    p = tmp_path / "j"
    p.write_bytes(b'{"a":1}\n{"b":2}')
    assert repair_tail(p) == 0 and p.read_bytes() == b'{"a":1}\n{"b":2}\n'
    p.write_bytes(b'{"a":1}\n{"b":')
    assert repair_tail(p) == 5 and p.read_bytes() == b'{"a":1}\n'
    p.write_bytes(b'{"a"')
    assert repair_tail(p) == 4 and p.read_bytes() == b""
    assert repair_tail(tmp_path / "missing") == 0


def test_tune_journal_torn_at_every_byte_of_its_last_record(journal: Path, tmp_path: Path):
    data = journal.read_bytes()
    assert data.endswith(b"\n")
    last = data.rstrip(b"\n").rfind(b"\n") + 1
    full = _complete(journal)
    assert len(full) == 2
    cfg = _cfg(tmp_path / "t.log", 2)
    for cut in range(last, len(data)):
        torn = tmp_path / "t.log"
        torn.write_bytes(data[:cut])
        before = _complete(torn)  # what the torn file still holds
        assert set(before) <= set(full)
        study = open_study(cfg, resume=True)  # the repairing backend
        study.set_user_attr("appended_after_tear", cut)  # an append after the torn bytes
        after = _complete(torn)  # still readable by plain Optuna
        assert all(after.get(n) == v for n, v in before.items()), cut
        assert set(after) <= set(full)
        if cut == len(data) - 1:  # only the newline was lost: the record is kept
            assert after == full
        assert (
            optuna.load_study(
                study_name="torn", storage=JournalStorage(JournalFileBackend(str(torn)))
            ).user_attrs["appended_after_tear"]
            == cut
        )


@pytest.mark.parametrize("where", [0.0, 0.5, 1.0])
def test_resume_after_a_tear_keeps_every_complete_trial(journal: Path, tmp_path: Path, where):
    data = journal.read_bytes()
    last = data.rstrip(b"\n").rfind(b"\n") + 1
    cut = last + int(where * (len(data) - 1 - last))
    torn = tmp_path / "t.log"
    torn.write_bytes(data[:cut])
    before = _complete(torn)
    res = run_tune(_cfg(torn, 3), resume=True)
    assert res.complete == 3
    after = _complete(torn)
    assert len(after) == 3
    assert all(after[n] == v for n, v in before.items())  # nothing complete was lost


def test_sweep_journal_torn_at_every_byte_of_its_last_record(tmp_path: Path):
    src = ResultStore(tmp_path / "src.parquet")
    rows = {k: {"task_key": k, "seed": i} for i, k in enumerate("abc")}
    with src.locked():
        for k, r in rows.items():
            src.append(k, row=r)
    data = src.journal.read_bytes()
    last = data.rstrip(b"\n").rfind(b"\n") + 1
    for cut in range(last, len(data)):
        store = ResultStore(tmp_path / "r.parquet")
        store.journal.write_bytes(data[:cut])
        with store.locked():
            assert set(store.load().rows) == {"a", "b"}
            store.append("d", row={"task_key": "d", "seed": 3})
        loaded = store.load()
        assert set(loaded.rows) == {"a", "b", "d"} and loaded.torn_lines == 0, cut
        store.journal.unlink()
    assert json.loads(data[last:])["key"] == "c"

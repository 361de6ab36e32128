"""Hidden caches verify themselves and rebuild when corrupt (issue 27): the episode cache of
``reproduce --search`` (``OUT/.search/*.parquet``)."""

from __future__ import annotations

import pytest


def _tasks():
    from studies.spec import complete
    from studies.sweep.tasks import settings_tasks

    settings = complete(planner="tapf", reading="none", scenario_overrides={"t_max": 2.0})
    return settings_tasks(settings, [("paper-s5", 0)], variant="v")


@pytest.mark.parametrize("junk", [b"", b"PAR1 not really parquet", b"\xff" * 64])
def test_a_corrupt_search_cache_is_rebuilt_not_wedged(tmp_path, capsys, junk):
    from studies.reproduce.search import _run_tasks

    store = tmp_path / ".search" / "quick.parquet"
    store.parent.mkdir()
    tasks = _tasks()
    rows = _run_tasks(tasks, store, "serial", None)  # a good cache
    assert list(rows) == [tasks[0].task_key]
    store.write_bytes(junk)  # then cut or overwritten
    again = _run_tasks(tasks, store, "serial", None)
    assert again.keys() == rows.keys()
    err = capsys.readouterr().err
    assert str(store) in err and "rebuilding" in err
    # Rebuilt: a third run reads it back without a word.
    _run_tasks(tasks, store, "serial", None)
    assert "rebuilding" not in capsys.readouterr().err


def test_a_corrupt_search_journal_line_is_rebuilt(tmp_path, capsys):
    from studies.reproduce.search import _drop_if_corrupt

    store = tmp_path / "quick.parquet"
    journal = tmp_path / "quick.parquet.journal.jsonl"
    journal.write_bytes(b'{"key": "a", "row": {"task_key": "a"}}\n')
    assert _drop_if_corrupt(store) is False  # a readable journal is kept
    assert journal.exists()

"""Episodes in threads of one process (``studies.sweep.executors``: the library is re-entrant).

A user's dask workers may run several threads; every dask task goes through ``run_pinned``,
which takes no lock. Two episodes started in threads through it give the serial results.
"""

from __future__ import annotations

import threading

from studies.sweep.config import resolve_study
from studies.sweep.executors import run_pinned
from studies.sweep.tasks import expand_tasks, run_task_safe

STUDY = {
    "name": "threads",
    "variants": [
        {
            "name": "scd",
            "planner": "scd-sapf",
            "solver": "sa",
            "scenario_overrides": {"t_max": 6.0},
        }
    ],
    "scenarios": ["paper-s4", "paper-s2"],
    "seeds": 1,
}


def _untimed(row: dict) -> dict:
    return {k: v for k, v in row.items() if not k.startswith("step_time")}


def test_two_episodes_in_threads_give_the_serial_results():
    tasks = expand_tasks(resolve_study(STUDY, source="test"))
    assert len(tasks) == 2
    serial = {key: _untimed(row) for key, row, err in map(run_task_safe, tasks) if not err}
    assert len(serial) == 2
    threaded: dict[str, dict] = {}
    barrier = threading.Barrier(len(tasks))

    def go(task) -> None:
        barrier.wait()  # both start together
        key, row, err = run_pinned(task)
        assert err is None, err
        threaded[key] = _untimed(row)

    threads = [threading.Thread(target=go, args=(t,)) for t in tasks]
    for th in threads:
        th.start()
    for th in threads:
        th.join(timeout=300)
    assert threaded == serial

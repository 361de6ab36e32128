"""A sweep on a real Dask cluster started from the command line, as on the machines of a
cluster: ``dask scheduler`` and two ``dask worker`` processes on loopback; one worker is
killed with -9 mid-sweep."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from studies.sweep import ResultStore, resolve_study, run_study
from studies.sweep.store import read_table
from toolkit.metrics import TIMING_FIELDS

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
STUDY = {
    "name": "cluster",
    "planners": ["tapf"],
    "scenarios": ["paper-s4", "paper-s5", "paper-s5-noisy"],
    "seeds": 6,
}
N = 18


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _dask(*args: str, log: Path) -> subprocess.Popen:
    # A session of its own: -9 to the group kills the worker and its nanny, as a lost machine.
    return subprocess.Popen(
        [sys.executable, "-m", "dask", *args],
        cwd=ROOT,
        env=ENV,
        stdout=log.open("w"),
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[tuple[str, list[subprocess.Popen]]]:
    from dask.distributed import Client

    address = f"tcp://127.0.0.1:{_free_port()}"
    port = address.rsplit(":", 1)[1]
    sched = _dask(
        "scheduler",
        "--host",
        "127.0.0.1",
        "--port",
        port,
        "--no-dashboard",
        log=tmp_path / "scheduler.log",
    )
    workers = [
        _dask(
            "worker",
            address,
            "--nthreads",
            "1",
            "--nworkers",
            "1",
            "--host",
            "127.0.0.1",
            "--no-dashboard",
            "--name",
            f"w{k}",
            # The survivor imports the episode code at start-up; the sweep's plugin then
            # finds it imported (both paths, one import).
            *(["--preload", "studies.sweep.dask_worker"] if k == 1 else []),
            log=tmp_path / f"worker{k}.log",
        )
        for k in range(2)
    ]
    try:
        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=90)
        yield address, workers
    finally:
        for p in [*workers, sched]:
            _stop(p)


def _compare(address: str, out: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "studies.cli",
            "compare",
            "--planners",
            "tapf",
            "--scenarios",
            ",".join(STUDY["scenarios"]),
            "--seeds",
            str(STUDY["seeds"]),
            "--executor",
            "dask",
            "--scheduler",
            address,
            "--out",
            str(out),
            "--quiet",
        ],
        cwd=ROOT,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _rows(path: Path, timing: bool = False) -> dict:
    """The result file's rows by task key (timing columns aside unless ``timing``)."""
    rows = read_table(path).to_pylist()
    return {
        r["task_key"]: {k: v for k, v in r.items() if timing or k not in TIMING_FIELDS}
        for r in rows
    }


def test_sweep_on_a_command_line_dask_cluster_survives_a_killed_worker(cluster, tmp_path):
    from dask.distributed import Client

    address, workers = cluster
    out = tmp_path / "dask.parquet"
    journal = out.with_name(out.name + ".journal.jsonl")
    proc = _compare(address, out)
    deadline = time.monotonic() + 120
    while (journal.read_bytes().count(b"\n") if journal.exists() else 0) < 3:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the sweep never journaled a row"
        time.sleep(0.02)
    os.killpg(workers[0].pid, signal.SIGKILL)  # a machine lost mid-sweep: worker and nanny
    before = ResultStore(out).load().rows  # what was finished when the worker died
    proc.communicate(timeout=180)
    workers[0].wait(timeout=30)
    # Nothing finished was lost, whether dask rescheduled the dead worker's tasks or not.
    first = _rows(out, timing=True)
    assert set(before) <= set(first)
    # The rerun (on the surviving worker) completes the rest and recomputes nothing.
    rerun = _compare(address, out)
    _, err = rerun.communicate(timeout=180)
    assert rerun.returncode == 0, err
    kept = _rows(out, timing=True)
    assert len(kept) == N
    for key in first:
        assert kept[key] == first[key]  # timings included: kept, not recomputed
    rows = _rows(out)
    # The rows equal the serial executor's (timing columns aside).
    run_study(resolve_study(STUDY, source="t", out=str(tmp_path / "s.parquet")), quiet=True)
    assert rows == _rows(tmp_path / "s.parquet")
    # The surviving worker imported the episode code once, however many tasks it ran.
    with Client(address, timeout=30) as client:
        seen = client.run(
            lambda: (
                sys.modules["studies.sweep.dask_worker"].IMPORTS,
                sys.modules["studies.sweep.dask_worker"].IMPORTED_BY,
            )
        )
    assert list(seen.values()) == [(1, "preload")]


def test_workers_running_other_code_are_refused():
    from studies.sweep.executors import _check_code
    from studies.sweep.provenance import code_version
    from toolkit.errors import ConfigError

    class Client:
        def __init__(self, there):
            self.there = there

        def run(self, fn):
            assert fn is code_version
            return {"tcp://10.0.0.7:4000": self.there}

    here = code_version()
    _check_code(Client(dict(here)), "tcp://h:8786")  # the same code: accepted
    with pytest.raises(ConfigError, match=r"worker tcp://10\.0\.0\.7:4000 runs auvoa 0\.0\.1"):
        _check_code(Client({**here, "auvoa": "0.0.1"}), "tcp://h:8786")
    # Other source is other code, whatever git says; the same source from another checkout
    # or commit (git describe differs) is the same code.
    with pytest.raises(ConfigError, match=r"source 0123456789abcdef"):
        _check_code(Client({**here, "source": "0123456789abcdef"}), "tcp://h:8786")
    _check_code(Client({**here, "git_describe": "abc1234-dirty"}), "tcp://h:8786")

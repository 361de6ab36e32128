"""Sweeps: idempotent reruns, kill -9 and resume, executor equivalence, provenance, summary."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from studies.sweep import (
    COLUMNS,
    ResultStore,
    read_provenance,
    read_results,
    resolve_study,
    run_study,
    summarize,
)
from studies.sweep import run as run_mod
from studies.sweep.tasks import expand_tasks, run_task_safe
from toolkit.errors import ConfigError
from toolkit.metrics import TIMING_FIELDS


def _study(out: Path, **kw):
    raw = {
        "name": "t",
        "planners": ["tapf"],
        "variants": [{"name": "k10", "planner": "tapf", "planner_params": {"k_rep": 10.0}}],
        "scenarios": ["paper-s4", "paper-s5-noisy"],
        "seeds": 2,
        "baseline": "tapf",
    }
    raw.update(kw)
    return resolve_study(raw, source="test", out=str(out))


def _strip(rows):
    """Rows without timings; NaN (what a parquet round trip gives for None) as None, so that
    equal rows compare equal."""
    return [
        {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()}
        for r in ({k: v for k, v in r.items() if k not in TIMING_FIELDS} for r in rows)
    ]


def test_run_writes_one_row_per_episode_with_provenance(tmp_path: Path):
    out = tmp_path / "r.parquet"
    res = run_study(_study(out), quiet=True)
    assert res.total == res.ran == 8 and res.skipped == 0 and res.complete
    df = read_results(out)
    assert list(df.columns) == list(COLUMNS)
    assert len(df) == 8 and df["task_key"].is_unique
    assert set(df["variant"]) == {"tapf", "k10"}
    assert sorted(df["seed"].unique()) == [0, 1]
    assert not (tmp_path / "r.parquet.journal.jsonl").exists()
    prov = read_provenance(out)
    assert prov["study"]["name"] == "t" and prov["study"]["seeds"] == [0, 1]
    assert prov["seeds"] == [0, 1] and prov["seed_entropy"] is None
    assert prov["environment"]["code"]["auvoa"]
    assert "git_describe" in prov["environment"]["code"]
    assert len(prov["environment"]["code"]["source"]) == 16
    assert "numpy" in prov["environment"]["packages"]
    assert prov["complete"] and prov["rows"] == 8
    assert prov["study"]["variants"][1]["planner_params"]["k_rep"] == 10.0
    assert prov["runs"][-1]["ran"] == 8


def test_rerun_skips_finished_tasks_and_extends_a_grown_study(tmp_path: Path):
    out = tmp_path / "r.parquet"
    first = run_study(_study(out), quiet=True)
    before = out.read_bytes()
    again = run_study(_study(out), quiet=True)
    assert again.ran == 0 and again.skipped == 8
    assert out.read_bytes() == before  # nothing to do: the file is untouched
    assert again.rows == first.rows
    grown = run_study(_study(out, seeds=3), quiet=True)
    assert grown.ran == 4 and grown.skipped == 8 and len(read_results(out)) == 12
    assert len(read_provenance(out)["runs"]) == 2


def test_rows_of_other_studies_are_kept_unless_pruned(tmp_path: Path):
    out = tmp_path / "r.parquet"
    run_study(_study(out), quiet=True)
    smaller = _study(out, variants=[])
    with pytest.raises(ConfigError, match="4 rows of tasks not in this study"):
        run_study(smaller, quiet=True)
    assert len(read_results(out)) == 8
    pruned = run_study(smaller, quiet=True, prune=True)
    assert pruned.ran == 0 and len(read_results(out)) == 4


def test_executors_give_identical_rows(tmp_path: Path):
    rows = {}
    for ex in ("serial", "process", "dask"):
        res = run_study(_study(tmp_path / f"{ex}.parquet"), executor=ex, workers=2, quiet=True)
        assert res.complete
        rows[ex] = _strip(read_results(tmp_path / f"{ex}.parquet").to_dict("records"))
    assert rows["serial"] == rows["process"] == rows["dask"]
    # Noise makes the seeds matter: the two noisy episodes of a variant differ.
    noisy = [r for r in rows["serial"] if r["scenario"] == "paper-s5-noisy"]
    assert noisy[0]["path_length_m"] != noisy[1]["path_length_m"]


KILL_SCRIPT = """
import sys
from studies.sweep import resolve_study, run_study
raw = {"name": "kill", "planners": ["tapf"], "scenarios": ["paper-s4", "paper-s5", "paper-s5-noisy"],
       "seeds": 8}
run_study(resolve_study(raw, source="kill", out=sys.argv[1]), executor=sys.argv[2], workers=2,
          quiet=True)
"""


def _journal_lines(path: Path) -> int:
    return path.read_bytes().count(b"\n") if path.exists() else 0


@pytest.mark.parametrize("executor", ["serial", "process"])
def test_kill_9_mid_sweep_loses_nothing_and_rerun_fills_the_gap(tmp_path: Path, executor: str):
    out = tmp_path / "k.parquet"
    journal = tmp_path / "k.parquet.journal.jsonl"
    proc = subprocess.Popen(
        [sys.executable, "-c", KILL_SCRIPT, str(out), executor], start_new_session=True
    )
    try:
        deadline = time.monotonic() + 60
        while _journal_lines(journal) < 3:
            assert proc.poll() is None, "the sweep ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its worker processes
    finally:
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    durable = ResultStore(out).load()
    k = len(durable.rows)
    assert 3 <= k < 24
    study = resolve_study(
        {
            "name": "kill",
            "planners": ["tapf"],
            "scenarios": ["paper-s4", "paper-s5", "paper-s5-noisy"],
            "seeds": 8,
        },
        source="kill",
        out=str(out),
    )
    res = run_study(study, quiet=True)
    assert res.skipped == k and res.ran == 24 - k
    df = read_results(out)
    assert len(df) == 24 and df["task_key"].is_unique
    assert set(df["task_key"]) == {t.task_key for t in expand_tasks(study)}
    # The rows finished before the kill were kept, not recomputed.
    kept = df.set_index("task_key")
    for key, row in durable.rows.items():
        assert kept.loc[key, "path_length_m"] == row["path_length_m"]
        assert kept.loc[key, "step_time_ms_max"] == row["step_time_ms_max"]
    assert not journal.exists()


def test_torn_journal_tail_is_dropped_and_appends_stay_readable(tmp_path: Path):
    store = ResultStore(tmp_path / "r.parquet")
    with store.locked():
        store.append("a", row={"task_key": "a", "x": 1})
        store.close_journal()
        with store.journal.open("ab") as fh:
            fh.write(b'{"v":1,"key":"b","row":{"task_')  # a crash mid-line
        loaded = store.load()
        assert set(loaded.rows) == {"a"} and loaded.torn_lines == 1
        store.append("c", error="boom")
        store.append("d", row={"task_key": "d"})
        loaded = store.load()
    assert set(loaded.rows) == {"a", "d"} and loaded.errors == {"c": "boom"}
    assert loaded.torn_lines == 0


def test_journal_rows_are_flushed_at_once_and_fsynced_in_groups(tmp_path: Path, monkeypatch):
    from studies.sweep import store as store_mod

    synced: list[int] = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), real(fd))[1])
    clock = [100.0]
    monkeypatch.setattr(store_mod.time, "monotonic", lambda: clock[0])
    store = ResultStore(tmp_path / "r.parquet")
    with store.locked():
        store.append("a", row={"task_key": "a"})
        after_first = len(synced)
        for k in "bcd":  # within the interval: written and flushed, not yet fsynced
            store.append(k, row={"task_key": k})
        assert len(synced) == after_first
        # Another reader (a rerun after a kill -9) sees every row already.
        assert set(ResultStore(tmp_path / "r.parquet").load().rows) == set("abcd")
        clock[0] += store_mod.FSYNC_INTERVAL_S
        store.append("e", row={"task_key": "e"})
        assert len(synced) == after_first + 1
        store.append("f", row={"task_key": "f"})
        n = len(synced)
        store.close_journal()  # the rows still waiting are fsynced when it closes
        assert len(synced) == n + 1
    assert after_first >= 1


def test_a_second_sweep_on_the_same_file_is_refused(tmp_path: Path):
    store = ResultStore(tmp_path / "r.parquet")
    with store.locked(), pytest.raises(ConfigError, match="in use by another running sweep"):
        run_study(_study(tmp_path / "r.parquet"), quiet=True)


def test_failed_episodes_are_recorded_and_retried(tmp_path: Path, monkeypatch):
    out = tmp_path / "r.parquet"
    study = _study(out)
    bad = expand_tasks(study)[3].task_key
    real = run_mod.iter_results

    def flaky(tasks, **kw):
        for key, row, err in real(tasks, **kw):
            yield (key, None, "RuntimeError: solver exploded") if key == bad else (key, row, err)

    monkeypatch.setattr(run_mod, "iter_results", flaky)
    res = run_study(study, quiet=True)
    assert res.errors == {bad: "RuntimeError: solver exploded"} and len(res.rows) == 7
    assert not read_provenance(out)["complete"]
    monkeypatch.setattr(run_mod, "iter_results", real)
    res = run_study(study, quiet=True)
    assert res.ran == 1 and res.complete and not res.errors


def test_run_task_safe_reports_errors_instead_of_raising(tmp_path: Path):
    task = expand_tasks(_study(tmp_path / "r.parquet"))[0]
    import dataclasses

    broken = dataclasses.replace(task, scenario_overrides={"dt": -1.0})
    key, row, err = run_task_safe(broken)
    assert key == task.task_key and row is None and err and err.startswith("ConfigError")


def test_summary_pairs_by_scenario_and_seed():
    def row(variant, scenario, seed, success, tt, yaw, clear):
        return {
            "variant": variant,
            "planner": "p",
            "solver": None,
            "scenario": scenario,
            "seed": seed,
            "success": success,
            "collision": not success,
            "deadlock": False,
            "tracking_time_s": tt,
            "max_yaw_rate_radps": yaw,
            "min_clearance_m": clear,
        }

    rows = [
        row("base", "s", 0, True, 10.0, 1.0, 0.5),
        row("base", "s", 1, False, None, 2.0, -0.1),
        row("base", "u", 0, True, 20.0, 1.0, 1.0),
        row("new", "s", 1, True, 12.0, 1.5, 0.4),  # paired with base s/1
        row("new", "s", 0, True, 8.0, 0.5, 0.7),  # paired with base s/0
        row("new", "v", 0, True, 1.0, 0.1, 9.0),  # no partner
    ]
    s = summarize(rows, variant_order=["base", "new"], baseline="base")
    base, new = s["variants"]
    assert new["n"] == 3 and new["success"]["k"] == 3
    assert base["n"] == 3 and base["success"]["k"] == 2
    assert base["tracking_time_s"]["mean"] == pytest.approx(15.0)
    assert base["tracking_time_s"]["n"] == 2
    (d,) = s["paired"]
    assert d["pairs"] == 2
    assert d["success"]["mean"] == pytest.approx(0.5)  # (1 - 0) and (1 - 1)
    assert d["tracking_time_s"]["n"] == 1 and d["tracking_time_s"]["mean"] == pytest.approx(-2.0)
    assert d["max_yaw_rate_radps"]["mean"] == pytest.approx(((1.5 - 2.0) + (0.5 - 1.0)) / 2)
    assert d["min_clearance_m"]["mean"] == pytest.approx(((0.4 + 0.1) + (0.7 - 0.5)) / 2)
    lo, hi = d["min_clearance_m"]["lo"], d["min_clearance_m"]["hi"]
    assert lo < d["min_clearance_m"]["mean"] < hi and math.isfinite(hi)
    json.dumps(s, allow_nan=False)


def test_family_cases_run_as_scenarios(tmp_path: Path):
    study = resolve_study(
        {"planners": ["tapf"], "scenarios": [{"family": "overtaking", "count": 1, "seed": 0}]},
        source="test",
        out=str(tmp_path / "f.parquet"),
    )
    (row,) = run_study(study, quiet=True).rows
    assert row["scenario"] == row["scenario_id"] == "family:overtaking/seed=0/index=0"
    assert row["steps"] > 0


def test_smoke_study_pairs_tapf_and_scd_sapf(tmp_path: Path):
    from importlib import resources

    from studies.sweep import load_study

    path = Path(str(resources.files("studies") / "configs" / "smoke.toml"))
    study = load_study(path, out=str(tmp_path / "smoke.parquet"))
    res = run_study(study, quiet=True)
    assert res.complete and res.total == 4
    s = summarize(res.rows, variant_order=[v.name for v in study.variants], baseline="tapf")
    (d,) = s["paired"]
    assert d["variant"] == "scd-sapf+sa" and d["pairs"] == 2
    assert {r["solver"] for r in res.rows} == {None, "sa"}


def test_dask_executor_uses_a_given_scheduler(tmp_path: Path):
    from dask.distributed import LocalCluster

    with LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        study = _study(tmp_path / "d.parquet", variants=[], scenarios=["paper-s5"])
        res = run_study(study, executor="dask", scheduler=cluster.scheduler_address, quiet=True)
    assert res.complete and res.ran == 2
    assert read_provenance(tmp_path / "d.parquet")["runs"][-1]["scheduler"].startswith("inproc")


def test_unreachable_scheduler_is_a_config_error(tmp_path: Path, monkeypatch):
    from studies.sweep import executors

    monkeypatch.setattr(executors, "CONNECT_TIMEOUT_S", 1.0)
    study = _study(tmp_path / "d.parquet", variants=[], scenarios=["paper-s5"], seeds=1)
    with pytest.raises(ConfigError, match="cannot connect"):
        run_study(study, executor="dask", scheduler="tcp://127.0.0.1:9", quiet=True)


def test_the_source_hash_follows_the_code_not_the_docs_or_git(tmp_path: Path):
    # The code's identity in provenance, cache keys and pages: every .py file of the source
    # packages, by path and bytes; a docs file or a commit changes nothing.
    from studies.sweep.provenance import source_hash

    assert source_hash(tmp_path) is None
    (tmp_path / "toolkit").mkdir()
    (tmp_path / "toolkit" / "a.py").write_text("x = 1\n")
    (tmp_path / "docs").mkdir()
    h = source_hash(tmp_path)
    assert h is not None and len(h) == 16
    (tmp_path / "docs" / "page.md").write_text("regenerated\n")
    (tmp_path / "toolkit" / "notes.txt").write_text("not source\n")
    assert source_hash(tmp_path) == h
    (tmp_path / "toolkit" / "a.py").write_text("x = 2\n")
    assert source_hash(tmp_path) != h
    (tmp_path / "toolkit" / "a.py").write_text("x = 1\n")
    assert source_hash(tmp_path) == h
    (tmp_path / "toolkit" / "a.py").rename(tmp_path / "toolkit" / "b.py")  # a moved file
    assert source_hash(tmp_path) != h


def test_pages_name_the_code_by_its_source_hash():
    from studies.sweep.provenance import code_label

    env = {"auvoa": "0.1.0", "git_describe": "abc1234-dirty", "source": "0123456789abcdef"}
    assert code_label({"environment": {"code": env}}) == "auvoa 0.1.0, source 0123456789abcdef"
    old = {k: v for k, v in env.items() if k != "source"}  # a file from before the hash
    assert code_label({"environment": {"code": old}}) == "abc1234-dirty"
    assert code_label({}) == "unknown"


def test_throughput_breakdown_parts_add_up_to_the_episode():
    from studies.bench.throughput import _breakdown

    b = _breakdown(4)
    parts = {k: v for k, v in b.items() if k not in ("episode", "episodes")}
    assert b["episodes"] == 4
    assert all(v >= 0 for v in parts.values()), parts
    assert sum(parts.values()) == pytest.approx(b["episode"], rel=1e-9)
    assert parts["planner_solve"] > 0 and parts["tracking"] > 0 and parts["planner_scd"] > 0


@pytest.mark.slow
def test_throughput_benchmark_reports_the_contract_fields():
    from studies.bench.throughput import BASELINES, bench_throughput

    r = bench_throughput(True)
    for k in ("ours_ms", "peer", "peer_ms", "speedup", "target", "projected_10000_episodes_s"):
        assert r[k] is not None
    assert r["episodes_per_s_serial"] > 0 and r["episodes_per_s_process"] > 0
    assert r["projected_10000_episodes_s"] > r["episodes"] * r["ours_ms"] / 1e3
    assert set(r["planners"]) == set(BASELINES)


def test_executor_benchmark_warms_both_executors_before_timing():
    """sweep-process-vs-serial: the process executor's one-off start (forkserver and its
    imports) is a warm-up of its own, reported, and not part of the timed runs (the serial
    side's imports are warmed alike)."""
    from studies.bench.studies import bench_sweep

    r = bench_sweep(True)
    assert r["process_warmup_episodes"] == 4
    assert r["process_warmup_cpu_s"] is None or r["process_warmup_cpu_s"] > 0
    assert r["episodes"] == 20 and r["runs_each"] == 1 and r["speedup"] > 0
    assert r["cpu_overhead"] is None or r["cpu_overhead"] > 0


def test_workers_take_the_parents_derived_speeds_instead_of_searching_again(
    tmp_path: Path, monkeypatch
):
    """The primary reading's AUV speed of paper-s4 comes from a Brent search over TAPF episodes
    (~0.5 CPU-s): a pool worker seeded with the parent's :func:`warm_state` runs its tasks
    without searching, and gets the parent's rows."""
    from studies.reproduce import readings
    from studies.sweep.executors import _worker_start
    from studies.sweep.tasks import run_task, warm_state

    tasks = expand_tasks(_study(tmp_path / "w.parquet"))
    assert {t.reading for t in tasks} == {"primary"}
    warm = warm_state(tasks)
    assert any(s == "paper-s4" for s, _ in warm["derived_speeds"])
    rows = [run_task(t) for t in tasks]
    # A fresh worker: nothing derived yet, and a search would fail the test.
    monkeypatch.setattr(readings, "_DERIVED", {})

    def no_search(*_a, **_k):
        raise AssertionError("derived_speed searched again in the worker")

    monkeypatch.setattr(readings, "_derived_speed", no_search)
    monkeypatch.setattr("studies.lifeline.worker_init", lambda *_a: None)
    _worker_start(os.getpid(), warm)
    assert _strip([run_task(t) for t in tasks]) == _strip(rows)
    assert warm_state([t for t in tasks if t.reading == "none"]) == {}


def test_the_parent_prepares_the_end_of_the_run_while_the_workers_run(tmp_path: Path):
    """``idle`` runs once, in this process, while results are still to come (the summary's and
    the consolidation's imports overlap the episodes instead of following them)."""
    from studies.sweep.executors import iter_results

    tasks = expand_tasks(_study(tmp_path / "i.parquet"))
    for executor in ("serial", "process"):
        seen: list[str] = []
        calls: list[int] = []

        def idle(calls=calls, seen=seen):
            calls.append(len(seen))

        for key, row, err in iter_results(tasks, executor=executor, workers=1, idle=idle):
            assert err is None and row is not None
            seen.append(key)
        assert sorted(seen) == sorted(t.task_key for t in tasks)
        if executor == "serial":
            assert calls == []  # nothing to overlap with
        else:
            assert len(calls) == 1 and calls[0] < len(tasks)


def test_pool_benchmarks_run_in_their_own_interpreter(monkeypatch):
    """auvoa bench runs the benchmarks that start a process pool in a fresh interpreter (each
    gets the forkserver its own command would); the result comes back whole, and a benchmark
    that fails there is an error naming it."""
    from studies.bench import runner

    assert {"sweep-process-vs-serial", "sweep-throughput"} <= runner.ISOLATED
    r = runner.run_isolated("fuzzy", True)  # a real benchmark, run in a child interpreter
    assert r["ours_ms"] > 0 and r["peer"] and r["speedup"] > 0
    with pytest.raises(RuntimeError, match="bench no-such-benchmark: its process exited"):
        runner.run_isolated("no-such-benchmark", True)
    sent: list[str] = []
    monkeypatch.setattr(runner, "ISOLATED", frozenset({"fuzzy"}))
    monkeypatch.setattr(runner, "run_isolated", lambda key, quick: sent.append(key) or dict(r))
    out = runner.run(quick=True, only=["fuzzy", "kalman"])
    assert sent == ["fuzzy"] and set(out) == {"fuzzy", "kalman"}  # kalman ran here

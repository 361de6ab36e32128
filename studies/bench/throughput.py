"""Episode throughput of a study: episodes per second, and where an episode's time goes.

* ``sweep-throughput``: SCD-SAPF + SA on the encounter families of the issue's study
  (head-on, crossing-starboard, multi, overtaking; 25 encounters each, one seed: 100 episodes;
  quick: 2 each), run by :func:`studies.sweep.run.run_study` exactly as ``auvoa compare``
  runs them (results journaled, Parquet consolidation, the process pool started), alternating
  serial, process, process, serial (quick: serial, process), each into a fresh store; a serial
  run starts with this process's compiled-cost caches emptied, as cold as a worker. The
  encounters are fresh: each pair of runs draws its own (family seeds 1, 2, ...; the warm-up
  episode is from seed 0), so a run meets encounters no earlier run of the benchmark met, as a
  10,000-episode study does, and the order (serial first in the first pair, process first in
  the second) gives both executors the first meeting equally often.
  ``ours_ms`` is the process executor's wall time per episode, the peer the serial
  executor's; ``speedup = serial / process`` (target 1.8 on two workers). Beside it:

  - ``episodes_per_s_serial`` / ``episodes_per_s_process``, and the CPU milliseconds per
    episode of both (worker processes included) with their ratio ``cpu_overhead``;
  - ``projected_10000_episodes_s``: the wall time of a 10,000-episode SCD-SAPF study with the
    process executor on this machine: the measured run (pool start and tail included) plus the
    remaining episodes at the rate rows reached the journal (first to last row), against
    ``projected_target_s = 600``;
  - ``planners``: episodes per second serial and process for each baseline planner (TAPF, VO,
    DWA, SB-MPC) on the same families (5 encounters each, one seed; quick: 1);
  - ``breakdown_ms``: where an SCD-SAPF episode's time goes (milliseconds an episode, from an
    instrumented serial pass over 20 episodes; quick: 4): the planner step split into SCD
    (``detect``), problem build, the compiled cost's builds (graph, C source and kernel, once
    per structure in a process: ``planner_cost_build``), solve and the rest of the step; the tracker updates; the
    plant; the rest of the simulation loop (observations, rows, sub-samples); the metrics; the
    episode's set-up (scenario, planner, validation); and the store, from the serial runs: the
    journal appends per episode and the final Parquet consolidation per run.

* ``episode-kernels``: the CPU milliseconds of an SCD-SAPF family episode (20 episodes of the
  breakdown's seed; quick: 4) with the planner step's compiled per-step kernels (the IMM,
  :mod:`toolkit.tracking._imm_kernel`; the fuzzy lambda and Eq. 15,
  :mod:`toolkit.tracking._igauss_kernel`; the SCD arithmetic, :mod:`toolkit.collision._scd_kernel`)
  against the same episodes with their numpy paths, alternated four times (quick: twice);
  ``speedup`` = numpy / compiled. The reason those kernels exist.

On a machine shared with other work the wall-clock figures say how much of the machine the
study got; the CPU figures what it cost. ``load_1min_before`` / ``_after`` are the machine's
1-minute load average around the benchmark (2 = both cores busy on a 2-core machine).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from studies.bench.studies import cpu_seconds

FAMILIES = ("head-on", "crossing-starboard", "multi", "overtaking")
BASELINES = ("tapf", "vo", "dwa", "sbmpc")
SPEEDUP_TARGET = 1.8
PROJECTED_EPISODES = 10_000
PROJECTED_TARGET_S = 600.0
#: Family seed of the breakdown's encounters (after the runs' 1, 2: fresh ones too).
BREAKDOWN_SEED = 3


def _study(out: Path, planner: str, count: int, seed: int = 0) -> Any:
    from studies.sweep.config import resolve_study

    raw = {
        "name": "bench-throughput",
        "planners": [planner],
        "scenarios": [f"family:{f}/count={count}/seed={seed}" for f in FAMILIES],
        "seeds": 1,
    }
    return resolve_study(raw, source="bench", out=str(out))


@contextlib.contextmanager
def _patched(owner: Any, name: str, wrap: Callable[[Any], Any]) -> Iterator[None]:
    real = getattr(owner, name)
    setattr(owner, name, wrap(real))
    try:
        yield
    finally:
        setattr(owner, name, real)


def _timer(acc: dict[str, float], key: str) -> Callable[[Any], Any]:
    def wrap(fn: Any) -> Any:
        def timed(*a: Any, **k: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                acc[key] += time.perf_counter() - t0

        return timed

    return wrap


def _cold_caches() -> None:
    """Forget this process's compiled costs and kernels (the disk cache stays), so that a serial
    run starts as cold as the process executor's fresh workers and a fresh ``auvoa compare``:
    otherwise a serial run finds the kernels of the previous run's encounters in memory."""
    import solvers._compiled as kernels
    import toolkit.cost.compiled as costs

    costs.clear_cache()
    kernels.clear_cache()


def _run(study: Any, executor: str, workers: int | None) -> dict[str, Any]:
    """One ``run_study``: wall and CPU seconds, the times rows were journaled and the store's
    own time (journal appends, consolidation)."""
    from studies.sweep import store as store_mod
    from studies.sweep.run import run_study

    stamps: list[float] = []
    store_s: dict[str, float] = defaultdict(float)

    def stamped(fn: Any) -> Any:
        def append(self: Any, *a: Any, **k: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return fn(self, *a, **k)
            finally:
                t1 = time.perf_counter()
                store_s["append"] += t1 - t0
                stamps.append(t1)

        return append

    if executor == "serial":
        _cold_caches()
    with (
        _patched(store_mod.ResultStore, "append", stamped),
        _patched(store_mod.ResultStore, "consolidate", _timer(store_s, "consolidate")),
    ):
        c0, t0 = cpu_seconds(), time.perf_counter()
        res = run_study(study, executor=executor, workers=workers, quiet=True)
        wall = time.perf_counter() - t0
        time.sleep(0.2)  # let a forkserver reap its workers, so that their CPU time is counted
        c1 = cpu_seconds()
    if not (res.complete and res.ran == res.total):
        raise RuntimeError(f"bench sweep-throughput: {res.total - res.ran} episodes failed")
    return {
        "n": res.total,
        "wall": wall,
        "cpu": None if c0 is None or c1 is None else c1 - c0,
        "stream": (stamps[-1] - stamps[0]) / (len(stamps) - 1) if len(stamps) > 1 else wall,
        "store": dict(store_s),
    }


def _measure(
    d: Path, planner: str, count: int, order: tuple[str, ...], workers: int
) -> dict[str, Any]:
    from studies.sweep.tasks import expand_tasks, run_task

    run_task(expand_tasks(_study(d / f"{planner}-warm.parquet", planner, count))[0])
    runs: dict[str, list[dict[str, Any]]] = {"serial": [], "process": []}
    for i, ex in enumerate(order):
        # Fresh encounters for each pair of runs (module docstring).
        study = _study(d / f"{planner}-{i}-{ex}.parquet", planner, count, 1 + i // 2)
        runs[ex].append(_run(study, ex, workers if ex == "process" else None))
    out: dict[str, Any] = {}
    for ex, rs in runs.items():
        n = sum(r["n"] for r in rs)
        out[ex] = {
            "n_per_run": rs[0]["n"],
            "wall_s": sum(r["wall"] for r in rs) / len(rs),
            "ms": 1e3 * sum(r["wall"] for r in rs) / n,
            "cpu_ms": None
            if any(r["cpu"] is None for r in rs)
            else 1e3 * sum(r["cpu"] for r in rs) / n,
            "stream_s": sum(r["stream"] for r in rs) / len(rs),
            "append_ms": 1e3 * sum(r["store"].get("append", 0.0) for r in rs) / n,
            "consolidate_ms": 1e3 * sum(r["store"].get("consolidate", 0.0) for r in rs) / len(rs),
        }
    return out


def _breakdown(episodes: int) -> dict[str, float]:
    """Milliseconds an SCD-SAPF episode spends in each part (instrumented, serial)."""
    import solvers._compiled as kernels_mod
    import studies.factory as factory_mod
    import toolkit.planners.scd_sapf as scd_mod
    import toolkit.simulation as sim_mod
    from studies.sweep.tasks import expand_tasks, run_task
    from toolkit import plant as plant_mod
    from toolkit.tracking import bank as bank_mod
    from toolkit.tracking import imm_bank as imm_mod

    acc: dict[str, float] = defaultdict(float)
    count = max(1, episodes // len(FAMILIES))
    with tempfile.TemporaryDirectory(prefix="auvoa-bench-") as tmp:
        tasks = expand_tasks(_study(Path(tmp) / "b.parquet", "scd-sapf", count, BREAKDOWN_SEED))
    run_task(tasks[0])  # imports and kernels

    def timed_planner(make: Any) -> Any:
        def wrapped(*a: Any, **k: Any) -> Any:
            pl, *rest = make(*a, **k)
            real_plan, real_min = pl.plan, pl.minimizer

            def plan(obs: Any) -> Any:
                t0 = time.perf_counter()
                try:
                    return real_plan(obs)
                finally:
                    acc["planner_step"] += time.perf_counter() - t0

            def minimizer(*a2: Any, **k2: Any) -> Any:
                t0 = time.perf_counter()
                try:
                    return real_min(*a2, **k2)
                finally:
                    acc["planner_solve"] += time.perf_counter() - t0

            pl.plan = plan
            pl.minimizer = minimizer
            return (pl, *rest)

        return wrapped

    patches = [
        # studies.spec.run builds through studies.factory and runs toolkit.simulation's loop,
        # both looked up at call time.
        (factory_mod, "make_planner", timed_planner),
        (sim_mod, "run_episode", _timer(acc, "run_episode")),
        (kernels_mod, "_build", _timer(acc, "planner_cost_build")),
        (scd_mod, "detect", _timer(acc, "planner_scd")),
        (scd_mod, "build_problem", _timer(acc, "planner_problem")),
        (sim_mod, "compute_metrics", _timer(acc, "metrics")),
        (plant_mod.Eq1Plant, "advance", _timer(acc, "plant")),
        (plant_mod.Eq2Plant, "advance", _timer(acc, "plant")),
        (bank_mod._KalmanBank, "step", _timer(acc, "tracking")),
        (bank_mod._RawBank, "step", _timer(acc, "tracking")),
        (imm_mod.IMMBank, "step", _timer(acc, "tracking")),
    ]
    with contextlib.ExitStack() as stack:
        for owner, name, wrap in patches:
            stack.enter_context(_patched(owner, name, wrap))
        t0 = time.perf_counter()
        for t in tasks:
            run_task(t)
        total = time.perf_counter() - t0
    n = len(tasks)
    step = acc["planner_step"]
    parts = {
        "planner_scd": acc["planner_scd"],
        "planner_problem": acc["planner_problem"],
        "planner_cost_build": acc["planner_cost_build"],
        "planner_solve": acc["planner_solve"] - acc["planner_cost_build"],
        "planner_other": step - acc["planner_scd"] - acc["planner_problem"] - acc["planner_solve"],
        "tracking": acc["tracking"],
        "plant": acc["plant"],
        "metrics": acc["metrics"],
        "simulation_other": acc["run_episode"]
        - step
        - acc["tracking"]
        - acc["plant"]
        - acc["metrics"],
        "setup": total - acc["run_episode"],
    }
    out = {k: 1e3 * v / n for k, v in parts.items()}
    out["episode"] = 1e3 * total / n
    out["episodes"] = n
    return out


def bench_throughput(quick: bool) -> dict[str, Any]:
    """Episodes per second of SCD-SAPF and the baselines, serial and in processes, the
    projected 10,000-episode study and where an episode's time goes."""
    from studies.sweep.executors import default_workers

    workers = default_workers()
    load_before = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    count = 2 if quick else 25
    base_count = 1 if quick else 5
    order = ("serial", "process") if quick else ("serial", "process", "process", "serial")
    with tempfile.TemporaryDirectory(prefix="auvoa-bench-") as tmp:
        d = Path(tmp)
        ours = _measure(d, "scd-sapf", count, order, workers)
        planners = {}
        for p in BASELINES:
            m = _measure(d, p, base_count, ("serial", "process"), workers)
            planners[p] = {
                "episodes": m["serial"]["n_per_run"],
                "episodes_per_s_serial": 1e3 / m["serial"]["ms"],
                "episodes_per_s_process": 1e3 / m["process"]["ms"],
                "cpu_ms_serial": m["serial"]["cpu_ms"],
            }
    breakdown = _breakdown(4 if quick else 20)
    load_after = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    s, p = ours["serial"], ours["process"]
    n = p["n_per_run"]
    projected = p["wall_s"] + (PROJECTED_EPISODES - n) * p["stream_s"]
    out: dict[str, Any] = {
        "ours_ms": p["ms"],
        "peer": "serial executor (the same SCD-SAPF study)",
        "peer_ms": s["ms"],
        "speedup": s["ms"] / p["ms"],
        "target": SPEEDUP_TARGET,
        "planner": "scd-sapf",
        "solver": "sa",
        "families": list(FAMILIES),
        "episodes": n,
        "workers": workers,
        "runs_each": len(order) // 2,
        "family_seeds": sorted({1 + i // 2 for i in range(len(order))}),
        "episodes_per_s_serial": 1e3 / s["ms"],
        "episodes_per_s_process": 1e3 / p["ms"],
        "projected_10000_episodes_s": projected,
        "projected_target_s": PROJECTED_TARGET_S,
        "store_append_ms_per_episode": s["append_ms"],
        "store_consolidate_ms_per_run": s["consolidate_ms"],
        "planners": planners,
        "breakdown_ms": breakdown,
        # The machine's 1-minute load average before and after: other programs' share of it.
        "load_1min_before": load_before,
        "load_1min_after": load_after,
    }
    if s["cpu_ms"] is not None and p["cpu_ms"] is not None:
        out["cpu_serial_ms"] = s["cpu_ms"]
        out["cpu_process_ms"] = p["cpu_ms"]
        out["cpu_overhead"] = p["cpu_ms"] / s["cpu_ms"]
    return out


@contextlib.contextmanager
def _numpy_step_path() -> Iterator[None]:
    """The planner step's per-step work on its numpy path: the compiled IMM, the compiled
    fuzzy lambda with Eq. (15) and the compiled SCD arithmetic all switched off."""
    from toolkit.collision import _scd_kernel
    from toolkit.tracking import imm_bank

    with (
        _patched(imm_bank, "imm_kernel", lambda real: lambda *a, **k: None),
        _patched(imm_bank, "igauss_kernel", lambda real: lambda *a, **k: None),
        _patched(_scd_kernel, "kernel", lambda real: lambda: None),
    ):
        yield


def bench_episode_kernels(quick: bool) -> dict[str, Any]:
    """CPU milliseconds of an SCD-SAPF family episode with the compiled per-step kernels
    (``ours``) and with their numpy paths (the peer), alternated on the same episodes."""
    import statistics

    from studies.sweep.tasks import expand_tasks, run_task
    from toolkit.collision import _scd_kernel
    from toolkit.tracking import _imm_kernel

    why = _imm_kernel.unavailable()
    if why or _scd_kernel.kernel() is None:
        return {"ours_ms": None, "peer": None, "peer_ms": None, "speedup": None,
                "target": None, "unavailable": why or "the SCD kernel does not build"}  # fmt: skip
    count = 1 if quick else 5  # encounters per family: 4 or 20 episodes
    with tempfile.TemporaryDirectory() as tmp:
        tasks = expand_tasks(_study(Path(tmp) / "b.parquet", "scd-sapf", count, BREAKDOWN_SEED))
    run_task(tasks[0])  # the compiled cost's kernels built once, off the clock
    with _numpy_step_path():
        run_task(tasks[0])
    ours, peer = [], []

    def cpu_ms() -> float:
        t0 = time.process_time()
        for t in tasks:
            run_task(t)
        return 1e3 * (time.process_time() - t0) / len(tasks)

    for rnd in range(2 if quick else 4):  # each path first in turn
        for compiled in (True, False) if rnd % 2 == 0 else (False, True):
            if compiled:
                ours.append(cpu_ms())
            else:
                with _numpy_step_path():
                    peer.append(cpu_ms())
    o, p = statistics.median(ours), statistics.median(peer)
    return {
        "ours_ms": o,
        "peer": "the same episodes with the IMM, fuzzy/Eq. 15 and SCD steps in numpy",
        "peer_ms": p,
        "speedup": p / o,
        "target": None,
        "episodes": len(tasks),
        "clock": "process CPU time",
        "ours_runs_ms": ours,
        "peer_runs_ms": peer,
    }


BENCHMARKS = {"sweep-throughput": bench_throughput, "episode-kernels": bench_episode_kernels}

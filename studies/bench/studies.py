"""Benchmarks of the study machinery: sweep throughput and Optuna's per-trial overhead.

* ``sweep-process-vs-serial``: one TAPF sweep (200 episodes; quick: 20) through the process
  executor and through the serial one, each into a fresh result store (journal ``fsync`` per
  episode and the final Parquet consolidation included; starting the worker processes
  included), alternating serial, process, process, serial. Both executors are warmed once
  before the timed runs, each with its own one-off start: this process runs one episode (its
  imports and caches), the process executor one 4-episode sweep (its forkserver starts and
  imports the episode code, as it does once per command); the latter's CPU seconds are
  ``process_warmup_cpu_s``. ``ours_ms`` is the process
  executor's wall time per episode, the peer is the serial executor; ``speedup = serial /
  process``, target 1.8 on two cores. ``cpu_*_ms`` are CPU milliseconds per episode (worker
  processes included) and ``cpu_overhead`` their ratio: the executor's extra work, which load
  from other programs does not change.
* ``tune-trial-overhead``: an SCD-SAPF + SA tuning run over the planner's default search space
  (SA temperatures and levels, fuzzy scales and the cost *weights*) on two paper scenarios
  (``paper-s4``, ``paper-s5``: two episodes per trial) with the default journal-file storage,
  in one process. ``ours_ms`` is the time per trial spent outside the objective (sampling,
  storage, heartbeat thread, bookkeeping) in the steady state (trials 2..n), the peer is the
  objective itself (the episodes); ``overhead_fraction = overhead / trial time``, target < 5 %
  (``speedup`` target 19 = 0.95 / 0.05). The once-per-run start (imports, storage, study,
  first build) is ``run_start_ms``. Beside it, the **builds per trial**: cost graphs built and C kernels
  loaded during each trial (``solvers.build_counts()``; where that counter is absent, the
  kernel libraries loaded, ``solvers.kernels``), so a trial that recompiles because its
  weights changed shows up as builds after the first trial.
* ``tune-trial-overhead.default-suite``: the same on ``auvoa tune``'s default suite
  (``paper``, eight episodes a trial), no target.
"""

from __future__ import annotations

import contextlib
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

SWEEP_TARGET = 1.8  # issue 28: >= 1.8 on two cores, with cpu_overhead <= 1.05
OVERHEAD_TARGET = 0.05


def _sweep_study(out: Path, seeds: int) -> Any:
    from studies.sweep.config import resolve_study

    raw = {
        "name": "bench",
        "planners": ["tapf"],
        "scenarios": ["paper-s4", "paper-s5", "paper-s5-noisy", "family:crossing-port"],
        "seeds": seeds,
    }
    return resolve_study(raw, source="bench", out=str(out))


def cpu_seconds() -> float | None:
    """CPU seconds (user + system) used so far by this process and its descendants: itself,
    its reaped children, and its living children with the children they reaped (a forkserver
    outlives its pool; its workers' time is in its ``cutime``). None without ``/proc``."""
    import os
    import resource

    proc = Path("/proc")
    if not (proc / "self" / "stat").exists():
        return None
    total = 0.0
    for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN):
        r = resource.getrusage(who)
        total += r.ru_utime + r.ru_stime
    tick = os.sysconf("SC_CLK_TCK")
    me = os.getpid()
    for stat in proc.glob("[0-9]*/stat"):
        try:
            text = stat.read_text()
        except OSError:
            continue  # ended meanwhile
        fields = text[text.rindex(")") + 2 :].split()
        if int(fields[1]) == me:  # ppid
            total += sum(int(f) for f in fields[11:15]) / tick  # utime stime cutime cstime
    return total


def _timed_run(study: Any, executor: str, workers: int | None) -> tuple[float, float | None, Any]:
    """Wall and CPU seconds of one ``run_study`` (the CPU of worker processes included)."""
    from studies.sweep.run import run_study

    c0, t0 = cpu_seconds(), time.perf_counter()
    res = run_study(study, executor=executor, workers=workers, quiet=True)
    wall = time.perf_counter() - t0
    time.sleep(0.2)  # let a forkserver reap its workers, so that their CPU time is counted
    c1 = cpu_seconds()
    return wall, (c1 - c0 if c0 is not None and c1 is not None else None), res


def bench_sweep(quick: bool) -> dict[str, Any]:
    """Process vs serial executor on the same TAPF sweep.

    Runs alternate serial, process, process, serial (quick: serial, process), each into a fresh
    store, so that a load that drifts during the benchmark weighs on both alike; ``speedup`` is
    total serial wall time over total process wall time. The CPU seconds of both (worker
    processes included) are reported too: on a machine shared with other work the wall-clock
    ratio says how much of the machine we got, ``cpu_overhead`` (process CPU / serial CPU, 1 =
    no extra work) what the executor costs.
    """
    from studies.sweep.executors import default_workers
    from studies.sweep.tasks import expand_tasks, run_task

    seeds = 5 if quick else 50
    workers = default_workers()
    order = ("serial", "process") if quick else ("serial", "process", "process", "serial")
    wall = {"serial": 0.0, "process": 0.0}
    cpu: dict[str, float | None] = {"serial": 0.0, "process": 0.0}
    with tempfile.TemporaryDirectory(prefix="auvoa-bench-") as tmp:
        d = Path(tmp)
        first = _sweep_study(d / "warm.parquet", seeds)
        n = len(expand_tasks(first))
        run_task(expand_tasks(first)[0])  # warm the serial process (imports, caches)
        # ... and the process executor alike: its forkserver starts and imports the episode
        # code once per command (it then serves every pool of the command), as this process
        # imported it once above. Both one-off starts stay out of the timed runs; the
        # executor's is reported (process_warmup_*).
        warm_study = _sweep_study(d / "warm-process.parquet", 1)
        _, warm_cpu, warm_res = _timed_run(warm_study, "process", workers)
        assert warm_res.complete
        for i, ex in enumerate(order):
            study = _sweep_study(d / f"{i}-{ex}.parquet", seeds)
            w, c, res = _timed_run(study, ex, workers if ex == "process" else None)
            assert res.complete and res.ran == n
            wall[ex] += w
            cpu[ex] = None if c is None or cpu[ex] is None else cpu[ex] + c
    runs = len(order) // 2
    out: dict[str, Any] = {
        "ours_ms": 1e3 * wall["process"] / (n * runs),
        "peer": "serial executor",
        "peer_ms": 1e3 * wall["serial"] / (n * runs),
        "speedup": wall["serial"] / wall["process"],
        "target": SWEEP_TARGET,
        "episodes": n,
        "workers": workers,
        "runs_each": runs,
    }
    out["process_warmup_episodes"] = warm_res.total
    out["process_warmup_cpu_s"] = warm_cpu
    if cpu["serial"] is not None and cpu["process"] is not None:
        out["cpu_serial_ms"] = 1e3 * cpu["serial"] / (n * runs)
        out["cpu_process_ms"] = 1e3 * cpu["process"] / (n * runs)
        out["cpu_overhead"] = cpu["process"] / cpu["serial"]
    return out


TUNE_SCENARIOS = ("paper-s4", "paper-s5")


def build_count() -> tuple[int, str]:
    """A monotone count of the compiled-cost builds of this process, and what it counts."""
    import solvers

    counts = getattr(solvers, "build_counts", None)
    if counts is not None:
        c = counts()
        return int(c.get("cost_graphs", 0)) + int(c.get("kernels_loaded", 0)), (
            "cost graphs built + C kernels loaded (solvers.build_counts)"
        )
    from solvers.kernels import kernel_info

    return kernel_info()["libraries_loaded"], "C kernel libraries loaded (solvers.kernels)"


@contextlib.contextmanager
def _builds_per_trial(out: list[int]) -> Iterator[None]:
    """Append the builds of every objective evaluation (one per trial) to ``out``."""
    from studies.tune import objective

    real = objective.evaluate

    def counted(cfg: Any, params: Any) -> Any:
        before = build_count()[0]
        try:
            return real(cfg, params)
        finally:
            out.append(build_count()[0] - before)

    objective.evaluate = counted  # work() looks it up at call time
    try:
        yield
    finally:
        objective.evaluate = real


def bench_tune_overhead(quick: bool, suite: Any = None) -> dict[str, Any]:
    """Optuna's per-trial overhead on an SCD-SAPF objective that tunes the cost weights, and
    the compiled-cost builds of each trial.

    The per-trial figures are the steady state: from the end of the first trial to the end of
    the last, each trial's time is its objective (``eval_s``) plus what lies outside it
    (sampling, storage, heartbeat thread, bookkeeping). What happens once per run (importing
    Optuna, opening the storage, creating the study, the first trial's cost build and the
    first import of the episode code) is ``run_start_ms``, reported beside it: it does not
    grow with the number of trials.

    Most of the steady trials are TPE's random start-up (its first ``n_startup_trials``, 10 by
    default); the trials after it sample with TPE's model, which costs more and grows with the
    study. Both phases are reported apart (``overhead_ms_random``, ``overhead_ms_tpe`` with
    ``tpe_trials``, and ``overhead_fraction_tpe``), from the same trials as the headline figure.
    """
    import inspect

    import optuna
    from optuna.trial import TrialState

    from studies.tune.config import load_tune
    from studies.tune.objective import trial_result
    from studies.tune.run import run_tune

    trials = 4 if quick else 12
    builds: list[int] = []
    with tempfile.TemporaryDirectory(prefix="auvoa-bench-") as tmp:
        cfg = load_tune(
            None,
            overrides={
                "planner": "scd-sapf",
                "solver": "sa",
                "suite": suite or {"scenarios": list(TUNE_SCENARIOS), "seeds": [0]},
                "trials": trials,
                "study": "bench",
                "storage": str(Path(tmp) / "bench.optuna.log"),
            },
        )
        tuned = [p.name for p in cfg.space]
        t0 = time.perf_counter()
        w0 = time.time()
        with _builds_per_trial(builds):
            res = run_tune(cfg, workers=1)
        wall = time.perf_counter() - t0
        done = sorted(
            res.study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)),
            key=lambda t: t.datetime_complete,
        )
    episodes = len(cfg.episodes)
    ends = [t.datetime_complete.timestamp() for t in done]
    evals = [float((trial_result(t) or {})["eval_s"]) for t in done]
    steady = len(done) - 1
    span = ends[-1] - ends[0]  # trials 2..n, wall clock
    objective = sum(evals[1:])
    overhead = (span - objective) / steady
    per_trial = span / steady
    startup = inspect.signature(optuna.samplers.TPESampler).parameters["n_startup_trials"].default
    # Each steady trial's own overhead: the time since the previous trial ended, less its
    # objective; split by phase at TPE's start-up count (trial numbers from 0).
    own = [
        (done[i].number, ends[i] - ends[i - 1] - evals[i], evals[i]) for i in range(1, len(done))
    ]
    rand = [o for n, o, _ in own if n < startup]
    tpe = [(o, e) for n, o, e in own if n >= startup]
    tpe_over = sum(o for o, _ in tpe) / len(tpe) if tpe else None
    tpe_trial = sum(o + e for o, e in tpe) / len(tpe) if tpe else None
    return {
        "ours_ms": 1e3 * overhead,
        "peer": f"objective (SCD-SAPF + SA, {episodes} episodes)",
        "peer_ms": 1e3 * objective / steady,
        "speedup": (objective / steady) / overhead if overhead > 0 else None,
        "target": round((1 - OVERHEAD_TARGET) / OVERHEAD_TARGET, 6),
        "overhead_fraction": overhead / per_trial,
        "overhead_target": OVERHEAD_TARGET,
        "trials": len(done),
        "steady_trials": steady,
        "trial_ms": 1e3 * per_trial,
        "tpe_startup_trials": startup,
        "overhead_ms_random": 1e3 * sum(rand) / len(rand) if rand else None,
        "overhead_ms_tpe": None if tpe_over is None else 1e3 * tpe_over,
        "tpe_trials": len(tpe),
        "overhead_fraction_tpe": None if tpe_over is None else tpe_over / tpe_trial,
        "run_start_ms": 1e3 * ((ends[0] - w0) - evals[0]),
        "run_wall_ms": 1e3 * wall,
        "tunes_weights": any(n.startswith("planner.cost.weights.") for n in tuned),
        "builds_per_trial": builds,
        "builds_after_first_trial": sum(builds[1:]),
        "builds_counted": build_count()[1],
    }


def bench_tune_overhead_default_suite(quick: bool) -> dict[str, Any]:
    """``tune-trial-overhead`` on the default suite of ``auvoa tune`` (``paper``: eight
    episodes a trial) instead of the two episodes of the headline benchmark: the same
    measurement, space, storage and trial count, with a trial of the size a tuning run has by
    default. No target: ``tune-trial-overhead`` carries the issue's (added in issue 28 after
    the headline fell short of it because the objective got faster; the headline and its
    verdict are unchanged)."""
    r = bench_tune_overhead(quick, suite="paper")
    r["target"] = None
    return r


BENCHMARKS = {
    "sweep-process-vs-serial": bench_sweep,
    "tune-trial-overhead": bench_tune_overhead,
    "tune-trial-overhead.default-suite": bench_tune_overhead_default_suite,
}

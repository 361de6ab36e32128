"""Benchmarks of the study machinery: sweep throughput and Optuna's per-trial overhead.

* ``sweep-process-vs-serial``: one TAPF sweep (200 episodes; quick: 20) through the process
  executor and through the serial one, each into a fresh result store (journal ``fsync`` per
  episode and the final Parquet consolidation included; spawning the worker processes
  included). ``ours_ms`` is the process executor's wall time per episode, the peer is the
  serial executor; ``speedup = serial / process``, target 1.7 on two cores.
* ``tune-trial-overhead``: a TAPF tuning run on the ``paper`` suite (8 episodes per trial)
  with the default journal-file storage. ``ours_ms`` is the time per trial spent outside the
  objective (sampling, storage, heartbeat thread, bookkeeping), the peer is the objective
  itself (the suite's episodes); ``overhead_fraction = overhead / trial time``, target < 5 %
  (``speedup`` target 19 = 0.95 / 0.05).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

SWEEP_TARGET = 1.7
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


def bench_sweep(quick: bool) -> dict[str, Any]:
    """Process vs serial executor on the same TAPF sweep."""
    from studies.sweep.executors import default_workers
    from studies.sweep.run import run_study
    from studies.sweep.tasks import expand_tasks, run_task

    seeds = 5 if quick else 50
    with tempfile.TemporaryDirectory(prefix="auvoa-bench-") as tmp:
        d = Path(tmp)
        serial_study = _sweep_study(d / "serial.parquet", seeds)
        n = len(expand_tasks(serial_study))
        run_task(expand_tasks(serial_study)[0])  # warm the serial process (imports, caches)
        t0 = time.perf_counter()
        res_s = run_study(serial_study, executor="serial", quiet=True)
        t_serial = time.perf_counter() - t0
        workers = default_workers()
        t0 = time.perf_counter()
        res_p = run_study(
            _sweep_study(d / "process.parquet", seeds),
            executor="process",
            workers=workers,
            quiet=True,
        )
        t_process = time.perf_counter() - t0
    assert res_s.complete and res_p.complete and res_s.ran == res_p.ran == n
    return {
        "ours_ms": 1e3 * t_process / n,
        "peer": "serial executor",
        "peer_ms": 1e3 * t_serial / n,
        "speedup": t_serial / t_process,
        "target": SWEEP_TARGET,
        "episodes": n,
        "workers": workers,
    }


def bench_tune_overhead(quick: bool) -> dict[str, Any]:
    """Optuna's per-trial overhead as a fraction of the trial time (journal-file storage)."""
    from optuna.trial import TrialState

    from studies.tune.config import load_tune
    from studies.tune.run import run_tune

    trials = 5 if quick else 20
    with tempfile.TemporaryDirectory(prefix="auvoa-bench-") as tmp:
        cfg = load_tune(
            None,
            overrides={
                "planner": "tapf",
                "suite": "paper",
                "trials": trials,
                "study": "bench",
                "storage": str(Path(tmp) / "bench.optuna.log"),
            },
        )
        t0 = time.perf_counter()
        res = run_tune(cfg, workers=1)
        wall = time.perf_counter() - t0
        done = res.study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
        objective = sum(float(t.user_attrs["eval_s"]) for t in done)
    per_trial = wall / len(done)
    overhead = (wall - objective) / len(done)
    return {
        "ours_ms": 1e3 * overhead,
        "peer": "objective (8 TAPF episodes)",
        "peer_ms": 1e3 * objective / len(done),
        "speedup": (objective / len(done)) / overhead if overhead > 0 else None,
        "target": round((1 - OVERHEAD_TARGET) / OVERHEAD_TARGET, 6),
        "overhead_fraction": overhead / per_trial,
        "overhead_target": OVERHEAD_TARGET,
        "trials": len(done),
        "trial_ms": 1e3 * per_trial,
    }


BENCHMARKS = {
    "sweep-process-vs-serial": bench_sweep,
    "tune-trial-overhead": bench_tune_overhead,
}

"""``auvoa bench``: every benchmark, ours beside the peer measured in the same run.

Each benchmark module exposes ``BENCHMARKS: dict[str, Callable[[bool], dict]]``; a benchmark
takes ``quick`` and returns at least ``{"ours_ms", "peer", "peer_ms", "speedup", "target"}``
(``speedup = peer_ms / ours_ms``; peer fields and target ``None`` where there is no peer), plus
optional extra fields (requirements in absolute terms, costs reached, ...). Timings are medians
after warm-up (:func:`studies.bench._timing.median_ms`). The machine is shared and noisy:
compare ratios, not absolute times.
"""

from __future__ import annotations

import importlib
import math
import platform
from collections.abc import Callable
from typing import Any

#: Modules contributing benchmarks, in report order.
MODULES = (
    "studies.bench.tracking",
    "studies.bench.planner",
    "studies.bench.planners",
    "studies.bench.cost",
    "studies.bench.solvers",
    "studies.bench.optimisers",
    "studies.bench.studies",
    "studies.bench.throughput",
    "studies.bench.plant",
    "studies.bench.nmpc",
)

REQUIRED = ("ours_ms", "peer", "peer_ms", "speedup", "target")

#: Benchmarks that start a process pool. Each runs in a fresh interpreter, as the command it
#: stands for would: a forkserver keeps the preload list it was started with, so a pool of a
#: later benchmark in the same process (SCD-SAPF with its solvers, after a TAPF sweep) would
#: have every worker import what its own command's server imports once, and the CPU figures
#: would measure the order of the benchmarks rather than the executor.
ISOLATED = frozenset({"sweep-process-vs-serial", "sweep-throughput"})
#: Marks the isolated benchmark's result line on its stdout.
_RESULT = "auvoa-bench-result: "


def _child(key: str, quick: bool) -> None:
    """Entry of an isolated benchmark's interpreter: its result as JSON on stdout."""
    import json
    import os
    import sys

    from studies.lifeline import worker_init

    worker_init(os.getppid())  # dies with auvoa bench; Ctrl-C is the parent's to answer
    result = collect()[key](quick)
    sys.stdout.flush()  # anything a library printed stays before the result's line
    sys.stdout.write("\n" + _RESULT + json.dumps(result, allow_nan=False, default=float) + "\n")


def run_isolated(key: str, quick: bool) -> dict[str, Any]:
    """Benchmark ``key`` run by :func:`_child` in a fresh interpreter; its result."""
    import json
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from studies.bench.runner import _child\n"
        "_child(sys.argv[1], sys.argv[2] == '1')"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, key, "1" if quick else "0"],
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["(no message)"])[-1]
        raise RuntimeError(f"bench {key}: its process exited with status {proc.returncode}: {last}")
    line = proc.stdout.rpartition("\n" + _RESULT)[2]
    return dict(json.loads(line))


def collect() -> dict[str, Callable[[bool], dict[str, Any]]]:
    """All registered benchmarks by name (modules that are absent are skipped)."""
    out: dict[str, Callable[[bool], dict[str, Any]]] = {}
    for name in MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue
            raise
        for key, fn in getattr(mod, "BENCHMARKS", {}).items():
            if key in out:
                raise ValueError(f"bench: benchmark name {key!r} registered twice")
            out[key] = fn
    return out


def run(*, quick: bool, only: list[str] | None = None) -> dict[str, dict[str, Any]]:
    benches = collect()
    if only:
        unknown = [o for o in only if not any(k == o or k.startswith(o) for k in benches)]
        if unknown:
            from toolkit.errors import ConfigError

            raise ConfigError(
                "--only", "only", unknown[0], f"unknown benchmark (known: {', '.join(benches)})"
            )
        benches = {k: v for k, v in benches.items() if any(k == o or k.startswith(o) for o in only)}
    results: dict[str, dict[str, Any]] = {}
    for key, fn in benches.items():
        r = run_isolated(key, quick) if key in ISOLATED else dict(fn(quick))
        for f in REQUIRED:
            r.setdefault(f, None)
        if r["target"] is not None and not isinstance(r["target"], int | float):
            raise TypeError(f"bench {key}: target must be a number or None, got {r['target']!r}")
        if r["peer_ms"] and r["ours_ms"]:
            r["speedup"] = r["peer_ms"] / r["ours_ms"]
        results[key] = r
    return results


def machine() -> dict[str, Any]:
    import os

    import numpy as np

    return {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
        "processor": platform.processor() or platform.machine(),
        "numpy": np.__version__,
    }


def format_table(results: dict[str, dict[str, Any]]) -> str:
    def f(v: Any, spec: str) -> str:
        if v is None or (isinstance(v, float) and not math.isfinite(v)):
            return "-"
        return format(v, spec)

    lines = [
        f"{'benchmark':28s} {'ours ms':>10s} {'peer ms':>10s} {'speedup':>9s} {'target':>7s}  peer"
    ]
    for k, r in results.items():
        ok = ""
        if r["target"] is not None and r["speedup"] is not None:
            ok = "  ok" if r["speedup"] >= r["target"] else "  BELOW TARGET"
        lines.append(
            f"{k:28s} {f(r['ours_ms'], '10.4f')} {f(r['peer_ms'], '10.4f')} "
            f"{f(r['speedup'], '9.1f')} {f(r['target'], '7.1f')}  {r['peer'] or '-'}{ok}"
        )
    return "\n".join(lines)

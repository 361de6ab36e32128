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
        r = dict(fn(quick))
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

"""Step time of every planner on one risky situation, all measured in the same run.

The situation is the planner-step benchmark's (:func:`studies.bench.planner.situation`: the
AUV cruising north at 1 m/s, three obstacles converging on a point 3 m ahead, tracked by the
default I-Gauss tracker, so that SCD flags a risk and SCD-SAPF's solver runs). Each planner is
built from its registered default parameters (:func:`studies.factory.make_planner`) and handed
the same observation; the trackers' cached estimate and predictions are cleared before every
call, as a new measurement does in an episode. ``ours_ms`` is SCD-SAPF with SA; ``step_ms``
holds every planner's median and ``ratio_to_scd_sapf`` its ratio to SCD-SAPF with SA (the
numbers to compare on a shared machine).
"""

from __future__ import annotations

from typing import Any

from studies.bench._timing import median_ms

#: (label, planner, solver) in report order.
PLANNERS = (
    ("tapf", "tapf", None),
    ("scd-sapf+sa", "scd-sapf", "sa"),
    ("scd-sapf+dual-annealing", "scd-sapf", "dual-annealing"),
    ("vo", "vo", None),
    ("dwa", "dwa", None),
    ("sbmpc", "sbmpc", None),
)


def bench_planner_steps(quick: bool) -> dict[str, Any]:
    """Median step time (ms) of each planner in :data:`PLANNERS` on the same observation."""
    import numpy as np

    from studies.bench.planner import situation
    from studies.factory import make_planner

    _, obs = situation(3, 5)
    banks = (obs.target, obs.obstacles)

    def step(planner: Any) -> None:
        for bank in banks:  # a fresh measurement invalidates the tracks' caches
            bank._cache_key = ()
        planner.plan(obs)

    out: dict[str, float] = {}
    for label, name, solver in PLANNERS:
        planner, _, _ = make_planner(name, {}, solver=solver)
        planner.reset(rng=np.random.default_rng(0))
        slow = solver == "dual-annealing"
        reps = (3 if slow else 20) if quick else (10 if slow else 100)
        out[label] = median_ms(lambda p=planner: step(p), repeats=reps, warmup=2)
    ref = out["scd-sapf+sa"]
    return {
        "ours_ms": ref,
        "peer": None,
        "peer_ms": None,
        "speedup": None,
        "target": None,
        "step_ms": out,
        "ratio_to_scd_sapf": {k: v / ref for k, v in out.items()},
    }


BENCHMARKS = {"planner_steps": bench_planner_steps}

"""The Eq. (2) MPC's planner step beside SCD-SAPF's (``auvoa bench --only nmpc``).

``nmpc-eq2-step``: one step of :class:`toolkit.planners.nmpc_eq2.NmpcEq2Planner` (multiple
shooting over N = 10 steps of the Eq. 2 REMUS 100 model, IPOPT, warm-started from the step
before as in an episode) on the planner benchmark's risky situation (M = 3 obstacles closing
in, :func:`studies.bench.planner.observation`); the peer is the SCD-SAPF step (SA, ~1,760
evaluations, N = 5) on the same observation. ``speedup`` below 1 is the price of predicting
with the vehicle's dynamics; the IPOPT iterations per step are reported beside the times.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from studies.bench._timing import median_ms


def _fresh(planner: Any, obs: Any, reset: bool) -> Callable[[], None]:
    def step() -> None:
        # A new measurement before every episode step: the trackers' cached prediction is
        # never reused in an episode, so forget it here too.
        for bank in (obs.target, obs.obstacles):
            bank._cache_key = ()
        if reset:
            planner.reset(rng=np.random.default_rng(0))
        planner.plan(obs)

    return step


def bench_nmpc_step(quick: bool) -> dict[str, Any]:
    from studies.bench.planner import observation, planner_for
    from toolkit.planners.nmpc_eq2 import NmpcEq2Planner

    obs = observation(3, 10)
    nmpc = NmpcEq2Planner()
    nmpc.reset(rng=np.random.default_rng(0))
    nmpc.plan(obs)  # builds the NLP (once per structure and process)
    reps = 10 if quick else 60
    warm_ms = median_ms(_fresh(nmpc, obs, reset=False), repeats=reps, warmup=2)
    warm_cpu_ms = median_ms(
        _fresh(nmpc, obs, reset=False), repeats=reps, warmup=2, clock=time.process_time
    )
    cold_ms = median_ms(_fresh(nmpc, obs, reset=True), repeats=reps, warmup=2)
    iters = int(nmpc.plan(obs).info["nit"])
    nmpc.reset(rng=np.random.default_rng(0))
    cold_iters = int(nmpc.plan(obs).info["nit"])
    scd = planner_for(5)
    scd.plan(obs)
    scd_ms = median_ms(_fresh(scd, obs, reset=False), repeats=reps * 3, warmup=3)
    return {
        "ours_ms": warm_ms,
        "peer": "SCD-SAPF step (SA, N = 5, same observation)",
        "peer_ms": scd_ms,
        "speedup": scd_ms / warm_ms,
        "target": None,
        "nmpc_step_cpu_ms": warm_cpu_ms,
        "nmpc_cold_start_ms": cold_ms,
        "nmpc_ipopt_iterations_warm": iters,
        "nmpc_ipopt_iterations_cold": cold_iters,
        "M": 3,
        "N": 10,
    }


BENCHMARKS = {"nmpc-eq2-step": bench_nmpc_step}

"""Cost of the simulated vehicle: the Eq. (2) REMUS 100 plant beside the Eq. (1) plant.

* ``plant-eq2-vs-eq1``: one planner step (dt = 0.5 s, 10 sub-steps) of the plant alone, under a
  fresh command each repetition (a heading and speed step, so the controller and the lags
  work); ``ours_ms`` is the Eq. (2) plant, the peer the Eq. (1) plant, both reported per
  *simulated second* (``ours_ms_per_sim_s``, ``peer_ms_per_sim_s``). ``speedup`` below 1 is
  the price of the higher-fidelity plant.
* ``episode-eq2-vs-eq1``: a whole TAPF episode of ``paper-s4`` (TAPF: the cheapest planner, so
  the plant's share shows) per simulated second, Eq. (2) against Eq. (1).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from studies.bench._timing import median_ms


def bench_plant(quick: bool) -> dict[str, Any]:
    from toolkit.plant import Eq1Plant, Eq2Plant, VehicleModelSpec
    from toolkit.vehicle import VehicleParams, VehicleState

    params = VehicleParams()
    rng = np.random.default_rng(0)
    n = 200 if quick else 2000
    cmds = [
        (float(a), float(v))
        for a, v in zip(rng.uniform(-math.pi, math.pi, n), rng.uniform(0.3, 2.0, n))
    ]
    dt, K = 0.5, 10

    def timer(plant: Any) -> float:
        plant.reset(VehicleState(x=0.0, y=0.0, psi=0.0, v=1.0))
        it = iter(range(10**9))

        def one() -> None:
            k = next(it) % n
            plant.advance(cmds[k][0], cmds[k][1], 0.5 * k, dt, K)

        return median_ms(one, repeats=n // 10 if quick else n // 4, warmup=5)

    eq2 = timer(Eq2Plant(params, VehicleModelSpec(plant="eq2")))
    eq1 = timer(Eq1Plant(params))
    return {
        "ours_ms": eq2,
        "peer": "Eq. (1) plant",
        "peer_ms": eq1,
        "target": None,
        "ours_ms_per_sim_s": eq2 / dt,
        "peer_ms_per_sim_s": eq1 / dt,
    }


def bench_episode(quick: bool) -> dict[str, Any]:
    from studies.factory import make_planner
    from toolkit.identification import identify_eq1
    from toolkit.scenarios import make
    from toolkit.simulation import run_episode

    out = {}
    for plant in ("eq1", "eq2"):
        spec = make("paper-s4", {"vehicle.plant": plant, "t_max": 20.0 if quick else 60.0})
        if plant == "eq2":
            identify_eq1(spec.vehicle, spec.auv.params)  # once per process: not the episode's cost
        best = math.inf
        for _ in range(2 if quick else 3):
            planner, _, _ = make_planner("tapf")
            t0 = time.perf_counter()
            ep = run_episode(spec, planner, seed=0)
            best = min(best, (time.perf_counter() - t0) / ep.metrics.final_time_s)
        out[plant] = 1e3 * best
    return {
        "ours_ms": out["eq2"],
        "peer": "Eq. (1) episode",
        "peer_ms": out["eq1"],
        "target": None,
        "ours_ms_per_sim_s": out["eq2"],
        "peer_ms_per_sim_s": out["eq1"],
    }


BENCHMARKS = {"plant-eq2-vs-eq1": bench_plant, "episode-eq2-vs-eq1": bench_episode}

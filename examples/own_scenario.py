"""An own scenario, written as a dict with the fields of a scenario TOML file
(docs/scenarios.md), and every planner of the toolkit on it.

    python examples/own_scenario.py
    python examples/own_scenario.py --planners vo dwa
"""

from __future__ import annotations

import argparse

from studies.factory import make_planner
from toolkit.scenarios import validate
from toolkit.simulation import run_episode
from toolkit.tracking import TrackerConfig

# A head-on obstacle and one crossing from starboard. Positions in m, velocities in m/s,
# angles in degrees in the file (radians inside the toolkit).
MY_SCENARIO = {
    "id": "my-crossing",
    "description": "a head-on obstacle and one crossing from starboard",
    "dt": 0.5,
    "t_max": 120.0,
    "capture_radius": 1.0,
    "auv": {"position": [0.0, 0.0], "heading_deg": 90.0, "speed": 1.0},
    "target": {"position": [0.0, 40.0], "velocity": [0.0, 0.0], "acceleration": [0.0, 0.0]},
    "obstacles": [
        {
            "position": [0.3, 30.0],
            "velocity": [0.0, -0.5],
            "acceleration": [0.0, 0.0],
            "radius": 1.5,
        },
        {
            "position": [15.0, 18.0],
            "velocity": [-0.6, 0.0],
            "acceleration": [0.0, 0.0],
            "radius": 1.5,
        },
    ],
    "sensor": {"noise_std": 0.1},
}

PLANNERS = ("scd-sapf", "tapf", "vo", "dwa", "sbmpc")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--planners", nargs="+", default=list(PLANNERS), choices=PLANNERS)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    # Validation names the field and the value of anything wrong (a ValueError).
    scenario = validate(MY_SCENARIO, source="examples/own_scenario.py")
    tracker = TrackerConfig(model="imm-igauss")
    print(f"{scenario.id}: {scenario.description} (seed {args.seed})")
    print(f"{'planner':10s} {'outcome':13s} {'time (s)':>9s} {'min clearance (m)':>18s}")
    for name in args.planners:
        planner, _, _ = make_planner(name)  # the planner's defaults (and solver sa for SCD-SAPF)
        m = run_episode(scenario, planner, tracker_config=tracker, seed=args.seed).metrics
        outcome = "success" if m.success else ("collision" if m.collision else "not captured")
        t = f"{m.tracking_time_s:.1f}" if m.tracking_time_s is not None else "-"
        print(f"{name:10s} {outcome:13s} {t:>9s} {m.min_clearance_m:18.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

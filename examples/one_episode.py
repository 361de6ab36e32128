"""One episode of the paper's method (SCD-SAPF with simulated annealing) and its metrics.

python examples/one_episode.py                       # paper-s4, seed 0
python examples/one_episode.py paper-s5-noisy --seed 3 --figure s5.png
"""

from __future__ import annotations

import argparse

import solvers
from studies.plots import episode_figure
from toolkit.planners import ScdSapfPlanner
from toolkit.scenarios import make
from toolkit.simulation import run_episode
from toolkit.tracking import TrackerConfig


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default="paper-s4", help="a registered scenario id")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--figure", help="write the episode's figure here (PNG)")
    args = ap.parse_args(argv)

    scenario = make(args.scenario)  # the scenario file as it stands (no reading set)
    planner = ScdSapfPlanner(None, solvers.get_minimizer("sa"))  # default config, the paper's SA
    tracker = TrackerConfig(model="imm-igauss")  # the paper's IMM over three I-Gauss filters
    episode = run_episode(scenario, planner, tracker_config=tracker, seed=args.seed)

    m = episode.metrics
    print(f"{args.scenario}: success={m.success} collision={m.collision}")
    print(f"  tracking time   {m.tracking_time_s} s")
    print(f"  min clearance   {m.min_clearance_m:.2f} m")
    print(f"  max yaw rate    {m.max_yaw_rate_radps:.3f} rad/s")
    print(f"  planner steps   {m.steps}")
    if args.figure:
        episode_figure(episode).savefig(args.figure)
        print(f"  wrote {args.figure}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The paper's planner (SCD-SAPF) with each optimiser of its cost on one scenario.

    python examples/compare_optimisers.py                         # paper-s2, four solvers
    python examples/compare_optimisers.py paper-s4 --solvers sa gradient dual-annealing

Every solver minimises the same cost (``toolkit.cost``) with the planner's per-step budget;
the full comparison, with the noisy scenario over 20 seeds and every solver on the same
problems, is ``auvoa optimisers`` (docs/optimisers.md).
"""

from __future__ import annotations

import argparse
import math

import solvers
from studies.episodes import simulate


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default="paper-s2")
    ap.add_argument(
        "--solvers",
        nargs="+",
        default=["sa", "gradient", "mpc", "qp"],
        choices=solvers.available(),
        help="dual-annealing is accurate but slow (hundreds of ms per step)",
    )
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    print(f"{'solver':15s} {'outcome':13s} {'time (s)':>9s} {'clearance (m)':>14s} "
          f"{'cost/solve':>11s} {'evals/solve':>12s}")  # fmt: skip
    for name in args.solvers:
        # The cost is evaluated by each solver; `infos` hold the per-step cost J and nfev.
        ep, m = simulate(args.scenario, planner="scd-sapf", solver=name, seed=args.seed)
        solved = [i for i in ep.infos if int(i.get("mode", 0)) != 0]  # steps that optimised
        j = [float(i["J"]) for i in solved if math.isfinite(float(i["J"]))]
        n = [int(i["nfev"]) for i in solved]
        outcome = "success" if m["success"] else ("collision" if m["collision"] else "no capture")
        t = m["tracking_time_s"]
        print(
            f"{name:15s} {outcome:13s} {t if t is None else round(t, 1)!s:>9s} "
            f"{m['min_clearance_m']:14.2f} {sum(j) / max(len(j), 1):11.2f} "
            f"{sum(n) / max(len(n), 1):12.0f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

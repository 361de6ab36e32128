"""A cost term of one's own: hold the cruise speed, added to SCD-SAPF's Eq. (20) cost.

    python examples/custom_cost_term.py
    python examples/custom_cost_term.py --weight 50 --scenario paper-s3

A term is an inner map of the planned trajectory (here the first commanded speed minus the
cruise speed) and an outer penalty (``abs``, or ``smooth-abs`` for the derivative-based
solvers); it is registered in ``toolkit.cost.TERMS`` and weighted by a field of a
``Weights`` subclass. Every backend (the numpy batch, the compiled CasADi cost, the QP's
model, the SA's C kernel) and so every solver picks it up; nothing else changes
(``tests/cost/test_new_term.py``).
"""

from __future__ import annotations

import argparse

import numpy as np

import solvers
from toolkit.cost import TERMS, CostConfig, Term, Weights
from toolkit.planners import ScdSapfConfig, ScdSapfPlanner
from toolkit.scenarios import make
from toolkit.simulation import run_episode

CRUISE = Term(
    "cruise",
    # inner map: (backend, planned trajectory, context, settings) -> the deviation
    lambda bk, traj, ctx, s: traj.v_c[0] - ctx.params.cruise_speed,
    # outer penalty, by the cost's settings: smooth for the derivative-based solvers
    lambda s: "smooth-abs" if s.smooth else "abs",
)


def cruise_weights(weight: float) -> Weights:
    class CruiseWeights(Weights):
        cruise: float = weight

    return CruiseWeights()


def speed_spread(scenario: str, cost: CostConfig, solver: str) -> tuple[bool, float]:
    planner = ScdSapfPlanner(ScdSapfConfig(cost=cost), solvers.get_minimizer(solver))
    ep = run_episode(make(scenario), planner, seed=0)
    v = np.asarray(ep.rows["cmd_speed"])
    return ep.metrics.success, float(np.mean(np.abs(v - ep.scenario.auv.params.cruise_speed)))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-s4")
    ap.add_argument("--weight", type=float, default=20.0, help="weight of the new term")
    ap.add_argument("--solver", default="sa", choices=solvers.available())
    args = ap.parse_args(argv)

    TERMS["cruise"] = CRUISE  # registered for this process
    try:
        for label, cost in (
            ("paper cost", CostConfig()),
            (
                f"+ cruise term (weight {args.weight:g})",
                CostConfig(weights=cruise_weights(args.weight)),
            ),
        ):
            ok, spread = speed_spread(args.scenario, cost, args.solver)
            print(f"{label:32s} success={ok!s:5s} mean |v_c - v_cruise| = {spread:.3f} m/s")
    finally:
        del TERMS["cruise"]
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

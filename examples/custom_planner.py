"""A planner of one's own, run by the toolkit's episode loop beside its baselines.

    python examples/custom_planner.py
    python examples/custom_planner.py --scenarios paper-s1 paper-s5-noisy

A planner is any object with a ``name``, ``reset(rng=...)`` (once per episode, with the
episode's planner stream) and ``plan(observation) -> Command`` (once per step): the protocol
``toolkit.planners.Planner``. It sees what every planner sees (``Observation``): its own state,
the tracked target and obstacles (estimates and predictions, never the truth) and the
obstacles' safety radii. This one steers at the target's predicted position and, when an
obstacle's predicted closest approach falls inside a margin, turns away from it.
"""

from __future__ import annotations

import argparse

import numpy as np

from toolkit.planners import Command, Observation, VoPlanner
from toolkit.scenarios import make
from toolkit.simulation import run_episode


class PursuitPlanner:
    """Pure pursuit of the predicted target, with a turn away from a predicted close pass."""

    name = "pursuit"

    def __init__(self, horizon_steps: int = 10, margin_m: float = 2.0, turn_rad: float = 0.8):
        self.horizon_steps = horizon_steps
        self.margin_m = margin_m
        self.turn_rad = turn_rad

    def reset(self, *, rng: np.random.Generator) -> None:
        del rng  # deterministic

    def plan(self, obs: Observation) -> Command:
        me = obs.auv.position
        n = self.horizon_steps
        aim = obs.target.predict(n).position[0, -1]  # where the target will be in n steps
        psi = float(np.arctan2(*(aim - me)[::-1]))
        v = obs.vehicle.cruise_speed
        # Own straight-line path over the horizon against each obstacle's prediction.
        k = np.arange(n + 1)[:, None] * obs.dt
        mine = me + k * v * np.array([np.cos(psi), np.sin(psi)])
        pred = obs.obstacles.predict(n).position  # (M, n + 1, 2)
        if pred.shape[0]:
            gap = np.linalg.norm(pred - mine[None], axis=2) - obs.obstacle_radii[:, None]
            i, j = np.unravel_index(np.argmin(gap), gap.shape)
            if gap[i, j] < self.margin_m:
                rel = pred[i, j] - mine[j]
                # z of the cross product heading x rel: > 0 when the obstacle is to port.
                side = np.sign(np.cos(psi) * rel[1] - np.sin(psi) * rel[0]) or 1.0
                psi -= side * self.turn_rad  # turn away from the side the obstacle is on
        return Command(psi_c=psi, v_c=v, info={"pursuit_turn": float(psi)})


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=["paper-s1", "paper-s3", "paper-s4"])
    args = ap.parse_args(argv)
    print(f"{'scenario':15s} {'planner':8s} {'outcome':13s} {'min clearance (m)':>18s}")
    for sid in args.scenarios:
        for planner in (PursuitPlanner(), VoPlanner()):
            m = run_episode(make(sid), planner, seed=0).metrics
            outcome = "success" if m.success else ("collision" if m.collision else "no capture")
            print(f"{sid:15s} {planner.name:8s} {outcome:13s} {m.min_clearance_m:18.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Three policies drive the Gymnasium environment ``auvoa/Avoidance-v0``: random actions, a
scripted rule, and the paper's planner (SCD-SAPF) wrapped as a policy.

    python examples/gym_policies.py
    python examples/gym_policies.py --scenario paper-s4 --figure docs/img/gym-policies.png

Needs gymnasium (``pip install 'auvoa[gym]'``). The environment is an episode of
``toolkit.simulation.run_episode`` with the policy in the planner's seat (docs/gym.md).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

import toolkit.env  # noqa: F401  (registers auvoa/Avoidance-v0)
from studies.factory import make_planner
from toolkit.env import PlannerPolicy


def scripted(obs: dict[str, np.ndarray]) -> np.ndarray:
    """Head for the tracked target at cruise speed; turn 60 degrees away from the nearest
    tracked obstacle while it is closer than 8 m and ahead."""
    x, y, psi, _ = obs["own"]
    me = np.array([x, y])
    to_target = obs["target"][:2] - me
    heading = float(np.arctan2(to_target[1], to_target[0]))
    if len(obs["obstacles"]):
        rel = obs["obstacles"][:, :2] - me
        gap = np.linalg.norm(rel, axis=1) - obs["obstacles"][:, 6]
        i = int(np.argmin(gap))
        ahead = rel[i] @ np.array([np.cos(psi), np.sin(psi)]) > 0
        if gap[i] < 8.0 and ahead:
            port = np.cos(psi) * rel[i, 1] - np.sin(psi) * rel[i, 0] > 0
            heading = float(psi) + (-1.0 if port else 1.0) * np.deg2rad(60.0)
    heading = float(np.arctan2(np.sin(heading), np.cos(heading)))
    return np.array([heading, 1.0])


def run(
    env: Any, policy: Callable[[Any], np.ndarray], seed: int, reset: Any = None
) -> tuple[Any, float]:
    """One episode; returns (the toolkit Episode, the return)."""
    obs, _ = env.reset(seed=seed)
    if reset is not None:
        reset()
    total = 0.0
    while True:
        obs, r, terminated, truncated, info = env.step(policy(obs))
        total += r
        if terminated or truncated:
            return info["episode"], total


def figure(results: dict[str, Any], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.5, 5.5), dpi=110)
    ep0 = list(results.values())[-1][0]  # the planner's episode: obstacles and target
    m = len(ep0.scenario.obstacles)
    for i in range(m):
        ax.plot(ep0.rows[f"obs{i}_x"], ep0.rows[f"obs{i}_y"], color="0.5", lw=1, ls=":")
        ax.add_patch(plt.Circle((ep0.rows[f"obs{i}_x"][0], ep0.rows[f"obs{i}_y"][0]),
                                ep0.scenario.obstacles[i].radius, color="0.5", alpha=0.4))  # fmt: skip
    for (label, (ep, ret)), c in zip(results.items(), ("C3", "C0", "C2"), strict=False):
        mt = ep.metrics
        out = "success" if mt.success else ("collision" if mt.collision else "no capture")
        ax.plot(ep.rows["auv_x"], ep.rows["auv_y"], color=c, lw=1.8,
                label=f"{label}: {out}, return {ret:.2f}")  # fmt: skip
    ax.plot(ep0.rows["target_x"], ep0.rows["target_y"], color="k", lw=1, label="target")
    ax.plot([], [], color="0.5", ls=":", label="obstacles")
    # The encounter zoomed: the paths of the policies that captured the target, and the
    # target, 10 m around (a random walk may leave the frame).
    done = [ep for ep, _ in results.values() if ep.metrics.captured] or [ep0]
    xs = np.concatenate([np.r_[e.rows["auv_x"], e.rows["target_x"]] for e in done])
    ys = np.concatenate([np.r_[e.rows["auv_y"], e.rows["target_y"]] for e in done])
    (x0, x1), (y0, y1) = (xs.min() - 10, xs.max() + 10), (ys.min() - 10, ys.max() + 10)
    pad = max(0.0, 0.8 * (y1 - y0) - (x1 - x0)) / 2  # not a sliver: at least 0.8 x as wide
    ax.set_xlim(x0 - pad, x1 + pad)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{ep0.scenario.id}, seed {ep0.seed}", fontsize=10)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-s4")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--figure", help="write the three paths here (PNG)")
    args = ap.parse_args(argv)

    env = gym.make("auvoa/Avoidance-v0", scenario=args.scenario)
    env.action_space.seed(args.seed)  # the random policy's own stream
    planner = PlannerPolicy(make_planner("scd-sapf")[0], env)
    results = {
        "random": run(env, lambda obs: env.action_space.sample(), args.seed),
        "scripted": run(env, scripted, args.seed),
        "SCD-SAPF as a policy": run(env, planner, args.seed, reset=planner.reset),
    }
    env.close()
    print(f"{args.scenario}, seed {args.seed}")
    print(f"{'policy':22s} {'outcome':12s} {'steps':>6s} {'return':>8s} {'min clearance (m)':>18s}")
    for label, (ep, ret) in results.items():
        mt = ep.metrics
        out = "success" if mt.success else ("collision" if mt.collision else "no capture")
        print(f"{label:22s} {out:12s} {mt.steps:6d} {ret:8.3f} {mt.min_clearance_m:18.2f}")
    if args.figure:
        figure(results, args.figure)
        print(f"wrote {args.figure}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

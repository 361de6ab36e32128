"""Optimisers compared on the paper scenarios (``docs/optimisers.md``, "Optimisers compared").

Regenerate with::

    python -m studies.optimisers                     # writes docs/generated/optimisers.md
    python -m studies.optimisers --quick             # 3 noisy seeds, every 3rd replay problem

Two parts, every solver minimising the **same** cost (``toolkit.cost``, default
``CostConfig()``; proven backend by backend in ``tests/cost/test_same_cost.py``):

1. **Closed loop.** The SCD-SAPF planner with each solver on the five paper scenarios (the
   noisy scenario 5 over ``seeds`` seeds, the others once: they are deterministic),
   through :func:`studies.episodes.simulate`: success, tracking time, max yaw rate, min
   clearance, the cost reached and the evaluations per solve (from the planner's per-step
   info) and solver failures.
   Each solver runs with its natural decision: SA, dual annealing and gradient on the paper's
   potential-field gains (``x = (k_1..k_M, V)``), MPC and QP on ``N`` commanded
   (heading, speed) pairs; MPC and QP are also run on the potential-field decision, and the
   gradient solver also with 4 random starts besides the warm start.
2. **Same problems.** The problems met in closed loop (recorded from an SA run for the
   potential-field decision and from an MPC run for the sequence decision) are re-solved by
   every solver from the same warm start with the same budget: evaluations and iterations per
   solve, the relative gap to the best value any solver found on that problem, and failures.

The page holds only what a rerun on the same code reproduces byte for byte (no wall times);
the solvers' latencies are measured by ``auvoa bench`` (rows ``planner_step``,
``planner_steps``, ``mpc-fast-vs-opti``, ``qp-osqp-vs-cvxpy``, ``gradient-step``), as ratios
against a peer in the same run.

Equal budget: the planner's ``max_evals = 1760`` for every solver. SA uses all of it, dual
annealing stops at it, gradient counts every value-and-gradient call and usually converges
well before it. MPC and QP evaluate the cost through their own CasADi graphs (value,
gradient, Hessian, Jacobians), which are not ``evaluate`` rows; they use 2 (MPC) or at most
10 (QP, 3 QPs) rows of the budget besides the start rule's candidates (``solvers._start``);
their iterations are reported beside the evaluations, and their time in ``auvoa bench``.
BLAS runs on one thread throughout (``solvers._threads``), the same for every solver.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from studies.atomic import write_bytes_atomic, write_text_atomic
from studies.episodes import simulate
from studies.stats import fmt_ci, markdown_table, mean_ci, wilson

SCENARIOS = ("paper-s1", "paper-s2", "paper-s3", "paper-s4", "paper-s5", "paper-s5-noisy")
NOISY = frozenset({"paper-s5-noisy"})
#: The planner's default per-step budget (ScdSapfConfig.max_evals), shared by every solver.
MAX_EVALS = 1760
SOLVER_NAMES = ("sa", "dual-annealing", "gradient", "mpc", "qp")


@dataclass(frozen=True)
class Variant:
    """One closed-loop configuration: a registered solver on one decision parameterisation."""

    label: str
    solver: str
    decision: str
    options: dict[str, Any] = field(default_factory=dict)


VARIANTS = (
    Variant("sa", "sa", "potential-field"),
    Variant("dual-annealing", "dual-annealing", "potential-field"),
    Variant("gradient", "gradient", "potential-field"),
    Variant("gradient (4 starts)", "gradient", "potential-field", {"n_starts": 4}),
    Variant("mpc", "mpc", "sequence"),
    Variant("qp", "qp", "sequence"),
    Variant("mpc (potential-field)", "mpc", "potential-field"),
    Variant("qp (potential-field)", "qp", "potential-field"),
)


def _planner_params(decision: str) -> dict[str, Any]:
    return {"decision": {"kind": decision}, "max_evals": MAX_EVALS}


def _solve_stats(infos: list[dict[str, Any]]) -> dict[str, Any]:
    """Cost reached, evaluations and failures over the steps that solved (mode != cruise)."""
    solved = [i for i in infos if int(i.get("mode", 0)) != 0]
    js = [float(i["J"]) for i in solved if math.isfinite(float(i["J"]))]
    return {
        "solves": len(solved),
        "J": float(np.mean(js)) if js else math.nan,
        "nfev": float(np.mean([int(i["nfev"]) for i in solved])) if solved else math.nan,
    }


def closed_loop(*, seeds: int) -> list[dict[str, Any]]:
    """Part 1: one row per (scenario, variant) with the episodes' metrics and solve stats."""
    rows = []
    for sid in SCENARIOS:
        for v in VARIANTS:
            ms, ss = [], []
            for s in range(seeds if sid in NOISY else 1):
                ep, m = simulate(
                    sid,
                    planner="scd-sapf",
                    planner_params=_planner_params(v.decision),
                    solver=v.solver,
                    solver_options=v.options,
                    seed=s,
                )
                ms.append(m)
                ss.append(_solve_stats(ep.infos))
            rows.append({"scenario": sid, "variant": v, "metrics": ms, "solves": ss})
    return rows


def record_problems(
    sid: str, solver: str, decision: str, seed: int
) -> list[tuple[Any, np.ndarray]]:
    """The (problem, warm start) pairs an episode's planner handed to its solver."""
    from studies.factory import make_planner
    from toolkit.scenarios import make
    from toolkit.simulation import run_episode

    planner, _, _ = make_planner(
        "scd-sapf", _planner_params(decision), solver=solver, source="study"
    )
    inner = planner.minimizer
    seen: list[tuple[Any, np.ndarray]] = []

    def recording(problem: Any, x0: Any, *, budget: Any = None, rng: Any = None) -> Any:
        seen.append((problem, np.array(x0, dtype=float)))
        return inner(problem, x0, budget=budget, rng=rng)

    planner.minimizer = recording
    run_episode(make(sid), planner, seed=seed)
    return seen


def same_problems(*, every: int) -> list[dict[str, Any]]:
    """Part 2: every solver on the recorded problems; one row per (decision, solver)."""
    import solvers
    from toolkit.optim import STATUS_FAILED, Budget

    budget = Budget(max_evals=MAX_EVALS)
    out = []
    for decision, ref in (("potential-field", "sa"), ("sequence", "mpc")):
        probs = [pp for sid in SCENARIOS for pp in record_problems(sid, ref, decision, 0)][::every]
        mins = {name: solvers.get_minimizer(name) for name in SOLVER_NAMES}
        res: dict[str, list[Any]] = {name: [] for name in SOLVER_NAMES}
        for k, (prob, x0) in enumerate(probs):
            for name, m in mins.items():
                res[name].append(m(prob, x0, budget=budget, rng=k))  # deterministic given rng
        best = np.array([min(res[n][k].fun for n in SOLVER_NAMES) for k in range(len(probs))])
        for name in SOLVER_NAMES:
            rs = res[name]
            f = np.array([r.fun for r in rs])
            gap = (f - best) / np.maximum(1.0, np.abs(best))
            out.append(
                {
                    "decision": decision,
                    "solver": name,
                    "problems": len(rs),
                    "nfev": float(np.mean([r.nfev for r in rs])),
                    "nit": float(np.mean([r.nit for r in rs])),
                    "gap_mean": float(np.mean(gap[np.isfinite(gap)])),
                    "gap_max": float(np.max(gap[np.isfinite(gap)])),
                    "best_share": float(np.mean(gap <= 1e-6)),
                    "failures": int(sum(r.status == STATUS_FAILED for r in rs)),
                }
            )
    return out


def _outcome(ms: list[dict[str, Any]]) -> str:
    n, k = len(ms), sum(bool(m["success"]) for m in ms)
    if n == 1:
        m = ms[0]
        return "success" if m["success"] else ("collision" if m["collision"] else "not captured")
    return f"{k}/{n} ({fmt_ci(*wilson(k, n))})"


def render(
    loop: list[dict[str, Any]],
    same: list[dict[str, Any]],
    *,
    seeds: int,
    every: int,
    command: str,
) -> str:
    t1 = []
    for r in loop:
        ms, ss = r["metrics"], r["solves"]
        v: Variant = r["variant"]
        t1.append(
            [
                r["scenario"],
                v.label,
                _outcome(ms),
                fmt_ci(*mean_ci([m["tracking_time_s"] for m in ms]), digits=1),
                fmt_ci(*mean_ci([m["max_yaw_rate_radps"] for m in ms]), digits=3),
                fmt_ci(*mean_ci([m["min_clearance_m"] for m in ms]), digits=2),
                fmt_ci(*mean_ci([s["J"] for s in ss]), digits=2),
                fmt_ci(*mean_ci([s["nfev"] for s in ss]), digits=0),
                sum(int(m["solver_failures"]) for m in ms),
            ]
        )
    h1 = [
        "scenario",
        "solver",
        "outcome",
        "tracking time (s)",
        "max yaw rate (rad/s)",
        "min clearance (m)",
        "cost per solve",
        "evaluations per solve",
        "failed solves",
    ]
    t2 = [
        [
            r["decision"],
            r["solver"],
            r["problems"],
            f"{r['nfev']:.0f}",
            f"{r['nit']:.1f}",
            f"{r['gap_mean']:.2e}",
            f"{r['gap_max']:.2e}",
            f"{100 * r['best_share']:.0f} %",
            r["failures"],
        ]
        for r in same
    ]
    h2 = [
        "decision",
        "solver",
        "problems",
        "evaluations",
        "iterations",
        "mean gap to best",
        "max gap to best",
        "best (gap <= 1e-6)",
        "failures",
    ]
    return (
        f"<!-- generated by `{command}`; do not edit -->\n\n"
        "Budget per solve: "
        f"`max_evals={MAX_EVALS}` (see the notes on MPC and QP below). Noisy scenario: {seeds} "
        "seeds (mean and 95 % interval; success rate with Wilson interval); the others are "
        "deterministic: one run. Cost: `CostConfig()` defaults; tracker and simulator "
        "defaults.\n\n"
        "**Closed loop** (SCD-SAPF planner, `studies.episodes.simulate`). *cost per solve* and "
        "*evaluations per solve* are means over the steps that called the solver (each episode "
        "meets different problems, so costs compare only loosely across rows). No wall times: "
        "the solvers' latencies are in `auvoa bench` (the Performance page).\n\n"
        + markdown_table(h1, t1)
        + "\n**Same problems** (the problems met in closed loop by SA for the potential-field "
        "decision and by MPC for the sequence decision"
        + ("" if every == 1 else f", every {every}-th one")
        + "; every solver from the same warm start and budget). *gap to best*: `(J - J_best) / max(1, |J_best|)`, "
        "`J_best` the lowest cost any solver reached on that problem.\n\n" + markdown_table(h2, t2)
    )


def _marker(v: Variant) -> str:
    if v.options.get("n_starts"):
        return "^"
    return "o" if v.decision == "potential-field" else "s"


def figure(same: list[dict[str, Any]], loop: list[dict[str, Any]], *, dpi: int = 80) -> bytes:
    """Cost gap per solver on the same problems, and min clearance per scenario (PNG)."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    colors = dict(zip(SOLVER_NAMES, ("C0", "C1", "C2", "C3", "C4"), strict=True))
    fig, (a, b) = plt.subplots(1, 2, figsize=(9.0, 3.6), dpi=dpi)
    for j, decision in enumerate(("potential-field", "sequence")):
        for i, name in enumerate(SOLVER_NAMES):
            r = next(x for x in same if x["decision"] == decision and x["solver"] == name)
            a.bar(i + (j - 0.5) * 0.4, max(r["gap_mean"], 1e-9), width=0.38,
                  color=colors[name], hatch="" if j == 0 else "//", edgecolor="k", lw=0.4)  # fmt: skip
    a.set_yscale("log")
    a.set_xticks(range(len(SOLVER_NAMES)), SOLVER_NAMES, fontsize=7)
    a.set_ylabel("mean relative gap to best")
    a.set_title("same problems (plain: gains, hatched: sequences)", fontsize=9)
    n = len(VARIANTS)
    for i, sid in enumerate(SCENARIOS):
        for j, v in enumerate(VARIANTS):
            r = next(x for x in loop if x["scenario"] == sid and x["variant"] == v)
            c = mean_ci([m["min_clearance_m"] for m in r["metrics"]])[0]
            b.scatter(i + (j - (n - 1) / 2) * 0.09, c, color=colors[v.solver], marker=_marker(v),
                      s=14)  # fmt: skip
    b.axhline(0.0, color="k", lw=0.8)
    b.set_xticks(range(len(SCENARIOS)), [s.replace("paper-", "") for s in SCENARIOS], fontsize=8)
    b.set_ylabel("min clearance (m)")
    b.set_title("closed loop (< 0: collision)", fontsize=9)
    handles = [Line2D([], [], color=colors[s], marker="o", ls="", label=s) for s in SOLVER_NAMES]
    handles += [
        Line2D([], [], color="grey", marker="o", ls="", label="gains"),
        Line2D([], [], color="grey", marker="s", ls="", label="sequence"),
        Line2D([], [], color="grey", marker="^", ls="", label="gains, 4 starts"),
    ]
    fig.legend(handles=handles, loc="lower center", ncol=8, fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return buf.getvalue()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 noisy seeds, every 3rd problem")
    ap.add_argument("--seeds", type=int, default=None, help="noisy-scenario seeds (default 20)")
    ap.add_argument("--out", default="docs/generated/optimisers.md")
    ap.add_argument("--figure", default="docs/img/optimisers.png")
    args = ap.parse_args(argv)
    seeds = args.seeds or (3 if args.quick else 20)
    if seeds < 1:
        raise SystemExit(f"--seeds: must be >= 1, got {seeds}")
    every = 3 if args.quick else 1
    from solvers.parts import blas_threads

    with blas_threads(1):
        loop = closed_loop(seeds=seeds)
        same = same_problems(every=every)
    cmd = "python -m studies.optimisers" + (" --quick" if args.quick else "")
    if args.seeds:
        cmd += f" --seeds {args.seeds}"
    text = render(loop, same, seeds=seeds, every=every, command=cmd)
    write_text_atomic(Path(args.out), text)
    if args.figure:
        write_bytes_atomic(Path(args.figure), figure(same, loop))
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

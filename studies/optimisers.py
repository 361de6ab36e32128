"""Optimisers compared on the paper scenarios (``docs/optimisers.md``, "Optimisers compared").

Regenerate with::

    auvoa optimisers --out docs/generated --figure docs/img/optimisers.png
    auvoa optimisers --quick --out results       # 3 noisy seeds, every 3rd replay problem

``auvoa optimisers`` (:func:`cmd_optimisers`) reports its progress on stderr and writes only
where it is told: with ``--out DIR`` the page ``DIR/optimisers.md`` and the figure
``DIR/optimisers.png`` (or ``--figure FILE``); without ``--out`` it prints the page on stdout
and writes no file. ``python -m studies.optimisers`` takes the same arguments.

Two parts, every solver minimising the **same** cost (``toolkit.cost``, default
``CostConfig()``; proven backend by backend in ``tests/cost/test_same_cost.py``):

1. **Closed loop.** The SCD-SAPF planner with each solver on the five paper scenarios (the
   noisy scenario 5 over ``seeds`` seeds, the others once: they are deterministic),
   as run specs run by :func:`studies.spec.run`: success, tracking time, max yaw rate, min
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
10 (QP, 3 QPs) rows of the budget besides the start rule's candidates (``solvers.parts.local_start``);
their iterations are reported beside the evaluations, and their time in ``auvoa bench``.
BLAS runs on one thread throughout (``solvers.parts.blas_threads``), the same for every solver.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from studies.progress import note

if TYPE_CHECKING:
    import numpy as np

# numpy, the toolkit and the solvers are imported by the functions that use them, so that
# registering ``auvoa optimisers`` keeps ``auvoa --help`` fast.

SCENARIOS = ("paper-s1", "paper-s2", "paper-s3", "paper-s4", "paper-s5", "paper-s5-noisy")
NOISY = frozenset({"paper-s5-noisy"})
#: The planner's default per-step budget (ScdSapfConfig.max_evals), shared by every solver.
MAX_EVALS = 1760
#: The paper's solver (its Algorithm 2), shown first; the other registered solvers follow.
FIRST = "sa"


@dataclass(frozen=True)
class Variant:
    """One closed-loop configuration: a registered solver on one decision parameterisation."""

    label: str
    solver: str
    decision: str
    options: dict[str, Any] = field(default_factory=dict)


#: The configured closed-loop variants; a registered solver without one runs on the
#: potential-field decision with its default options (:func:`variants`).
CONFIGURED = (
    Variant("sa", "sa", "potential-field"),
    Variant("dual-annealing", "dual-annealing", "potential-field"),
    Variant("gradient", "gradient", "potential-field"),
    Variant("gradient (4 starts)", "gradient", "potential-field", {"n_starts": 4}),
    Variant("mpc", "mpc", "sequence"),
    Variant("qp", "qp", "sequence"),
    Variant("mpc (potential-field)", "mpc", "potential-field"),
    Variant("qp (potential-field)", "qp", "potential-field"),
)


def solver_names() -> tuple[str, ...]:
    """Every registered solver (:func:`solvers.available`), the paper's SA first."""
    import solvers

    names = solvers.available()
    return tuple([FIRST] if FIRST in names else []) + tuple(n for n in names if n != FIRST)


def variants() -> tuple[Variant, ...]:
    """The closed-loop variants: :data:`CONFIGURED` for the registered solvers, then one on the
    potential-field decision for each registered solver that has none."""
    names = solver_names()
    have = {v.solver for v in CONFIGURED}
    return tuple(v for v in CONFIGURED if v.solver in names) + tuple(
        Variant(n, n, "potential-field") for n in names if n not in have
    )


def _settings(solver: str, decision: str, options: dict[str, Any] | None = None,
              tracker: dict[str, Any] | None = None) -> Any:  # fmt: skip
    """The run spec's settings of SCD-SAPF with ``solver`` on ``decision``: scenario files as
    written (reading ``none``), ``tracker`` (default the spec's) and every other default."""
    from studies.spec import Where, complete

    return complete(
        planner="scd-sapf",
        solver=solver,
        planner_params=_planner_params(decision),
        solver_options=options,
        tracker=tracker,
        reading="none",
        where=Where.under("optimisers", ""),
    )


def _planner_params(decision: str) -> dict[str, Any]:
    return {"decision": {"kind": decision}, "max_evals": MAX_EVALS}


def _solve_stats(infos: list[dict[str, Any]]) -> dict[str, Any]:
    """Cost reached, evaluations and failures over the steps that solved (mode != cruise)."""
    import numpy as np

    solved = [i for i in infos if int(i.get("mode", 0)) != 0]
    js = [float(i["J"]) for i in solved if math.isfinite(float(i["J"]))]
    return {
        "solves": len(solved),
        "J": float(np.mean(js)) if js else math.nan,
        "nfev": float(np.mean([int(i["nfev"]) for i in solved])) if solved else math.nan,
    }


def closed_loop(*, seeds: int, progress: Any = None) -> list[dict[str, Any]]:
    """Part 1: one row per (scenario, variant) with the episodes' metrics and solve stats.

    ``progress``: a :class:`studies.progress.Progress` with one section per scenario, or None.
    """
    from studies.spec import for_scenario, run

    rows = []
    for sid in SCENARIOS:
        if progress is not None:
            progress.section(f"closed loop, {sid}")
        for v in variants():
            note(v.label)
            st = _settings(v.solver, v.decision, v.options)
            ms, ss = [], []
            for s in range(seeds if sid in NOISY else 1):
                ep, m = run(for_scenario(st, sid, s, source="optimisers"))
                ms.append(m)
                ss.append(_solve_stats(ep.infos))
            rows.append({"scenario": sid, "variant": v, "metrics": ms, "solves": ss})
    return rows


#: The tracker of the recorded problems' episodes: ``TrackerConfig()``'s model (``igauss``),
#: as the page's part 2 has always been recorded; the closed loop runs the spec's default.
RECORD_TRACKER: dict[str, Any] = {"model": "igauss"}


def record_problems(
    sid: str, solver: str, decision: str, seed: int
) -> list[tuple[Any, np.ndarray]]:
    """The (problem, warm start) pairs an episode's planner handed to its solver.

    The episode is a run spec run by :func:`studies.spec.run` with a recording minimiser;
    its tracker is :data:`RECORD_TRACKER`.
    """
    import numpy as np

    from studies.spec import for_scenario, run

    seen: list[tuple[Any, np.ndarray]] = []

    def wrap(planner: Any) -> Any:
        inner = planner.minimizer

        def recording(problem: Any, x0: Any, *, budget: Any = None, rng: Any = None) -> Any:
            seen.append((problem, np.array(x0, dtype=float)))
            return inner(problem, x0, budget=budget, rng=rng)

        planner.minimizer = recording
        return planner

    st = _settings(solver, decision, tracker=dict(RECORD_TRACKER))
    run(for_scenario(st, sid, seed, source="optimisers"), wrap=wrap)
    return seen


def same_problems(*, every: int, progress: Any = None) -> list[dict[str, Any]]:
    """Part 2: every solver on the recorded problems; one row per (decision, solver).

    ``progress``: a :class:`studies.progress.Progress` with one section per decision, or None.
    """
    import numpy as np

    import solvers
    from toolkit.optim import STATUS_FAILED, Budget

    budget = Budget(max_evals=MAX_EVALS)
    out = []
    for decision, ref in (("potential-field", "sa"), ("sequence", "mpc")):
        if progress is not None:
            progress.section(f"same problems, {decision} decision")
        note(f"recording the problems {ref} meets")
        probs = [pp for sid in SCENARIOS for pp in record_problems(sid, ref, decision, 0)][::every]
        names = solver_names()
        mins = {name: solvers.get_minimizer(name) for name in names}
        res: dict[str, list[Any]] = {name: [] for name in names}
        for k, (prob, x0) in enumerate(probs):
            note(f"problem {k + 1}/{len(probs)}")
            for name, m in mins.items():
                res[name].append(m(prob, x0, budget=budget, rng=k))  # deterministic given rng
        best = np.array([min(res[n][k].fun for n in names) for k in range(len(probs))])
        for name in names:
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
    from studies.stats import fmt_ci, wilson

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
    from studies.spec import DEFAULT_TRACKER
    from studies.stats import METHODS, bootstrap_ci, fmt_ci, markdown_table, mean_ci

    t1 = []
    for r in loop:
        ms, ss = r["metrics"], r["solves"]
        v: Variant = r["variant"]
        t1.append(
            [
                r["scenario"],
                v.label,
                _outcome(ms),
                fmt_ci(*bootstrap_ci([m["tracking_time_s"] for m in ms]), digits=1),
                fmt_ci(*bootstrap_ci([m["max_yaw_rate_radps"] for m in ms]), digits=3),
                fmt_ci(*mean_ci([m["min_clearance_m"] for m in ms]), digits=2),
                fmt_ci(*bootstrap_ci([s["J"] for s in ss]), digits=2),
                fmt_ci(*bootstrap_ci([s["nfev"] for s in ss]), digits=0),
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
        "seeds, mean and 95 % interval: tracking time, yaw rate, cost and evaluations (which "
        f"cannot be negative) with the {METHODS['bootstrap']}, min clearance (negative in a "
        f"collision) with the {METHODS['t']}, the success rate with the "
        f"{METHODS['wilson']}; the other scenarios are deterministic: one run. Scenarios as "
        "their files state them (reading `none`); tracker: "
        f"`{DEFAULT_TRACKER['model']}` in closed loop (the run spec's default), "
        f"`{RECORD_TRACKER['model']}` in the episodes that record the same problems; cost: "
        "`CostConfig()` defaults; simulator defaults.\n\n"
        "**Closed loop** (SCD-SAPF planner, `studies.spec.run`). *cost per solve* and "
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


def _display(name: str) -> dict[str, str]:
    """A solver's label and colour (:func:`solvers.display`); a name no longer registered
    is shown as itself in grey."""
    import solvers

    try:
        return solvers.display(name)
    except ValueError:
        return {"label": name, "color": "C7"}


def _marker(v: Variant) -> str:
    if v.options.get("n_starts"):
        return "^"
    return "o" if v.decision == "potential-field" else "s"


def figure(same: list[dict[str, Any]], loop: list[dict[str, Any]], *, dpi: int = 110) -> bytes:
    """Cost gap per solver on the same problems, and min clearance per scenario (PNG).

    Sized to be read at the page's width (1100 x 470 px at the default ``dpi``); the legends
    sit outside the axes, so no marker or bar is hidden behind one.
    """
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from studies.stats import mean_ci

    # The solvers of the results, in their order; labels and colours from the registry.
    names = list(dict.fromkeys([x["solver"] for x in same] + [r["variant"].solver for r in loop]))
    shown = {n: _display(n) for n in names}
    colors = {n: d["color"] for n, d in shown.items()}
    solved = list(dict.fromkeys(x["solver"] for x in same))
    shown_variants: list[Variant] = []
    for r in loop:
        if r["variant"] not in shown_variants:
            shown_variants.append(r["variant"])
    fig, (a, b) = plt.subplots(
        1, 2, figsize=(10.0, 4.3), dpi=dpi, gridspec_kw={"width_ratios": (1.0, 1.35)}
    )
    for j, decision in enumerate(("potential-field", "sequence")):
        for i, name in enumerate(solved):
            r = next(x for x in same if x["decision"] == decision and x["solver"] == name)
            a.bar(i + (j - 0.5) * 0.4, max(r["gap_mean"], 1e-9), width=0.38,
                  color=colors[name], hatch="" if j == 0 else "//", edgecolor="k", lw=0.4)  # fmt: skip
    a.set_yscale("log")
    a.set_xticks(
        range(len(solved)), [shown[n]["label"] for n in solved], fontsize=9, rotation=25, ha="right"
    )
    a.set_ylabel("mean relative gap to best")
    a.set_title("same problems", fontsize=10)
    a.legend(
        handles=[
            Patch(facecolor="white", edgecolor="k", label="gains decision"),
            Patch(facecolor="white", edgecolor="k", hatch="//", label="sequence decision"),
        ],
        loc="upper center",
        bbox_to_anchor=(0.5, -0.2),
        ncol=2,
        fontsize=8,
        frameon=False,
    )
    n = len(shown_variants)
    for i, sid in enumerate(SCENARIOS):
        for j, v in enumerate(shown_variants):
            r = next(x for x in loop if x["scenario"] == sid and x["variant"] == v)
            c = mean_ci([m["min_clearance_m"] for m in r["metrics"]])[0]
            b.scatter(i + (j - (n - 1) / 2) * 0.09, c, color=colors[v.solver], marker=_marker(v),
                      s=26, edgecolors="k", linewidths=0.3)  # fmt: skip
    b.axhline(0.0, color="k", lw=0.8)
    b.set_xticks(range(len(SCENARIOS)), [s.replace("paper-", "") for s in SCENARIOS], fontsize=9)
    b.set_ylabel("min clearance (m)")
    b.set_title("closed loop (< 0: collision)", fontsize=10)
    handles = [
        Line2D([], [], color=colors[s], marker="o", ls="", label=shown[s]["label"]) for s in names
    ]
    handles += [
        Line2D([], [], color="white", mec="k", marker="o", ls="", label="gains"),
        Line2D([], [], color="white", mec="k", marker="s", ls="", label="sequence"),
        Line2D([], [], color="white", mec="k", marker="^", ls="", label="gains, 4 starts"),
    ]
    b.legend(
        handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False
    )
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return buf.getvalue()


PAGE = "optimisers.md"
FIGURE = "optimisers.png"


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The arguments of ``auvoa optimisers`` (and of ``python -m studies.optimisers``)."""
    from studies.argtypes import bounded_int

    ap.add_argument(
        "--quick", action="store_true", help="3 noisy seeds, every 3rd replayed problem"
    )
    ap.add_argument(
        "--seeds",
        type=bounded_int(1, 10_000),
        default=None,
        help="noisy-scenario seeds (default 20)",
    )
    ap.add_argument(
        "--out",
        metavar="DIR",
        help=f"write the page DIR/{PAGE} and the figure DIR/{FIGURE} (default: print the page "
        "on stdout and write nothing)",
    )
    ap.add_argument(
        "--figure", metavar="FILE", help=f"write the figure here instead of DIR/{FIGURE}"
    )


def cmd_optimisers(args: argparse.Namespace) -> int:
    """``auvoa optimisers``: run the comparison with progress on stderr; write the page and
    the figure only where ``--out``/``--figure`` say (checked before any work)."""
    import sys

    from studies.atomic import (
        check_output_dir,
        check_output_file,
        write_bytes_atomic,
        write_text_atomic,
    )
    from studies.lifeline import preload_scipy
    from studies.progress import Progress

    seeds = args.seeds if args.seeds is not None else (3 if args.quick else 20)
    out = check_output_dir(args.out, "--out") if args.out else None
    fig_path = (
        check_output_file(args.figure, "--figure", "figure")
        if args.figure
        else (out / FIGURE if out is not None else None)
    )
    if out is not None:
        check_output_file(out / PAGE, "--out")
    every = 3 if args.quick else 1
    preload_scipy()
    from solvers.parts import blas_threads

    with blas_threads(1), Progress(len(SCENARIOS) + 2, "auvoa optimisers") as progress:
        loop = closed_loop(seeds=seeds, progress=progress)
        same = same_problems(every=every, progress=progress)
    cmd = "auvoa optimisers" + (" --quick" if args.quick else "")
    if args.seeds is not None:
        cmd += f" --seeds {args.seeds}"
    if out is not None:
        cmd += f" --out {args.out}"
    if args.figure:
        cmd += f" --figure {args.figure}"
    text = render(loop, same, seeds=seeds, every=every, command=cmd)
    if out is None:
        sys.stdout.write(text)
    else:
        out.mkdir(parents=True, exist_ok=True)
        write_text_atomic(out / PAGE, text)
        print(f"wrote {out / PAGE}", file=sys.stderr)
    if fig_path is not None:
        fig_path.parent.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(fig_path, figure(same, loop))
        print(f"wrote {fig_path}", file=sys.stderr)
    return 0


def register(sub: Any) -> None:
    """Add ``auvoa optimisers`` to the ``auvoa`` subcommands (``studies.cli``)."""
    p = sub.add_parser(
        "optimisers",
        help="compare the optimisers on the paper scenarios (closed loop and same problems)",
        description="Run the SCD-SAPF planner with every solver on the paper scenarios and "
        "re-solve the problems it meets with every solver (docs: Optimisers compared). "
        "Progress on stderr; the page and figure go to --out (default: the page on stdout). "
        "About 5 min; --quick about 2.5 min.",
    )
    add_arguments(p)
    p.set_defaults(func=cmd_optimisers)


def main(argv: list[str] | None = None) -> int:
    from studies.cli import main as cli_main

    return cli_main(["optimisers", *(argv if argv is not None else __import__("sys").argv[1:])])


if __name__ == "__main__":
    raise SystemExit(main())

"""``auvoa tune``: Optuna over solver options, tracker settings and planner parameters.

``register_tune(subparsers)`` adds the subcommand; the lead's ``studies/cli.py`` calls it.
Only argparse is imported at module level (optuna is imported by the command).
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from studies.argtypes import (
    PLANNER_HELP,
    PLANNER_NAMES,
    SOLVER_HELP,
    SOLVER_NAMES,
    RegistryHelp,
    nonneg_int,
    positive_int,
    trial_count,
    worker_count,
)


def cmd_tune(args: argparse.Namespace) -> int:
    """Run or resume a tuning study; print its best trial; export and plot on request."""
    from studies.atomic import check_output_file
    from studies.lifeline import check_workers
    from studies.redact import redact_url as redact_storage
    from studies.tune.config import load_tune, parse_storage
    from studies.tune.run import (
        best_trial,
        default_summary_line,
        default_vs_best,
        export_best,
        plot_study,
        run_tune,
    )
    from toolkit.errors import blame_flags

    check_workers(args.workers, "--workers")
    overrides = {
        "study": args.study,
        "storage": args.storage,
        "trials": args.trials,
        "suite": args.suite,
        "objective": args.objective,
        "seed": args.seed,
        "planner": args.planner,
        "solver": args.solver,
        "reading": args.reading,
    }
    with blame_flags({k: f"--{k}" for k, v in overrides.items() if v is not None}):
        cfg = load_tune(args.config, overrides=overrides)
    # Every output is checked before the first trial, not after the whole tune.
    kind, target = parse_storage(cfg.storage)
    if kind == "journal":
        check_output_file(target, "--storage" if args.storage else args.config or "tune", "storage")
    for flag, path in (("--export", args.export), ("--plot", args.plot)):
        if path:
            check_output_file(path, flag, flag.removeprefix("--"))
    liveness = {"heartbeat_s": args.heartbeat, "stale_after": args.grace}
    res = run_tune(
        cfg,
        workers=args.workers,
        resume=args.resume,
        progress=not (args.quiet or args.json),
        **{k: v for k, v in liveness.items() if v is not None},
    )
    best = best_trial(res.study, cfg)
    settings = cfg.trial_settings(best.params)
    doc: dict[str, Any] = {
        "study": cfg.study,
        "storage": redact_storage(cfg.storage),
        "planner": settings.planner,
        "solver": settings.solver,
        "tracker": settings.tracker_model,
        "reading": settings.reading,
        "complete": res.complete,
        "failed": res.failed,
        "recovered": res.recovered,
        "attempts": res.attempts,
        "best": {
            "number": best.number,
            "values": list(best.values),
            "params": best.params,
            "episodes": best_episodes(cfg, best.params),
        },
        "versus_default": default_vs_best(res.study, cfg),
    }
    if args.export:
        doc["export"] = str(export_best(res.study, cfg, args.export))
    if args.plot:
        doc["plot"] = str(plot_study(res.study, cfg, args.plot))
    if args.json:
        print(json.dumps(doc, allow_nan=False))
        return 0
    print(
        f"study {cfg.study} ({redact_storage(cfg.storage)}): {res.complete} complete trials "
        f"({res.attempts} attempts, {res.failed} failed, {res.recovered} recovered from dead "
        "workers)"
    )
    vals = ", ".join(f"{v:.6g}" for v in best.values)
    print(
        f"best trial {best.number}: {cfg.objective} objective {vals}  (planner "
        f"{doc['planner']}"
        + (f", solver {doc['solver']}" if doc["solver"] else "")
        + f", tracker {doc['tracker']}, reading {doc['reading']})"
    )
    for k, v in best.params.items():
        print(f"  {k} = {v!r}")
    for e in doc["best"]["episodes"]:
        tt = "-" if e["tracking_time_s"] is None else f"{e['tracking_time_s']:.2f} s"
        print(
            f"  {e['scenario']} seed {e['seed']}: {'success' if e['success'] else 'failure'}, "
            f"tracking {tt}, max yaw rate {e['max_yaw_rate_radps']:.4f} rad/s"
        )
    print(default_summary_line(doc["versus_default"]))
    if args.export:
        print(f"wrote {doc['export']}")
    if args.plot:
        print(f"wrote {doc['plot']}")
    return 0


#: What the result lists of each of the best trial's episodes.
EPISODE_KEYS = (
    "scenario",
    "seed",
    "success",
    "tracking_time_s",
    "min_clearance_m",
    "max_yaw_rate_radps",
)


def best_episodes(cfg: Any, params: Any) -> list[dict[str, Any]]:
    """The best trial's suite episodes, rerun from its settings by the batch runner (the
    same run spec the trial was scored on and ``--export`` writes; one trial's cost)."""
    from studies.tune.objective import episode_rows

    return [{k: row[k] for k in EPISODE_KEYS} for row in episode_rows(cfg, params)]


def register_tune(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``tune`` to an argparse subparsers object."""
    p = subparsers.add_parser(
        "tune",
        formatter_class=RegistryHelp,
        help="tune solver, tracker and planner parameters with Optuna",
        description="Tune on an objective suite; a killed run continues with --resume and "
        "ends with exactly --trials COMPLETE trials (see the Tuning page of the docs). A line per finished trial, with the best value so "
        "far, goes to stderr (--quiet: none).",
    )
    p.add_argument("--config", help="tuning config TOML (space, weights, base settings)")
    p.add_argument("--study", help="study name (default PLANNER-SUITE-OBJECTIVE)")
    p.add_argument(
        "--storage",
        help="journal file path (default STUDY.optuna.log), sqlite:///FILE or postgresql://...",
    )
    p.add_argument("--trials", type=trial_count, help="COMPLETE trials wanted in total")
    p.add_argument("--suite", help="objective suite: paper, families-small, smoke")
    p.add_argument("--workers", type=worker_count, default=1, help="worker processes")
    p.add_argument("--objective", choices=("weighted", "multi"), help="default weighted")
    p.add_argument("--resume", action="store_true", help="continue an existing study")
    p.add_argument(
        "--heartbeat",
        type=positive_int,
        metavar="S",
        help="seconds between a running trial's heartbeats (default 10)",
    )
    p.add_argument(
        "--grace",
        type=positive_int,
        metavar="S",
        help="seconds without a heartbeat after which a trial's worker counts as dead and "
        "the trial is failed and retried (default 120)",
    )
    p.add_argument("--export", metavar="FILE", help="write the best settings as a run config")
    p.add_argument(
        "--seed", type=nonneg_int, help="sampler seed (each worker derives its own from it)"
    )
    p.add_argument(
        "--planner", choices=PLANNER_NAMES, metavar="NAME", help=f"planner to tune: {PLANNER_HELP}"
    )
    p.add_argument(
        "--solver",
        choices=SOLVER_NAMES,
        metavar="NAME",
        help=f"solver of an optimising planner: {SOLVER_HELP}; the default space is the "
        "solver's declared space plus the planner's",
    )
    p.add_argument(
        "--reading",
        metavar="FILE",
        help="reading set of the paper the trials run under: 'primary' (default), 'none' "
        "(the scenario files as written) or a reading TOML file",
    )
    p.add_argument("--plot", metavar="FILE", help="history (weighted) or Pareto front (multi)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.add_argument(
        "--quiet", action="store_true", help="no line per trial on stderr (--json implies it)"
    )
    p.set_defaults(func=cmd_tune)
    return p

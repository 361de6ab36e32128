"""``auvoa compare`` (a study sweep) and the ``auvoa scenarios --family`` writer.

``register_compare(subparsers)`` adds the subcommand; the lead's ``studies/cli.py`` calls it.
Only argparse is imported at module level, so ``auvoa --help`` stays fast.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from studies.argtypes import (
    RegistryHelp,
    family_count,
    nonneg_int,
    seed_count,
    worker_count,
)

#: The executors of :mod:`studies.sweep.executors` (not imported here: it pulls in numpy).
EXECUTOR_NAMES = ("serial", "process", "dask")


def build_study(args: argparse.Namespace) -> Any:
    """The study of a ``compare`` command line: ``--config`` with flag overrides, or flags."""
    from studies.sweep.config import load_study, resolve_study, split_list
    from toolkit.errors import blame_flags

    overrides = {
        "planners": split_list(args.planners),
        "solvers": split_list(args.solvers),
        "scenarios": split_list(args.scenarios),
        "seeds": args.seeds,
        "baseline": args.baseline,
        "reading": args.reading,
    }
    flags = {k: f"--{k}" for k, v in overrides.items() if v is not None}
    with blame_flags(flags):
        if args.config:
            return load_study(bundled_config(args.config), out=args.out, **overrides)
        raw = {"name": "compare", **{k: v for k, v in overrides.items() if v is not None}}
        return resolve_study(raw, source="compare", out=args.out)


#: Study configs shipped with the package (``studies/configs/NAME.toml``).
BUNDLED_STUDIES = ("smoke", "ablations")


def bundled_config(name: str) -> str | Path:
    """``--config NAME`` for a bundled study (when no file of that name exists), else as is."""
    if name in BUNDLED_STUDIES and not Path(name).exists():
        return Path(__file__).resolve().parents[1] / "configs" / f"{name}.toml"
    return name


def variant_lines(study: Any) -> list[dict[str, Any]]:
    """What each variant ran under: planner, solver, tracker model and reading."""
    return [
        {
            "variant": v.name,
            "planner": v.planner,
            "solver": v.solver,
            "tracker": v.settings.tracker_model,
            "reading": v.reading,
        }
        for v in study.variants
    ]


def cmd_compare(args: argparse.Namespace) -> int:
    """Run (or resume) a study and print its summary; exit 1 if some episodes failed."""
    from studies.atomic import check_output_file
    from studies.lifeline import check_workers
    from studies.sweep.run import run_study
    from studies.sweep.summary import format_summary, plot_summary, summarize

    if args.scheduler is None:  # a remote cluster's workers are not this machine's
        check_workers(args.workers, "--workers")
    study = build_study(args)
    # Before any episode runs: the result file (and the figure beside it) can be written.
    check_output_file(study.out, "--out" if args.out else study.source)
    # ... and every variant's step is stable for its hull (one line now, not a failure a task).
    from studies.sweep.guard import step_problem

    too_coarse = step_problem(study)
    if too_coarse:
        raise ValueError(f"{study.source}: {too_coarse}")
    res = run_study(
        study,
        executor=args.executor,
        workers=args.workers,
        scheduler=args.scheduler,
        quiet=args.quiet or args.json,
        prune=args.prune,
        prefetch=("scipy.stats",),  # the summary's intervals
    )
    summary = summarize(
        res.rows, variant_order=[v.name for v in study.variants], baseline=study.baseline
    )
    plot = None
    if args.plot:
        plot = plot_summary(summary, res.rows, study.out.with_suffix(".png"))
    if args.json:
        doc = {
            "study": study.name,
            "out": str(study.out),
            "variants": variant_lines(study),
            "tasks": {
                "total": res.total,
                "ran": res.ran,
                "skipped": res.skipped,
                "failed": len(res.errors),
            },
            "summary": summary,
            "plot": str(plot) if plot else None,
            "errors": res.errors,
        }
        print(json.dumps(doc, allow_nan=False))
    else:
        print(
            f"study {study.name}: {res.total} episodes ({res.skipped} already done, "
            f"{res.ran} run, {len(res.errors)} failed) -> {study.out}"
        )
        for v in variant_lines(study):
            print(
                f"  {v['variant']}: planner {v['planner']}"
                + (f"  solver {v['solver']}" if v["solver"] else "")
                + f"  tracker {v['tracker']}  reading {v['reading']}"
            )
        print()
        print(format_summary(summary), end="")
        if plot:
            print(f"\nwrote {plot}")
    for key, err in res.errors.items():
        sys.stderr.write(f"auvoa compare: task {key} failed: {err}\n")
    return 1 if res.errors else 0


def register_compare(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``compare`` to an argparse subparsers object."""
    p = subparsers.add_parser(
        "compare",
        formatter_class=RegistryHelp,
        help="run a study (planners x solvers x scenarios x seeds) and summarise it",
        description="Run or resume a study; finished episodes are never rerun or lost. "
        "Either --config STUDY.toml (flags override its keys) or --planners and --scenarios.",
    )
    p.add_argument(
        "--config",
        help="study config TOML, or a bundled study: " + ", ".join(BUNDLED_STUDIES),
    )
    p.add_argument(
        "--planners",
        help="comma-separated planners ({planners}) or run-config files (auvoa tune --export)",
    )
    p.add_argument(
        "--solvers",
        help="comma-separated solvers ({solvers}) for optimising planners",
    )
    p.add_argument(
        "--scenarios",
        help="comma-separated scenario ids, files or family cases "
        "(family:NAME/seed=S/index=I, family:NAME/count=N/seed=S)",
    )
    p.add_argument("--seeds", type=seed_count, help="number of episode seeds (0..N-1)")
    p.add_argument(
        "--reading",
        metavar="FILE",
        help="reading set of the paper for variants that name none: 'primary' (default), "
        "'none' (the scenario files as written) or a reading TOML file",
    )
    p.add_argument("--executor", choices=EXECUTOR_NAMES, default="serial", help="default serial")
    p.add_argument("--workers", type=worker_count, help="worker processes (default: CPUs)")
    p.add_argument("--scheduler", help="dask scheduler address (with --executor dask)")
    p.add_argument("--out", help="result file (.parquet); default from the config or NAME.parquet")
    p.add_argument("--baseline", help="variant (or planner) for paired differences")
    p.add_argument("--plot", action="store_true", help="write a comparison figure beside --out")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--prune", action="store_true", help="drop rows of tasks no longer in the study")
    p.set_defaults(func=cmd_compare)
    return p


# --------------------------------------------------------------------------- families
def family_command(name: str, *, seed: int, count: int, out: str | Path) -> int:
    """``auvoa scenarios --family NAME --seed S --count N --out DIR``: write and list files."""
    from toolkit.scenarios.families import write_family

    for p in write_family(name, seed=seed, count=count, out_dir=out):
        print(p)
    return 0


def cmd_scenarios_family(args: argparse.Namespace) -> int:
    """Adapter for an argparse namespace with ``family``, ``seed``, ``count``, ``out``."""
    return family_command(args.family, seed=args.seed, count=args.count, out=args.out)


def add_family_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``--family --seed --count --out`` flags for ``auvoa scenarios``."""
    parser.add_argument(
        "--family", help="write cases of a scenario family (family:NAME ids in `auvoa scenarios`)"
    )
    parser.add_argument("--seed", type=nonneg_int, default=0, help="family seed (default 0)")
    parser.add_argument("--count", type=family_count, default=10, help="cases (default 10)")
    parser.add_argument("--out", default="scenarios", help="output directory (default scenarios)")

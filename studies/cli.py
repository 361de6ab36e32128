"""The ``auvoa`` command line.

Bad input (a malformed file, an unknown name, a NaN, a non-positive step) exits with status 2
and one line on stderr naming the file, the field and the value; nothing is written. Heavy
libraries are imported only by the subcommand that needs them, so ``auvoa --help`` is fast.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from studies.argtypes import (
    PLANNER_HELP,
    PLANNER_NAMES,
    SOLVER_HELP,
    SOLVER_NAMES,
    RegistryHelp,
    family_count,
    horizon_steps,
    nonneg_int,
)

EXIT_BAD_INPUT = 2


class _BenchHelp(argparse.HelpFormatter):
    """``auvoa bench --help`` lists the benchmarks, read from the registry only when the help
    is printed (it imports the benchmark modules; ``auvoa --help`` stays fast)."""

    def _expand_help(self, action: argparse.Action) -> str:
        text = super()._expand_help(action)
        if action.dest == "only":
            from studies.bench.runner import collect

            text += ": " + ", ".join(collect())
        return text


class _Parser(argparse.ArgumentParser):
    """argparse that reports usage errors as one line and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(EXIT_BAD_INPUT)


# --------------------------------------------------------------------------- scenarios
def cmd_scenarios(args: argparse.Namespace) -> int:
    from toolkit.scenarios import ids, make

    if args.family:
        from studies.atomic import check_output_dir
        from studies.sweep.cli import family_command

        if not args.out:
            raise ValueError("--family needs --out DIR")
        check_output_dir(args.out, "--out")
        return family_command(args.family, seed=args.seed, count=args.count, out=args.out)
    rows = [(sid, make(sid).description) for sid in ids()]
    print(format_scenarios(rows, long=args.long), end="")
    return 0


def format_scenarios(
    rows: Sequence[tuple[str, str]], *, long: bool, width: int | None = None
) -> str:
    """Scenario ids in an aligned column beside their descriptions: each cut to one line of
    the terminal (``width``; default the terminal's, at least 60), or wrapped in full (``long``)."""
    import shutil
    import textwrap

    width = width or max(60, shutil.get_terminal_size((100, 24)).columns)
    col = max((len(sid) for sid, _ in rows), default=0) + 2
    room = max(width - col, 20)
    out = []
    for sid, desc in rows:
        desc = " ".join(desc.split())
        if long:
            lines = textwrap.wrap(desc, room) or [""]
        else:
            lines = [desc if len(desc) <= room else desc[: room - 3].rstrip(" .,;:") + "..."]
        out.append(f"{sid:<{col}}{lines[0]}")
        out.extend(" " * col + line for line in lines[1:])
    return "\n".join(out) + "\n"


# --------------------------------------------------------------------------- track
TRACK_MODELS = ("raw", "cv", "ca", "singer", "agauss", "igauss", "imm-igauss")


def cmd_track(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from studies.reproduce.readings import primary_reading
    from studies.section42.study import CONTINUITY, SECTION42_TRACKER
    from studies.spec import parse_sets
    from studies.track import track_motion
    from toolkit.errors import ConfigError, from_pydantic
    from toolkit.limits import MAX_NOISE_STD
    from toolkit.motion import Piecewise
    from toolkit.scenarios import make
    from toolkit.tracking import TrackerConfig

    # The Section 4.2 page's reading: the primary reading set's Tables 6-7 data and tracker
    # (agauss b, variance floor) over the study's one tracker set, Tables 6-7 as continuous
    # motion (the printed rows teleport the target); flags and --set win.
    reading = primary_reading()
    data = reading.scenario_overrides(args.motion)
    spec = make(args.motion, data or None)
    if isinstance(spec.target, Piecewise):
        spec = make(args.motion, {**data, "target.continuity": args.continuity or CONTINUITY})
    elif args.continuity:
        spec = make(args.motion, {**data, "target.continuity": args.continuity})
    noise = spec.sensor.target_std if args.noise_std is None else args.noise_std
    if not (noise >= 0 and noise <= MAX_NOISE_STD):
        raise ConfigError(
            "--noise-std", "noise_std", args.noise_std, f"must be in 0..{MAX_NOISE_STD:g} m"
        )
    if args.horizon > spec.n_steps:
        raise ConfigError(
            "--horizon",
            "horizon",
            args.horizon,
            f"must be at most the {spec.n_steps} steps of {spec.id} (t_max / dt)",
        )
    base = reading.section42_tracker(SECTION42_TRACKER)
    overrides = {k: v for k, v in base.items() if k != "model"}
    for key, value in parse_sets(args.set):
        set_key = key.removeprefix("tracker.")
        if set_key == "model":
            raise ConfigError("--set", key, value, "use --model to choose the tracker")
        overrides[set_key] = value
    try:
        TrackerConfig.model_validate({**overrides, "model": args.model})
    except ValidationError as exc:
        raise from_pydantic(exc, "--set", prefix="tracker") from None
    out = track_motion(
        spec.target,
        model=args.model,
        seed=args.seed,
        noise_std=noise,
        dt=spec.dt,
        horizon=args.horizon,
        tracker_overrides=overrides or None,
        duration=spec.t_max,
    )
    out["motion"] = spec.id
    if args.json:
        print(json.dumps(out, allow_nan=False))
    else:
        print(
            f"motion {spec.id}  model {args.model}  seed {args.seed}  noise {noise:g} m  "
            f"dt {spec.dt:g} s  horizon {args.horizon} step(s)"
        )
        for k in ("rmse_x", "rmse_y", "me_x", "me_y"):
            print(f"  {k:10s} {out[k]: .4f} m")
        print(f"  nees_mean  {out['nees_mean']:.3f}   (2 for a consistent tracker)")
        print(f"  nis_mean   {out['nis_mean']:.3f}")
    return 0


# --------------------------------------------------------------------------- reproduce
def cmd_reproduce(args: argparse.Namespace) -> int:
    from studies.atomic import check_output_dir
    from studies.reproduce import main_reproduce
    from studies.reproduce.main import default_out
    from studies.reproduce.readings import load_reading

    # Checked before minutes of work: docs/reproduction in a checkout, ./reproduction elsewhere.
    out = Path(args.out) if args.out else default_out()
    check_output_dir(out, "--out")
    reading = load_reading(args.reading) if args.reading else None
    if args.search:
        from studies.reproduce.search import main_search
        from toolkit.errors import ConfigError

        if reading is not None:
            raise ConfigError(
                "--reading", "reading", args.reading, "not with --search (it varies every axis)"
            )

        result = main_search(
            out=out, quick=args.quick, executor=args.executor, workers=args.workers
        )
        if args.json:
            print(json.dumps(result, allow_nan=False))
        return 0
    print(f"writing to {out}", file=sys.stderr if args.json else sys.stdout, flush=True)
    rep = main_reproduce(out=out, quick=args.quick, reading=reading, reading_arg=args.reading)
    for p in rep.written:
        print(f"wrote {p}", file=sys.stderr if args.json else sys.stdout)
    if args.json:
        print(json.dumps(rep.claims, allow_nan=False))
    return 0


# --------------------------------------------------------------------------- bench
def cmd_bench(args: argparse.Namespace) -> int:
    from studies.bench.runner import format_table, machine, run
    from studies.extras import missing_modules

    if not args.only and (missing := missing_modules("bench")):
        # Fail before minutes of benchmarks, not at the first peer import.
        raise ModuleNotFoundError(f"No module named {missing[0]!r}", name=missing[0])
    for item in args.only:  # an empty name is a prefix of every benchmark: refused
        if not any(o.strip() for o in item.split(",")):
            from studies.bench.runner import collect
            from toolkit.errors import ConfigError

            known = ", ".join(collect())
            raise ConfigError("--only", "only", item, f"names no benchmark (known: {known})")
    only = [o.strip() for item in args.only for o in item.split(",") if o.strip()] or None
    results = run(quick=args.quick, only=only)
    if args.json:
        print(json.dumps(results, allow_nan=False, default=float))
    else:
        m = machine()
        print(f"machine: {m['platform']}, {m['cpu_count']} CPUs, python {m['python']}")
        print(format_table(results))
    return 0


# --------------------------------------------------------------------------- run
def _summary(m: dict[str, Any]) -> str:
    def f(v: Any, unit: str = "", fmt: str = ".3f") -> str:
        return "-" if v is None else f"{v:{fmt}}{unit}"

    outcome = "SUCCESS" if m["success"] else ("COLLISION" if m["collision"] else "NOT CAPTURED")
    if m.get("diverged"):
        outcome = "DIVERGED (the Eq. 2 plant's integration left every physical bound)"
    lines = [
        f"scenario {m['scenario']}  planner {m['planner']}"
        + (f"  solver {m['solver']}" if m["solver"] else "")
        + f"  seed {m['seed']}",
        f"  tracker {m['tracker']}  reading {m['reading']}",
        f"  outcome            {outcome}" + ("  (deadlock detected)" if m["deadlock"] else ""),
        f"  tracking time      {f(m['tracking_time_s'], ' s')}",
        f"  min clearance      {f(m['min_clearance_m'], ' m')}",
        f"  max yaw rate       {f(m['max_yaw_rate_radps'], ' rad/s')}",
        f"  max acceleration   {f(m['max_accel_mps2'], ' m/s^2')}",
        f"  path length        {f(m['path_length_m'], ' m', '.2f')}",
        f"  steps              {m['steps']}",
        f"  step time          median {m['step_time_ms_median']:.3f} ms, max {m['step_time_ms_max']:.3f} ms",
    ]
    if m.get("solver_failures"):
        lines.append(f"  solver failures    {m['solver_failures']}")
    return "\n".join(lines)


def run_one(
    scenario: str,
    *,
    planner: str | None,
    solver: str | None,
    config: str | None,
    sets: Sequence[str],
    seed: int | None,
    wrap: Any = None,
    reading: str | None = None,
) -> tuple[Any, dict[str, Any], str]:
    """Resolve (:func:`studies.spec.resolve`) and run one episode; returns (episode, metrics
    dict, config TOML).

    ``seed`` None takes the config file's ``seed`` (or 0); ``reading`` None the file's (or
    the primary set). ``wrap``: called on the built planner; the episode runs the planner it
    returns (the animation's prediction recorder)."""
    from studies.spec import resolve, run, run_config_toml

    spec = resolve(
        scenario,
        planner=planner,
        solver=solver,
        reading=reading,
        config_file=config,
        sets=sets,
        seed=seed,
    )
    ep, metrics = run(spec, wrap=wrap)
    return ep, metrics, run_config_toml(spec, {"auvoa_version": _version()})


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("auvoa")
    except PackageNotFoundError:
        return "unknown"


def cmd_run(args: argparse.Namespace) -> int:
    from studies.episode_io import RUN_FILES, write_episode

    if args.out:
        from studies.atomic import check_replaceable_dir

        check_replaceable_dir(args.out, RUN_FILES, "--out")
    recorders: list[Any] = []
    wrap = None
    if args.animate:
        from studies.animate import PredictionRecorder, check_animation_path

        check_animation_path(args.animate)  # before the episode, not after it

        def wrap(planner: Any) -> Any:
            recorders.append(PredictionRecorder(planner))
            return recorders[-1]

    from studies.animate import AnimationProgress

    with AnimationProgress(args.animate, enabled=bool(args.animate and not args.json)) as prog:
        ep, metrics, toml = run_one(
            args.scenario,
            planner=args.planner,
            solver=args.solver,
            config=args.config,
            sets=args.set,
            seed=args.seed,
            wrap=wrap,
            reading=args.reading,
        )
        if args.out:
            write_episode(ep, Path(args.out), metrics=metrics, config_toml=toml)
        if args.animate:
            from studies.animate import write_animation

            write_animation(ep, recorders[0], args.animate, progress=prog)
    if args.json:
        print(json.dumps(metrics, allow_nan=False))
    else:
        print(_summary(metrics))
        if args.out:
            print(
                f"  wrote              {args.out}/metrics.json, trajectory.csv, config.toml, path.png"
            )
        if args.animate:
            print(f"  wrote              {args.animate}")
    return 0


# --------------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="auvoa",
        description="Dynamic obstacle avoidance for AUVs: the SCD-SAPF method, its baselines, "
        "optimisers and studies.",
    )
    p.add_argument("--version", action="version", version=f"auvoa {_version()}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    s = sub.add_parser(
        "scenarios",
        help="list the registered scenario ids, or write a family's cases as files",
        description="List the registered scenario ids (paper scenarios, Section 4.2 motions and "
        "randomised families) with their descriptions, or write cases of a family as TOML "
        "files that `auvoa run FILE` and `auvoa compare --scenarios` accept.",
    )
    s.add_argument(
        "--long", action="store_true", help="wrap each description in full instead of cutting it"
    )
    s.add_argument("--family", help="a scenario family (e.g. crossing-port) to write as files")
    s.add_argument("--seed", type=nonneg_int, default=0, help="family seed (default 0)")
    s.add_argument("--count", type=family_count, default=10, help="number of cases (default 10)")
    s.add_argument("--out", help="directory for the family's scenario files")
    s.set_defaults(func=cmd_scenarios)

    r = sub.add_parser(
        "run",
        formatter_class=RegistryHelp,
        help="simulate one episode and report its metrics",
        description="Simulate one episode of a scenario and print its metrics (--json: one "
        "JSON object); --out DIR also writes the trajectory, the resolved config and a figure.",
    )
    r.add_argument("scenario", help="a registered scenario id or a path to a TOML scenario file")
    r.add_argument(
        "--planner", choices=PLANNER_NAMES, metavar="NAME", help=f"planner: {PLANNER_HELP}"
    )
    r.add_argument(
        "--reading",
        default=None,
        metavar="FILE",
        help="reading set of the paper, applied below --config/--set: 'primary' (the "
        "reproduction's; default, unless --config names one), 'none' (the scenario file as "
        "written) or a reading TOML file",
    )
    r.add_argument(
        "--solver",
        choices=SOLVER_NAMES,
        metavar="NAME",
        help=f"optimiser of an optimising planner: {SOLVER_HELP}",
    )
    r.add_argument(
        "--seed", type=nonneg_int, default=None, help="episode seed (default: the config's, or 0)"
    )
    r.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a parameter: planner.n_steps=8, solver.L=50, tracker.model=cv, "
        "sim.substeps=20, or a scenario field (sensor.noise_std=0.3, obstacles.0.radius=2)",
    )
    r.add_argument(
        "--config",
        help="TOML run config: [scenario] [planner] [solver] [tracker] [sim], seed, reading "
        "(what --out and tune --export write; it replays its run)",
    )
    r.add_argument(
        "--out", help="directory for metrics.json, trajectory.csv, config.toml, path.png"
    )
    r.add_argument(
        "--json", action="store_true", help="print exactly one JSON object (the metrics)"
    )
    r.add_argument(
        "--animate",
        metavar="FILE",
        help="also write an animation of the episode: FILE.gif, or FILE.mp4 (needs ffmpeg)",
    )
    r.set_defaults(func=cmd_run)

    t = sub.add_parser(
        "track",
        help="track a moving target; prediction errors (Section 4.2)",
        description="Track one moving point with a chosen filter and report its prediction "
        "errors (RMSE, mean error) and consistency (NEES, NIS), as in the paper's Section 4.2.",
    )
    t.add_argument("motion", help="motion id (motion-1 .. motion-4) or a scenario file")
    t.add_argument(
        "--model",
        choices=TRACK_MODELS,
        default="imm-igauss",
        help="tracker: %(choices)s (default imm-igauss, the paper's, as the reproduction uses it)",
    )
    t.add_argument("--seed", type=nonneg_int, default=0)
    t.add_argument(
        "--noise-std",
        type=float,
        default=None,
        help="measurement noise std per axis, m (default: the scenario's)",
    )
    t.add_argument(
        "--horizon", type=horizon_steps, default=1, help="prediction horizon in steps (default 1)"
    )
    t.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="tracker setting over the Section 4.2 study's set, e.g. tracker.igauss_alpha=0.2",
    )
    t.add_argument(
        "--continuity",
        choices=("restart", "continuous"),
        help="piecewise motions: continue the previous segment's end state (default, the "
        "Section 4.2 page's reading) or restart each segment from the table's state (the "
        "rows as printed, which teleport the target)",
    )
    t.add_argument("--json", action="store_true", help="print exactly one JSON object")
    t.set_defaults(func=cmd_track)

    rp = sub.add_parser(
        "reproduce",
        help="regenerate the paper's Sections 4.1-4.3 (pages, figures) with verdicts",
        description="Run the paper's experiments (Sections 4.1 local minima, 4.2 tracking, "
        "4.3 dynamic obstacles) and write their pages, tables and figures under --out, with "
        "a verdict per claim. Takes several minutes; --quick uses fewer noisy seeds.",
    )
    rp.add_argument(
        "--out",
        help="output directory (default: docs/reproduction inside a checkout of this "
        "repository, else ./reproduction)",
    )
    rp.add_argument("--quick", action="store_true", help="fewer noisy seeds (CI)")
    rp.add_argument(
        "--reading",
        default=None,
        metavar="FILE",
        help="reading set (TOML; default the primary set, studies/configs/readings/primary.toml)",
    )
    rp.add_argument(
        "--json", action="store_true", help="print the claims (claims.json) as one JSON object"
    )
    rp.add_argument(
        "--search",
        action="store_true",
        help="evaluate every claim over the combinations of reading alternatives",
    )
    rp.add_argument(
        "--executor", default="process", help="--search: serial or process (default process)"
    )
    rp.add_argument("--workers", type=int, default=None, help="--search: worker processes")
    rp.set_defaults(func=cmd_reproduce)

    b = sub.add_parser(
        "bench",
        help="benchmarks: ours beside the peer library, same run",
        description="Time each implementation beside its peer library (filterpy, "
        "scikit-fuzzy, Stone Soup, CasADi, CVXPY, ...) in the same run and report the ratio. "
        "The peers come with the bench extra: pip install 'auvoa[bench]'.",
        formatter_class=_BenchHelp,
    )
    b.add_argument("--quick", action="store_true", help="fewer repeats")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument(
        "--only",
        action="append",
        default=[],
        metavar="NAME",
        help="run only these benchmarks (name or prefix; repeatable, comma-separated)",
    )
    b.set_defaults(func=cmd_bench)

    from studies.sweep.cli import register_compare
    from studies.tune.cli import register_tune

    register_compare(sub)
    register_tune(sub)
    from studies.optimisers import register as register_optimisers

    register_optimisers(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from studies.entry import run_guarded
    from studies.lifeline import WORK_COMMANDS, preload_scipy

    def work() -> int:
        if args.command in WORK_COMMANDS:
            preload_scipy()
        return int(args.func(args) or 0)

    return run_guarded(f"auvoa {args.command}", work)


def script() -> int:
    """The ``auvoa`` program: :func:`main`, then a teardown that a late Ctrl-C does not turn
    into a death by SIGINT (:func:`studies.entry.quiet_teardown`)."""
    from studies.entry import quiet_teardown

    status = main()
    quiet_teardown()
    return status


if __name__ == "__main__":
    raise SystemExit(script())

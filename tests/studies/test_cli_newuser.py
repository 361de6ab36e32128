"""What a new user meets first: --version, --help that lists every choice, one-line messages
for a missing optional dependency, a readable scenario list, and the Python API's results."""

from __future__ import annotations

import argparse
import subprocess
import sys
import tomllib
import typing
from importlib.metadata import version
from pathlib import Path

import pytest

from studies import cli
from studies.extras import OPTIONAL_MODULES, missing_extra_message

ROOT = Path(__file__).resolve().parents[2]


def _auvoa(*args: str, pre: str = "") -> subprocess.CompletedProcess:
    """Run the CLI in a fresh interpreter; ``pre`` runs first (e.g. to block an import)."""
    code = f"{pre}\nimport sys\nfrom studies.cli import main\nsys.exit(main({list(args)!r}))"
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300
    )


def _subparsers(p: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def test_version_is_the_installed_distributions():
    r = subprocess.run(
        [sys.executable, "-m", "studies.cli", "--version"], capture_output=True, text=True
    )
    assert r.returncode == 0
    assert r.stdout.strip() == f"auvoa {version('auvoa')}"


def test_every_subcommand_has_a_description():
    subs = _subparsers(cli.build_parser())
    assert {"scenarios", "run", "track", "reproduce", "bench", "compare", "tune"} <= set(subs)
    for name, p in subs.items():
        # A subcommand without `description` shows only its usage line under `--help`.
        assert p.description, name


def test_listed_choices_are_the_registries():
    import solvers
    from studies.bench.runner import collect
    from studies.factory import planner_names
    from toolkit.tracking.bank import TrackerConfig

    assert sorted(cli.PLANNER_NAMES) == planner_names()
    assert sorted(cli.SOLVER_NAMES) == sorted(solvers.available())
    models = typing.get_args(TrackerConfig.model_fields["model"].annotation)
    assert sorted(cli.TRACK_MODELS) == sorted(models)
    subs = _subparsers(cli.build_parser())

    def flat(text: str) -> str:  # argparse wraps lines, also after a name's hyphen
        return " ".join(text.split()).replace("- ", "-")

    run_help = flat(subs["run"].format_help())
    for name in (*cli.PLANNER_NAMES, *cli.SOLVER_NAMES):
        assert name in run_help
    bench_help = " ".join(subs["bench"].format_help().split())
    for name in collect():
        assert name in bench_help.replace("- ", "-"), name
    assert all(m in subs["track"].format_help() for m in cli.TRACK_MODELS)
    from studies.tune.suites import suite_names

    tune_help = flat(subs["tune"].format_help())
    for name in (*suite_names(), *cli.PLANNER_NAMES, *cli.SOLVER_NAMES):
        assert name in tune_help, name
    compare_help = flat(subs["compare"].format_help())
    assert all(name in compare_help for name in (*cli.PLANNER_NAMES, *cli.SOLVER_NAMES))


def test_optional_modules_are_the_pyproject_extras():
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"
    ]
    for module, (dist, extra) in OPTIONAL_MODULES.items():
        names = [d.split(">")[0].split("=")[0].split("<")[0].strip() for d in extras[extra]]
        assert dist in names, (module, dist, extra)


def test_missing_extra_message_names_the_extra():
    msg = missing_extra_message("bench", "skfuzzy.control")
    assert msg is not None
    assert msg.startswith("auvoa bench needs the bench extra: pip install 'auvoa[bench]'")
    assert missing_extra_message("run", "numpy") is None


BLOCK_SKFUZZY = "import sys\nsys.modules['skfuzzy'] = None"


@pytest.mark.parametrize("args", [("bench", "--quick"), ("bench", "--quick", "--only", "fuzzy")])
def test_bench_without_the_extra_is_one_line(args):
    # The full run checks before starting; `--only fuzzy` meets the import inside the benchmark.
    r = _auvoa(*args, pre=BLOCK_SKFUZZY)
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1, r.stderr
    assert "auvoa bench needs the bench extra: pip install 'auvoa[bench]'" in r.stderr
    assert "Traceback" not in r.stderr
    assert r.stdout == ""


def test_scenario_list_is_aligned_and_fits():
    rows = [("a", "short."), ("a-much-longer-id", "word " * 80), ("b", "")]
    text = cli.format_scenarios(rows, long=False, width=80)
    lines = text.splitlines()
    assert len(lines) == 3
    assert all(len(line) <= 80 for line in lines)
    starts = {line.index(line.split()[1]) for line in lines[:2]}
    assert starts == {len("a-much-longer-id") + 2}  # one description column
    assert lines[1].endswith("...")
    wrapped = cli.format_scenarios(rows, long=True, width=80).splitlines()
    assert len(wrapped) > 3 and all(len(line) <= 80 for line in wrapped)
    assert " ".join(" ".join(wrapped[1:-1]).split()[1:]) == " ".join(("word " * 80).split())


def test_registered_scenarios_list():
    r = _auvoa("scenarios")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert len(lines) > 10
    col = {len(line) - len(line[len(line.split()[0]) :].lstrip()) for line in lines}
    assert len(col) == 1  # every description starts in the same column
    assert all(len(line) <= 100 for line in lines)
    assert "a accelerating" not in r.stdout


def test_family_descriptions_read_as_english():
    from toolkit.scenarios.families import make_case

    texts = {make_case("maneuvering", seed=0, index=i).description for i in range(12)}
    assert len(texts) == 3  # the three kinds of manoeuvre
    assert not any(" a accelerating" in t or " a turn " in t for t in texts)


def test_metrics_from_python_name_the_solver():
    import solvers
    from toolkit.planners.scd_sapf import ScdSapfPlanner
    from toolkit.planners.tapf import TapfPlanner
    from toolkit.scenarios import make
    from toolkit.simulation import run_episode

    spec = make("paper-s5", {"t_max": 3.0})
    ep = run_episode(spec, ScdSapfPlanner(None, solvers.get_minimizer("sa")), seed=0)
    assert ep.metrics.solver == "sa"
    assert run_episode(spec, TapfPlanner(None), seed=0).metrics.solver is None


def test_episode_figure_is_a_matplotlib_figure():
    from matplotlib.figure import Figure

    from studies.episodes import simulate
    from studies.plots import episode_figure, episode_png

    ep, _ = simulate("paper-s5", planner="tapf", scenario_overrides={"t_max": 3.0})
    fig = episode_figure(ep)
    assert isinstance(fig, Figure)
    assert fig.axes[0].get_xlabel() == "x (m)"
    png = episode_png(ep, dpi=50)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert png == episode_png(ep, dpi=50)  # deterministic bytes

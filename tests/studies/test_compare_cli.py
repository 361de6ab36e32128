"""``auvoa compare``: flags and configs, one JSON object with --json, one-line errors."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from studies.sweep.cli import add_family_arguments, cmd_scenarios_family, register_compare
from toolkit.errors import ConfigError
from toolkit.scenarios import make


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="auvoa")
    register_compare(p.add_subparsers(dest="command", required=True))
    return p


@pytest.fixture
def main():
    """What ``auvoa`` does with a subcommand: parse, then call ``args.func(args)``."""

    def run(argv: list[str]) -> int:
        args = _parser().parse_args(argv)
        return int(args.func(args))

    return run


def test_compare_from_flags_prints_one_json_object_and_plots(main, tmp_path: Path, capsys):
    out = tmp_path / "r.parquet"
    argv = [
        "compare",
        "--planners",
        "tapf",
        "--scenarios",
        "paper-s4,paper-s5",
        "--seeds",
        "2",
        "--out",
        str(out),
        "--json",
        "--plot",
        "--baseline",
        "tapf",
    ]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["tasks"] == {"total": 4, "ran": 4, "skipped": 0, "failed": 0}
    (v,) = doc["summary"]["variants"]
    assert v["variant"] == "tapf" and v["n"] == 4
    png = Path(doc["plot"])
    assert png == out.with_suffix(".png") and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["tasks"]["skipped"] == 4


def test_compare_from_config_with_flag_overrides(main, tmp_path: Path, capsys):
    cfg = tmp_path / "s.toml"
    cfg.write_text(
        'name = "s"\nplanners = ["tapf"]\nscenarios = ["paper-s4"]\nseeds = 1\nout = "o.parquet"\n'
        '[[variants]]\nname = "k10"\nplanner = "tapf"\nplanner_params = {k_rep = 10.0}\n'
    )
    assert (
        main(["compare", "--config", str(cfg), "--seeds", "2", "--baseline", "tapf", "--quiet"])
        == 0
    )
    text = capsys.readouterr().out
    assert "study s: 4 episodes" in text and "Paired differences (variant - tapf" in text
    assert (tmp_path / "o.parquet").exists()


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--planners", "nope", "--scenarios", "paper-s4"], "field 'planners.0': value 'nope'"),
        (
            ["--planners", "tapf", "--scenarios", "paper-s4", "--config", "missing.toml"],
            "file not found",
        ),
        (["--planners", "tapf"], "empty grid"),
        (
            ["--planners", "tapf", "--scenarios", "paper-s4", "--solvers", "nope"],
            "field 'solvers.0': value 'nope'",
        ),
    ],
)
def test_bad_input_is_one_line_config_error(main, tmp_path: Path, argv, needle):
    # The auvoa entry point prints this line and exits with status 2.
    with pytest.raises(ConfigError) as info:
        main(["compare", *argv, "--quiet", "--out", str(tmp_path / "r.parquet")])
    assert needle in str(info.value) and "\n" not in str(info.value)


def test_family_writer_command(tmp_path: Path, capsys):
    import argparse

    p = argparse.ArgumentParser()
    add_family_arguments(p)
    args = p.parse_args(
        ["--family", "noisy", "--seed", "2", "--count", "2", "--out", str(tmp_path)]
    )
    assert cmd_scenarios_family(args) == 0
    paths = capsys.readouterr().out.split()
    assert len(paths) == 2
    assert make(paths[1]) == make("family:noisy/seed=2/index=1")


def test_cli_module_names_every_executor():
    from studies.sweep.cli import EXECUTOR_NAMES
    from studies.sweep.executors import EXECUTORS

    assert EXECUTOR_NAMES == EXECUTORS


# --------------------------------------------------------------------------- run == compare
#: The numbers of an episode that ``auvoa run`` and ``auvoa compare`` must agree on.
SAME = ("success", "tracking_time_s", "min_clearance_m", "max_yaw_rate_radps", "tracker", "reading")
PAPER = ("paper-s1", "paper-s2", "paper-s3", "paper-s4", "paper-s5")
FAMILIES = (
    "family:head-on/seed=0/index=0",
    "family:crossing-port/seed=0/index=0",
    "family:overtaking/seed=0/index=0",
)


def _run_vs_compare(tmp_path: Path, planner: str, scenarios: tuple[str, ...], reading):
    """``auvoa run X --planner P --seed 0 --json`` for each X beside the rows of one
    ``auvoa compare --planners P --scenarios X,... --seeds 1``."""
    import io
    from contextlib import redirect_stdout

    import pandas as pd

    from studies.cli import main as auvoa

    flag = [] if reading is None else ["--reading", reading]
    out = tmp_path / f"{planner}-{reading}.parquet"
    argv = ["compare", "--planners", planner, "--scenarios", ",".join(scenarios), "--seeds", "1"]
    buf = io.StringIO()
    with redirect_stdout(buf):
        assert auvoa([*argv, *flag, "--out", str(out), "--quiet", "--json"]) == 0
    rows = pd.read_parquet(out).set_index("scenario")
    for x in scenarios:
        buf = io.StringIO()
        with redirect_stdout(buf):
            assert auvoa(["run", x, "--planner", planner, "--seed", "0", "--json", *flag]) == 0
        ran = json.loads(buf.getvalue())
        row = rows.loc[x]
        got = {k: (None if pd.isna(row[k]) else row[k]) for k in SAME}
        assert {k: ran[k] for k in SAME} == got, (planner, x, reading)
        assert ran["reading"] == (reading or "primary") and ran["tracker"] == "imm-igauss"


@pytest.mark.parametrize(
    ("planner", "scenarios", "reading"),
    [
        ("tapf", ("paper-s4",), None),
        ("tapf", ("paper-s4",), "none"),
        ("sbmpc", ("family:head-on/seed=0/index=0",), None),
    ],
)
def test_run_equals_the_matching_compare_row(tmp_path: Path, planner, scenarios, reading):
    # paper-s4 with TAPF is the case: the primary reading and the file as written
    # give different episodes, and run and compare agree under each.
    _run_vs_compare(tmp_path, planner, scenarios, reading)


@pytest.mark.slow
@pytest.mark.parametrize("reading", [None, "none"])
@pytest.mark.parametrize("planner", ["scd-sapf", "tapf", "sbmpc"])
def test_run_equals_compare_on_the_paper_and_family_matrix(tmp_path: Path, planner, reading):
    _run_vs_compare(tmp_path, planner, PAPER + FAMILIES, reading)


def test_compare_refuses_a_too_coarse_step_before_any_episode(tmp_path: Path, capsys) -> None:
    """A variant whose step is too coarse for its hull (the issue's dt = 1 s, one sub-step,
    one RK4 step under the Eq. 2 plant) is refused once, up front: exit 2, one line naming the
    variant, the scenario and the largest stable step; no result file, no journal."""
    from studies.cli import main as auvoa

    cfg = tmp_path / "coarse.toml"
    cfg.write_text(
        'planners = ["tapf"]\nscenarios = ["paper-s4"]\nsim = { substeps = 1 }\n'
        '[[conditions]]\nname = "eq1"\n'
        '[[conditions]]\nname = "eq2-coarse"\n'
        'scenario_overrides = { "vehicle.plant" = "eq2", "dt" = 1.0, "vehicle.rk4_steps" = 1 }\n'
    )
    out = tmp_path / "r.parquet"
    assert auvoa(["compare", "--config", str(cfg), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for word in ("tapf@eq2-coarse", "paper-s4", "sim.substeps", "largest stable step"):
        assert word in err, (word, err)
    assert not list(tmp_path.glob("r.parquet*"))

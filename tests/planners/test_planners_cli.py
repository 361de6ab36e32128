"""Every planner runs every paper scenario through ``auvoa run --json``, and its parameters are
settable (and validated) with ``--set planner.NAME=value``."""

import json
import subprocess
import sys

import pytest

from studies.cli import main
from studies.factory import planner_names

PLANNERS = ("tapf", "scd-sapf", "vo", "dwa", "sbmpc")
SCENARIOS = tuple(f"paper-s{n}" for n in range(1, 6))


def auvoa(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "studies.cli", *args], capture_output=True, text=True, timeout=600
    )


def _run(scenario: str, planner: str, capsys=None) -> dict:
    """One ``auvoa run --json``: in this process when ``capsys`` is given, else a subprocess."""
    if capsys is None:
        r = auvoa("run", scenario, "--planner", planner, "--json")
        assert r.returncode == 0, r.stderr
        out = r.stdout
    else:
        assert main(["run", scenario, "--planner", planner, "--json"]) == 0
        out = capsys.readouterr().out
    m = json.loads(out)
    assert m["scenario"] == scenario and m["planner"] == planner
    assert m["steps"] > 0
    return m


def test_every_planner_is_registered():
    assert set(PLANNERS) <= set(planner_names())


@pytest.mark.parametrize("planner", ["vo", "dwa", "sbmpc"])
def test_new_planners_run_the_collinear_scenario(planner, capsys):
    _run("paper-s2", planner, capsys)


@pytest.mark.slow
@pytest.mark.parametrize("planner", PLANNERS)
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_every_planner_runs_every_paper_scenario(scenario, planner):
    _run(scenario, planner)


@pytest.mark.parametrize(
    "planner,key,value",
    [("vo", "horizon_s", "4.0"), ("dwa", "weights.clearance", "0.1"),
     ("sbmpc", "speed_factors", "[0.5, 1.0]")],
)  # fmt: skip
def test_parameters_are_settable(planner, key, value, tmp_path, capsys):
    out = tmp_path / "ep"
    args = ["run", "paper-s5", "--planner", planner, "--set", f"planner.{key}={value}"]
    assert main([*args, "--out", str(out)]) == 0
    text = (out / "config.toml").read_text()
    assert key.split(".")[-1] in text
    header = (out / "trajectory.csv").read_text().splitlines()[0]
    assert "info." in header  # the planner's per-step info is recorded


@pytest.mark.parametrize(
    "planner,setting",
    [("vo", "planner.horizon_s=-1"), ("dwa", "planner.n_headings=0"),
     ("sbmpc", "planner.speed_factors=[2.0]"), ("vo", "planner.no_such=1")],
)  # fmt: skip
def test_bad_parameters_exit_2_with_one_line(planner, setting, capsys):
    assert main(["run", "paper-s4", "--planner", planner, "--set", setting]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert setting.split("=")[0].removeprefix("planner.") in err


def test_the_cli_process_runs_a_new_planner():
    _run("paper-s5", "sbmpc")


@pytest.mark.parametrize("planner", ["vo", "dwa", "sbmpc"])
def test_default_tuning_space_resolves(planner):
    # load_tune builds the planner at the low end, middle and high end of every range.
    from studies.tune.config import load_tune

    cfg = load_tune(None, overrides={"planner": planner, "suite": "smoke", "trials": 1})
    assert cfg.solver is None
    assert {p.name.split(".")[0] for p in cfg.space} == {"planner"}


@pytest.mark.parametrize("planner", ["vo", "dwa", "sbmpc"])
def test_shipped_tuning_configs_load(planner):
    from pathlib import Path

    from studies.tune.config import load_tune

    root = Path(__file__).resolve().parents[2]
    cfg = load_tune(root / "studies" / "configs" / "tune" / f"{planner}.toml")
    assert cfg.planner == planner and cfg.suite == "families-small"


def test_bench_reports_every_planner_step():
    from studies.bench import planners
    from studies.bench.runner import collect

    assert collect()["planner_steps"] is planners.bench_planner_steps
    assert {name for _, name, _ in planners.PLANNERS} == set(PLANNERS)

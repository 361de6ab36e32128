"""Every command starts from the run spec's one set of defaults: what the primary reproduction uses."""

import json

from studies.cli import main
from studies.reproduce.runs import TRACKER
from studies.spec import DEFAULTS, resolve


def test_run_defaults_to_scd_sapf_with_the_reproduction_tracker():
    res = resolve("paper-s4").settings
    assert res.planner == "scd-sapf" and res.solver == "sa" and res.reading == "primary"
    assert res.tracker_model == TRACKER["model"] == DEFAULTS["tracker"]["model"] == "imm-igauss"
    res = resolve("paper-s4", planner="tapf", sets=["tracker.model=cv"]).settings
    assert res.planner == "tapf" and res.tracker_model == "cv"
    # The primary reading's TAPF parameters, below the user's own.
    assert res.planner_params["attraction"] == "unit"
    res = resolve("paper-s4", planner="tapf", sets=["planner.attraction=linear"]).settings
    assert res.planner_params["attraction"] == "linear"
    assert resolve("paper-s4", reading="none").scenario == resolve_file("paper-s4")


def resolve_file(name):
    from toolkit.scenarios import make

    return make(name)


def test_python_api_compare_and_tune_share_the_defaults():
    from studies.sweep.config import resolve_study
    from studies.tune.config import resolve_tune

    run = resolve("paper-s4").settings
    study = resolve_study({"planners": ["scd-sapf"], "scenarios": ["paper-s4"]}, source="x")
    (variant,) = study.variants
    assert variant.settings == run
    tune = resolve_tune({"suite": "smoke", "trials": 1}, source="x")
    assert tune.base_settings == run


def _track(capsys, *args):
    assert main(["track", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_track_defaults_to_the_section_4_2_page_reading(capsys):
    default = _track(capsys, "motion-3")
    assert default["model"] == "imm-igauss"
    explicit = _track(capsys, "motion-3", "--model", "imm-igauss", "--continuity", "continuous")
    assert default == explicit
    # The rows as printed teleport the target: the page rejects that reading.
    restart = _track(capsys, "motion-3", "--continuity", "restart")
    assert restart["rmse_x"] > 2 * default["rmse_x"]

"""`auvoa run` and `auvoa track` default to what the primary reproduction uses."""

import json

from studies.cli import main
from studies.reproduce.runs import TRACKER
from studies.runconfig import resolve


def test_run_defaults_to_scd_sapf_with_the_reproduction_tracker():
    res = resolve("paper-s4")
    assert res.planner == "scd-sapf"
    assert res.tracker.model == TRACKER["model"] == "imm-igauss"
    res = resolve("paper-s4", planner="tapf", sets=["tracker.model=cv"])
    assert res.planner == "tapf" and res.tracker.model == "cv"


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

"""The reproduction's episodes are run specs: the same settings ``auvoa run`` resolves."""

from __future__ import annotations

import pytest


@pytest.mark.parametrize(("planner", "scenario"), [("tapf", "paper-s4"), ("scd-sapf", "paper-s1")])
def test_reproduce_runs_what_auvoa_run_resolves_under_the_primary_reading(planner, scenario):
    from studies.reproduce.readings import primary_reading
    from studies.reproduce.runs import settings_for
    from studies.spec import for_scenario, resolve

    ours = for_scenario(settings_for(planner, primary_reading(), scenario), scenario, 0)
    cli = resolve(scenario, planner=planner)  # auvoa run SCENARIO --planner P (primary reading)
    assert ours.scenario == cli.scenario
    for part in ("planner", "solver", "planner_params", "solver_options", "tracker", "sim"):
        assert getattr(ours.settings, part) == getattr(cli.settings, part), part
    # The reading is spelled out in the reproduction's settings, named by the CLI's.
    assert (ours.settings.reading, cli.settings.reading) == ("none", "primary")


def test_a_runs_own_parameters_go_over_the_readings():
    from studies.reproduce.readings import primary_reading
    from studies.reproduce.runs import settings_for

    r = primary_reading()
    st = settings_for("tapf", r, k_rep=10.0)
    assert st.planner_params["k_rep"] == 10.0
    assert st.planner_params["attraction"] == r.tapf_attraction
    with pytest.raises(ValueError, match="k_rep"):
        settings_for("tapf", r, k_rep=-1.0)

"""Finite but absurd planner settings (issue 27) are refused before the episode: exit 2 and
one line on stderr naming the field and the value."""

import pytest

from studies.cli import main

CASES = [
    ("sbmpc", "planner.k_coll=1e308", "planner.k_coll"),
    ("sbmpc", "planner.n_steps=true", "planner.n_steps"),
    ("sbmpc", "planner.course_offsets_deg=" + repr([0.0] * 4000), "planner.course_offsets_deg"),
    ("sbmpc", "planner.safety.margin=1e300", "planner.safety.margin"),
    ("dwa", "planner.n_steps=true", "planner.n_steps"),
    ("dwa", ("planner.n_steps=1000", "planner.n_headings=721"), "planner.n_headings"),
    ("dwa", "planner.weights.heading=1e300", "planner.weights.heading"),
    ("vo", "planner.n_headings=true", "planner.n_headings"),
    ("vo", "planner.safety.margin=1e300", "planner.safety.margin"),
]


@pytest.mark.parametrize("planner,setting,field", CASES)
def test_refused_with_one_line_naming_the_field(planner, setting, field, capsys):
    sets = [setting] if isinstance(setting, str) else list(setting)
    args = [a for s in sets for a in ("--set", s)]
    code = main(["run", "paper-s4", "--planner", planner, *args, "--json"])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and field in lines[0], err

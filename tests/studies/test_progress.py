"""Progress on stderr: one line per section off a terminal; notes only on the bar."""

import io

import pytest

from studies.progress import Progress, note


def test_plain_lines_one_per_section_and_notes_are_silent():
    buf = io.StringIO()
    with Progress(3, "auvoa reproduce", stream=buf) as p:
        assert not p.bar  # a StringIO is not a terminal
        p.section("a.md")
        note("paper-s1 TAPF seed 0")
        p.section("b.md")
        p.section("c.md")
    assert buf.getvalue().splitlines() == [
        "auvoa reproduce: [1/3] a.md",
        "auvoa reproduce: [2/3] b.md",
        "auvoa reproduce: [3/3] c.md",
    ]
    assert p.done == 3


def test_bar_counts_sections_and_shows_notes():
    buf = io.StringIO()
    with Progress(2, "auvoa reproduce", stream=buf, bar=True) as p:
        p.section("a.md")
        note("paper-s4 SCD-SAPF seed 0")
        p.section("b.md")
    out = buf.getvalue()
    assert "2/2" in out and "paper-s4 SCD-SAPF seed 0" in out


def test_note_without_progress_does_nothing_and_bad_total():
    note("nobody listens")
    with pytest.raises(ValueError, match="total"):
        Progress(-1, "x")

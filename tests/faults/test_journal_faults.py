"""Tuning journals (issue 27): a corrupt journal is one line naming its path; a symlink
planted at the journal's name is refused, never followed."""

from __future__ import annotations

import pytest


@pytest.mark.parametrize("junk", [b"\xff\xfe\x00garbage\n", b"not json at all\n{}\n"])
def test_a_corrupt_journal_names_its_path(cli, tmp_path, junk):
    (tmp_path / "t.log").write_bytes(junk)
    r = cli("tune", "--planner", "tapf", "--storage", "t.log", "--trials", "1", cwd=tmp_path)
    line = r.one_error("t.log")
    assert "codec can't decode" not in line.split("(")[0]
    assert (tmp_path / "t.log").read_bytes() == junk  # left as it was, for the user to look at


def test_a_symlink_at_the_journal_name_is_not_followed(cli, tmp_path):
    victim = tmp_path / "victim"
    victim.write_bytes(b"someone else's file\n")
    (tmp_path / "t.log").symlink_to(victim)
    r = cli("tune", "--planner", "tapf", "--storage", "t.log", "--trials", "1", cwd=tmp_path)
    r.one_error("t.log", "symbolic link")
    assert victim.read_bytes() == b"someone else's file\n"

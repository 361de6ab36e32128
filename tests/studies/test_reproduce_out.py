"""Where `auvoa reproduce` writes, and that it checks before the long work."""

import subprocess
import sys
from pathlib import Path

from studies.reproduce.main import default_out


def test_default_out_inside_a_checkout_is_its_docs(tmp_path: Path):
    (tmp_path / "mkdocs.yml").write_text("site_name: x\n")
    (tmp_path / "studies" / "reproduce").mkdir(parents=True)
    sub = tmp_path / "studies"
    assert default_out(tmp_path) == tmp_path.resolve() / "docs" / "reproduction"
    assert default_out(sub) == tmp_path.resolve() / "docs" / "reproduction"


def test_default_out_elsewhere_is_local_reproduction(tmp_path: Path):
    (tmp_path / "docs").mkdir()  # a docs/ tree of someone else's project is not ours
    assert default_out(tmp_path) == tmp_path.resolve() / "reproduction"


def test_cli_refuses_an_unwritable_out_at_once(tmp_path: Path):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")  # a directory cannot be made under a file, even by root
    r = subprocess.run(
        [sys.executable, "-m", "studies.cli", "reproduce", "--quick", "--out", str(blocker / "x")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "--out" in r.stderr and "Traceback" not in r.stderr
    assert r.stdout == ""

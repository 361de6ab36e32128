"""The quickstart's Python block runs as written and shows the episode `auvoa run` shows."""

from __future__ import annotations

import contextlib
import io
import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def python_block(page: Path, section: str) -> str:
    """The first ```python block after the heading ``section`` of a Markdown page."""
    text = page.read_text()
    start = text.index(f"\n## {section}\n")
    m = re.search(r"```python\n(.*?)```", text[start:], re.S)
    assert m, f"no python block under {section!r} in {page}"
    return m.group(1)


def test_quickstart_python_block_runs_as_written(tmp_path: Path, monkeypatch):
    code = python_block(ROOT / "docs" / "quickstart.md", "From Python")
    assert 8 <= len([ln for ln in code.splitlines() if ln.strip()]) <= 16  # "about ten lines"
    monkeypatch.chdir(tmp_path)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "quickstart.md", "exec"), {"__name__": "__quickstart__"})
    printed = out.getvalue().split()
    # The comment on the print line shows what it prints; the docs must not drift from it.
    shown = re.search(r"print\(.*\)\s*#\s*(.*)", code).group(1).split()
    assert len(printed) == len(shown)
    for got, doc in zip(printed, shown, strict=True):
        assert got.startswith(doc.removesuffix("...")), (got, doc)
    png = tmp_path / "paper-s4.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    # The same episode as the quickstart's first command, `auvoa run paper-s4`.
    r = subprocess.run(
        [sys.executable, "-m", "studies.cli", "run", "paper-s4", "--json"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    cli = json.loads(r.stdout)
    assert cli["planner"] == "scd-sapf" and cli["solver"] == printed[3]
    assert [str(cli["success"]), str(cli["tracking_time_s"]), str(cli["min_clearance_m"])] == (
        printed[:3]
    )

"""`auvoa reproduce --quick` regenerates every reproduction page with verdicts (the CI run)."""

import subprocess
import sys
from pathlib import Path


def test_reproduce_quick_writes_pages_with_verdicts(tmp_path: Path):
    out = tmp_path / "repro"
    r = subprocess.run(
        [sys.executable, "-m", "studies.cli", "reproduce", "--quick", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    for name in ("section-4-1.md", "section-4-3.md", "parameters.md"):
        assert (out / name).exists(), name
    s43 = (out / "section-4-3.md").read_text()
    for table in ("Table 10", "Table 12", "Table 14"):
        assert table in s43
    assert "101.145" in s43 and "42.756" in s43  # the paper's values beside ours
    for text in ((out / "section-4-1.md").read_text(), s43):
        assert "reproduced" in text or "partly" in text
    assert list((out / "img").glob("*.png"))

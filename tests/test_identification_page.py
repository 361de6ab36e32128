"""The identification page's command (studies.identify)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from studies import identify


def test_bad_output_directory_exits_2_before_any_work(tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        identify.main(["--out", str(tmp_path / "missing" / "id.md")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing" in err[0]
    assert not (tmp_path / "missing").exists()


def test_use_rows_histogram_and_cannot_serve_share() -> None:
    speeds = np.array([0.3, 0.9, 1.1, 2.1])
    # single heading deg, single m, scheduled deg, scheduled m
    errors = np.array([[10.0, 0.2, 3.0, 0.1], [4.0, 0.2, 3.0, 0.2], [3.0, 0.1, 3.0, 0.1],
                       [9.0, 0.3, 8.0, 0.4]])  # fmt: skip
    hist, err = identify.use_rows([identify.HullUse("remus100", speeds, errors)])
    assert hist[0][:2] == ["`remus100`", "4"]
    assert hist[0][2:12] == ["0.0", "25.0", "0.0", "25.0", "25.0", "0.0", "0.0", "0.0", "25.0",
                             "0.0"]  # fmt: skip
    assert err[0][-1] == "25.0"  # only the first step: 10 > 3 + 2 and 10 > 1.5 x 3


@pytest.mark.slow
def test_quick_page_writes_its_three_files(tmp_path: Path) -> None:
    out = tmp_path / "id.md"
    rc = identify.main(
        ["--quick", "--out", str(out), "--figure", str(tmp_path / "a.png"),
         "--speed-figure", str(tmp_path / "b.png")]
    )  # fmt: skip
    assert rc == 0
    text = out.read_text()
    assert "### The fit per speed" in text and "cannot serve" in text
    for hull in ("remus100", "remus100-strip", "remus100-fossen"):
        assert f"| `{hull}` | 0.25 |" in text
    assert (tmp_path / "a.png").stat().st_size > 0 and (tmp_path / "b.png").stat().st_size > 0

"""The tracking benchmarks run and report the runner's fields (no timing is asserted)."""

from __future__ import annotations

import math

import pytest

from studies.bench import tracking as B

REQUIRED = ("ours_ms", "peer", "peer_ms", "speedup", "target")


def test_registry() -> None:
    assert set(B.BENCHMARKS) == {"fuzzy", "kalman", "imm", "singer", "predict_n", "imm-kernel"}


@pytest.mark.parametrize("name", ["imm", "singer", "predict_n", "imm-kernel"])
def test_quick_benchmarks_report_fields(name: str) -> None:
    r = B.BENCHMARKS[name](True)
    assert all(k in r for k in REQUIRED)
    assert r["ours_ms"] > 0 and math.isfinite(r["ours_ms"])
    if r["peer_ms"] is not None:
        assert r["speedup"] == pytest.approx(r["peer_ms"] / r["ours_ms"])
    if name == "singer":
        assert r["first_step_agrees"]  # the two filters run the same model

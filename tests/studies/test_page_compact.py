"""The compact planners-page layout: one row per variant first, the rest folded, and a figure
whose axes follow the bulk of the points."""

from studies.sweep.summary import (
    _robust_limits,
    format_compact,
    plot_compact,
    scenario_group,
    summarize,
)


def _row(variant, scenario, success, t, clear):
    return {
        "variant": variant, "planner": variant, "solver": None, "scenario": scenario, "seed": 0,
        "success": success, "captured": success, "collision": not success, "deadlock": False,
        "tracking_time_s": t if success else None, "min_clearance_m": clear,
        "max_accel_mps2": 0.5, "max_yaw_rate_radps": 0.4, "path_length_m": 50.0, "steps": 100,
        "final_time_s": 50.0, "solver_failures": 0, "solver_max_consecutive_failures": 0,
    }  # fmt: skip


ROWS = [
    _row("a", "family:imazu/seed=0/index=0", True, 50.0, 1.0),
    _row("a", "family:imazu/seed=0/index=1", True, 52.0, 1.1),
    _row("a", "paper-s1", True, 90.0, 0.9),
    _row("b", "family:imazu/seed=0/index=0", False, None, -0.3),
    _row("b", "family:imazu/seed=0/index=1", True, 51.0, 1.2),
    _row("b", "paper-s1", True, 900.0, 1.0),
]


def test_groups():
    assert scenario_group("family:imazu/seed=0/index=4") == "Imazu"
    assert scenario_group("family:imazu/seed=2/index=4") == "Imazu perturbed"
    assert scenario_group("paper-s3") == "paper" and scenario_group("paper-s5-noisy") == "other"
    assert scenario_group("static-three-discs") == "static"


def test_compact_table_first_and_the_rest_folded():
    text = format_compact(summarize(ROWS), ROWS)
    head, _, folded = text.partition("<details>")
    assert "| `a` |" in head and "| `b` |" in head
    assert "2/2" in head and "1/2" in head  # Imazu k/n of a and b
    assert "-0.30" in head  # b's worst clearance
    assert "<table>" in folded and "family:imazu/seed=0/index=0" in folded
    assert "| family:imazu" not in folded  # rendered as HTML, not Markdown


def test_one_outlier_does_not_flatten_the_axis(tmp_path):
    vals = [50.0, 51.0, 52.0, 53.0, 54.0, 55.0, 56.0, 57.0, 58.0, 59.0, 60.0, 61.0, 62.0,
            63.0, 64.0, 65.0, 66.0, 67.0, 68.0, 69.0, 900.0]  # fmt: skip
    lo, hi = _robust_limits(vals)
    assert lo >= 50.0 and hi < 200.0
    p = plot_compact(summarize(ROWS), ROWS, tmp_path / "f.png")
    assert p.read_bytes()[:4] == b"\x89PNG"

"""Summaries per scenario; deterministic duplicates are one sample, reported as such."""

from __future__ import annotations

import json
import math

import pytest

from studies.sweep.summary import distinct, format_summary, summarize


def row(variant, scenario, seed, *, success=True, tt=10.0, yaw=1.0, clear=0.5, wall=1.0):
    return {
        "variant": variant,
        "planner": variant,
        "solver": None,
        "scenario": scenario,
        "seed": seed,
        "success": success,
        "captured": success,
        "collision": not success,
        "deadlock": False,
        "tracking_time_s": tt if success else None,
        "max_yaw_rate_radps": yaw,
        "min_clearance_m": clear,
        "steps": 40,
        "step_time_ms_median": wall,  # wall time: differs between identical episodes
    }


ROWS = [
    # "det" on scenario "calm": three seeds, one identical episode (wall times differ).
    *(row("det", "calm", s, wall=1.0 + s) for s in range(3)),
    # "det" on "noisy": every seed its own episode.
    row("det", "noisy", 0, tt=11.0),
    row("det", "noisy", 1, tt=13.0),
    row("det", "noisy", 2, success=False, clear=-0.2),
    # "sto" differs on every seed everywhere.
    *(row("sto", "calm", s, tt=9.0 + s, yaw=0.5 + 0.1 * s) for s in range(3)),
    *(row("sto", "noisy", s, tt=12.0 + s, clear=0.7 + 0.1 * s) for s in range(3)),
]


def test_identical_episodes_under_other_seeds_count_once():
    assert len(distinct(ROWS)) == 1 + 3 + 3 + 3
    s = summarize(ROWS, variant_order=["det", "sto"], baseline="det")
    det, sto = s["variants"]
    assert (det["n"], det["distinct"]) == (6, 4) and (sto["n"], sto["distinct"]) == (6, 6)
    assert det["success"]["k"] == 3 and det["success"]["rate"] == pytest.approx(3 / 4)
    # The pooled mean weights the deterministic episode once, not three times.
    assert det["tracking_time_s"]["mean"] == pytest.approx((10.0 + 11.0 + 13.0) / 3)
    assert det["tracking_time_s"]["n"] == 3
    json.dumps(s, allow_nan=False)


def test_per_scenario_cells_flag_determinism():
    s = summarize(ROWS, variant_order=["det", "sto"])
    cells = {(c["scenario"], c["variant"]): c for c in s["scenarios"]}
    assert list(cells) == [("calm", "det"), ("calm", "sto"), ("noisy", "det"), ("noisy", "sto")]
    calm = cells[("calm", "det")]
    assert calm["deterministic"] and (calm["n"], calm["distinct"]) == (3, 1)
    # A deterministic outcome is a fact: no interval around it.
    assert calm["success"] == {"rate": 1.0, "lo": None, "hi": None, "k": 1}
    assert not cells[("noisy", "det")]["deterministic"]
    assert cells[("noisy", "det")]["success"]["k"] == 2
    assert not cells[("calm", "sto")]["deterministic"]
    assert cells[("noisy", "sto")]["min_clearance_m"]["mean"] == pytest.approx(0.8)
    assert cells[("noisy", "sto")]["min_clearance_m"]["lo"] < 0.8


def test_pairs_of_repeated_episodes_count_once():
    rows = [*(row("det", "calm", s) for s in range(3)), *(row("alt", "calm", s) for s in range(3))]
    rows += [row("det", "noisy", s, tt=10.0 + s) for s in range(2)]
    rows += [row("alt", "noisy", s, tt=12.0 + 2 * s) for s in range(2)]
    (d,) = summarize(rows, variant_order=["det", "alt"], baseline="det")["paired"]
    assert (d["pairs"], d["paired_rows"]) == (3, 5)
    assert d["tracking_time_s"]["mean"] == pytest.approx((0.0 + 2.0 + 3.0) / 3)


def test_missing_values_from_pandas_compare_equal():
    a, b = row("v", "s", 0, success=False), row("v", "s", 1, success=False)
    b["tracking_time_s"] = math.nan  # what a parquet round trip gives for None
    assert len(distinct([a, b])) == 1


def test_printed_summary_names_the_duplicates():
    text = format_summary(summarize(ROWS, variant_order=["det", "sto"], baseline="det"))
    assert "| calm | det | 1 of 3 (deterministic) | 1.00 |" in text
    assert "| noisy | det | 3 | 0.67 [" in text
    assert "1 of 4 cells are deterministic" in text
    assert "All scenarios pooled" in text and "| det | det | – | 4 of 6 |" in text
    assert "| sto | 6 of 6 |" not in text and "| sto | 6 |" in text


# ------------------------------------------------------------------ intervals by quantity
def _spread_rows():
    # Two distinct episodes per variant whose times and yaw rates differ a lot: the Student t
    # interval of two values (t = 12.7) would reach far below zero.
    return [
        row("a", "s", 0, tt=1.0, yaw=0.05, clear=0.1),
        row("a", "s", 1, tt=40.0, yaw=2.0, clear=3.0),
        row("a", "s", 2, success=False, yaw=0.1, clear=-0.5),
        row("b", "s", 0, tt=2.0, yaw=0.2, clear=0.2),
        row("b", "s", 1, success=False, yaw=3.0, clear=-1.0),
        row("b", "s", 2, success=False, yaw=0.1, clear=-0.3),
    ]


def test_non_negative_metric_interval_never_below_zero():
    s = summarize(_spread_rows(), variant_order=["a", "b"], baseline="a")
    entries = [*s["variants"], *s["scenarios"]]
    for e in entries:
        for col in ("tracking_time_s", "max_yaw_rate_radps"):
            c = e[col]
            assert c["method"] == "bootstrap"
            if c["mean"] is not None:
                assert 0.0 <= c["lo"] <= c["mean"] <= c["hi"]
    # The same values under Student t go below zero: the test can fail.
    from studies.stats import mean_ci

    assert mean_ci([1.0, 40.0])[1] < 0.0
    a = s["variants"][0]["tracking_time_s"]
    assert (a["lo"], a["hi"]) == (pytest.approx(1.0), pytest.approx(40.0))


def test_rate_interval_within_unit_range():
    rows = [row("all", "s", k, tt=10.0 + k) for k in range(3)]
    rows += [row("none", "s", k, success=False, clear=-0.1 * (k + 1)) for k in range(3)]
    s = summarize(rows, variant_order=["all", "none"])
    for v in s["variants"]:
        r = v["success"]
        assert 0.0 <= r["lo"] <= r["rate"] <= r["hi"] <= 1.0
    assert s["variants"][0]["success"]["hi"] == pytest.approx(1.0)
    assert s["variants"][1]["success"]["lo"] == pytest.approx(0.0)
    assert s["variants"][0]["success"]["lo"] > 0.0


def test_signed_quantities_keep_student_t():
    from studies.stats import mean_ci

    s = summarize(_spread_rows(), variant_order=["a", "b"], baseline="a")
    clear = s["variants"][0]["min_clearance_m"]
    assert clear["method"] == "t"
    _, lo, hi = mean_ci([0.1, 3.0, -0.5])
    assert (clear["lo"], clear["hi"]) == (pytest.approx(lo), pytest.approx(hi))
    assert clear["lo"] < -0.5  # t may leave the data's range: the clearance is signed
    (d,) = s["paired"]
    for col in ("success", "tracking_time_s", "max_yaw_rate_radps", "min_clearance_m"):
        assert d[col]["method"] == "t"
    diffs = [0.2 - 0.05, 3.0 - 2.0, 0.1 - 0.1]
    assert d["max_yaw_rate_radps"]["lo"] == pytest.approx(mean_ci(diffs)[1])
    assert d["max_yaw_rate_radps"]["lo"] < 0.0  # a difference may be negative


def test_pages_name_the_interval_methods():
    from studies.stats import METHODS
    from studies.sweep.summary import format_compact

    rows = _spread_rows()
    s = summarize(rows, variant_order=["a", "b"], baseline="a")
    for text in (format_summary(s), format_compact(s, rows)):
        assert "success rate: " + METHODS["wilson"] in text
        assert "tracking time, max yaw rate, max acceleration: " + METHODS["bootstrap"] in text
        assert "min clearance: " + METHODS["t"] in text
        assert "paired differences: " + METHODS["t"] in text
    assert format_compact(s, rows).count(METHODS["bootstrap"]) == 1

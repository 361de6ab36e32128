"""The verdict rules of studies.reproduce.claims, on hand-made metrics."""

import math

import pytest

from studies.reproduce.claims import (
    ORDER,
    RUNS,
    TOLERANCE_PP,
    _numeric,
    claims_json,
    planner_claims,
)


def m(
    success=True, collision=False, deadlock=False, t=50.0, yaw=0.5, lateral=1.0, lm=None, stop=None
):
    return {
        "stopped_s": stop,
        "success": success,
        "collision": collision,
        "deadlock": deadlock,
        "local_minimum_s": lm,
        "tracking_time_s": t,
        "max_yaw_rate_radps": yaw,
        "min_clearance_m": -0.1 if collision else 0.5,
        "lateral_offset_m": lateral,
    }


def paper_like() -> dict:
    """Metrics that reproduce every planner claim as the paper states it."""
    runs = {k: [m()] for k in RUNS}
    runs["s1-tapf"] = [m(success=False, deadlock=True, stop=13.0)]
    runs["s2-tapf"] = [m(success=False, deadlock=True, stop=13.0)]
    runs["s3-tapf-k1"] = [m(success=False, collision=True)]
    runs["s3-tapf-k10"] = [m(t=109.3, yaw=1.55)]
    runs["s3-scd"] = [m(t=101.1, yaw=0.45)]
    runs["s4-tapf"] = [m(t=50.15, yaw=1.75)]
    runs["s4-scd"] = [m(t=42.76, yaw=0.43)]
    runs["s5-scd"] = [m(t=25.46)]
    runs["s5n-tapf"] = [m(success=False, collision=True) for _ in range(20)]
    runs["s5n-scd"] = [m(t=26.1) for _ in range(20)]
    return runs


def by_id(runs):
    return {c.id: c for c in planner_claims(runs)}


def test_paper_like_metrics_reproduce_every_planner_claim():
    claims = by_id(paper_like())
    assert set(claims) == set(ORDER) - {"s42-rmse-band", "s42-me-band", "s42-better"}
    assert {c.id: c.verdict for c in claims.values() if c.verdict != "reproduced"} == {}


def test_reversed_ordering_is_not_reproduced():
    runs = paper_like()
    runs["s3-scd"] = [m(t=115.0, yaw=2.0)]
    c = by_id(runs)
    assert c["t10-scd-faster"].verdict == "not reproduced"
    assert c["t10-scd-gentler"].verdict == "not reproduced"
    assert "reversed" in c["t10-scd-faster"].reason


def test_comparison_with_a_collided_run_is_not_comparable():
    runs = paper_like()
    runs["s4-tapf"] = [m(success=False, collision=True, t=60.0, yaw=0.1)]
    c = by_id(runs)
    assert c["t12-time-ratio"].verdict == "not comparable"
    assert c["t12-scd-gentler"].verdict == "not comparable"
    assert c["t12-tapf-succeeds"].verdict == "not reproduced"


def test_deadlock_claim_needs_a_stop():
    """R-deadlock: a collision without a balance is not a deadlock; a balance without a stop
    is partly; a stop before the failure reproduces it; escaping is not reproduced."""
    runs = paper_like()
    runs["s1-tapf"] = [m(success=False, collision=True)]
    assert by_id(runs)["s1-tapf-deadlock"].verdict == "not reproduced"
    runs["s1-tapf"] = [m(success=False, collision=True, lm=13.5)]
    c = by_id(runs)["s1-tapf-deadlock"]
    assert (c.verdict, c.rule) == ("partly", "R-deadlock")
    assert "13.50 s" in c.reason and "no stop" in c.reason and "collision" in c.reason
    runs["s1-tapf"] = [m(success=False, collision=True, lm=13.5, stop=14.0)]
    assert by_id(runs)["s1-tapf-deadlock"].verdict == "reproduced"
    runs["s1-tapf"] = [m(success=True, lm=13.5, stop=14.0)]  # escaped it
    assert by_id(runs)["s1-tapf-deadlock"].verdict == "not reproduced"


@pytest.mark.parametrize(
    ("value", "verdict"),
    [
        (14.7, "reproduced"),
        (14.7 + TOLERANCE_PP, "reproduced"),
        (14.7 + TOLERANCE_PP + 0.1, "partly"),
        (-3.0, "not reproduced"),
        (math.nan, "not comparable"),
    ],
)
def test_one_tolerance_rule(value, verdict):
    assert _numeric(value, 14.7)[0] == verdict


def test_slight_difference_is_a_numeric_claim_over_seeds():
    runs = paper_like()
    runs["s5n-scd"] = [m(t=25.46 * 1.257) for _ in range(20)]  # the +25.7 % of the review
    c = by_id(runs)["t14-slight-difference"]
    assert (c.verdict, c.rule) == ("partly", "R-numeric")
    assert c.ours["noisy_minus_noiseless_pct"]["mean"] == pytest.approx(25.7)


def test_slight_difference_needs_its_interval_inside_the_band():
    """The audit's case: a mean inside the band with single seeds from -25 % to +35 %."""
    runs = paper_like()
    spread = [-24.7, 34.9, 2.4, 2.4] * 5
    runs["s5n-scd"] = [m(t=25.46 * (1 + d / 100)) for d in spread]
    c = by_id(runs)["t14-slight-difference"]
    assert abs(c.ours["noisy_minus_noiseless_pct"]["mean"] - 2.6) < 5
    assert c.verdict == "partly"


def test_tapf_noise_failure_is_a_per_run_outcome_over_seeds():
    runs = paper_like()
    runs["s5n-tapf"] = [m(success=s >= 19, collision=s < 19) for s in range(20)]  # 19/20 fail
    assert by_id(runs)["t14-tapf-fails-noisy"].verdict == "reproduced"
    runs["s5n-tapf"] = [m(success=s >= 6, collision=s < 6) for s in range(20)]  # 6/20 fail
    assert by_id(runs)["t14-tapf-fails-noisy"].verdict == "partly"
    runs["s5n-tapf"] = [m() for _ in range(20)]
    assert by_id(runs)["t14-tapf-fails-noisy"].verdict == "not reproduced"


def test_scd_noisy_success_needs_19_of_20():
    runs = paper_like()
    runs["s5n-scd"] = [m(success=s >= 2, collision=s < 2) for s in range(20)]  # 18/20
    assert by_id(runs)["t14-scd-succeeds"].verdict == "partly"
    runs["s5n-scd"] = [m(success=s >= 1, collision=s < 1) for s in range(20)]  # 19/20
    assert by_id(runs)["t14-scd-succeeds"].verdict == "reproduced"


def test_s2_left_pass_is_not_reproduced():
    runs = paper_like()
    runs["s2-scd"] = [m(lateral=-2.0)]
    c = by_id(runs)["s2-scd-right"]
    assert (c.verdict, c.rule) == ("not reproduced", "R-side")
    assert "reversed" in c.reason


def test_every_record_names_its_rule_and_version():
    from studies.reproduce.rules import RULES, RULES_VERSION

    for c in planner_claims(paper_like()):
        assert c.rule in RULES, c.id
        assert c.rules_version == RULES_VERSION


def test_claims_json_has_no_nan():
    runs = paper_like()
    runs["s4-tapf"] = [m(success=False, collision=True)]
    doc = claims_json(planner_claims(runs), {"command": "test"})
    import json

    json.dumps(doc, allow_nan=False)
    assert doc["counts"]["not comparable"] == 2

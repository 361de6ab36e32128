"""Each pre-registered rule (studies.reproduce.rules) flips a synthetic record at its threshold."""

import math

import numpy as np
import pytest
from scipy import stats

from studies.reproduce import rules
from studies.reproduce.claims import RUNS, planner_claims
from studies.reproduce.rules import (
    SEED_SHARE,
    STOP_DURATION_S,
    STOP_SPEED_MPS,
    TIE_REL,
    TOLERANCE_PP,
)


def m(success=True, collision=False, t=50.0, yaw=0.5, lateral=1.0, lm=None, stop=None):
    return {
        "success": success,
        "collision": collision,
        "deadlock": False,
        "local_minimum_s": lm,
        "stopped_s": stop,
        "tracking_time_s": t,
        "max_yaw_rate_radps": yaw,
        "min_clearance_m": -0.1 if collision else 0.5,
        "lateral_offset_m": lateral,
    }


def base() -> dict:
    runs = {k: [m()] for k in RUNS}
    runs["s1-tapf"] = [m(success=False, collision=True, stop=12.0)]
    runs["s2-tapf"] = [m(success=False, collision=True, stop=12.0)]
    runs["s3-tapf-k1"] = [m(success=False, collision=True)]
    runs["s3-tapf-k10"] = [m(t=109.3, yaw=1.55)]
    runs["s3-scd"] = [m(t=101.1, yaw=0.45)]
    runs["s4-tapf"] = [m(t=50.15, yaw=1.75)]
    runs["s4-scd"] = [m(t=42.76, yaw=0.43)]
    runs["s5-scd"] = [m(t=25.0)]
    runs["s5n-tapf"] = [m(success=False, collision=True) for _ in range(20)]
    runs["s5n-scd"] = [m(t=25.65) for _ in range(20)]
    return runs


def verdict(runs, cid):
    c = {c.id: c for c in planner_claims(runs)}[cid]
    return c.verdict


def test_the_base_record_reproduces_every_planner_claim():
    assert {c.id: c.verdict for c in planner_claims(base()) if c.verdict != "reproduced"} == {}


# ----------------------------------------------------------------------- R-deadlock (stop)
def _speeds(slow_for: float, dt: float = 0.05, speed: float = STOP_SPEED_MPS * 0.99):
    t = np.arange(0.0, 20.0, dt)
    v = np.full_like(t, 1.0)
    v[(t >= 10.0) & (t <= 10.0 + slow_for + 1e-9)] = speed
    return t, v


def test_stop_flips_at_the_stated_duration():
    assert rules.stopped_at(*_speeds(STOP_DURATION_S)) == pytest.approx(10.0)
    assert rules.stopped_at(*_speeds(STOP_DURATION_S - 0.05)) is None


def test_stop_flips_at_the_stated_speed():
    assert rules.stopped_at(*_speeds(3.0, speed=STOP_SPEED_MPS * 0.999)) is not None
    assert rules.stopped_at(*_speeds(3.0, speed=STOP_SPEED_MPS)) is None


def test_deadlock_flips_from_partly_to_reproduced_with_the_stop():
    runs = base()
    runs["s1-tapf"] = [m(success=False, collision=True, lm=13.5, stop=None)]
    assert verdict(runs, "s1-tapf-deadlock") == "partly"
    runs["s1-tapf"] = [m(success=False, collision=True, lm=13.5, stop=13.0)]
    assert verdict(runs, "s1-tapf-deadlock") == "reproduced"
    runs["s1-tapf"] = [m(success=False, collision=True)]
    assert verdict(runs, "s1-tapf-deadlock") == "not reproduced"


# ----------------------------------------------------------------------- R-side
def test_side_flips_at_zero_lateral_offset():
    runs = base()
    runs["s2-scd"] = [m(lateral=0.01)]
    assert verdict(runs, "s2-scd-right") == "reproduced"
    runs["s2-scd"] = [m(lateral=-0.01)]
    assert verdict(runs, "s2-scd-right") == "not reproduced"


# ----------------------------------------------------------------------- R-seeds
@pytest.mark.parametrize(("k", "want"), [(19, "reproduced"), (18, "partly"), (0, "not reproduced")])
def test_seed_share_flips_at_95_percent(k, want):
    assert math.ceil(SEED_SHARE * 20) == 19
    runs = base()
    runs["s5n-scd"] = [m(success=s < k, collision=s >= k, t=25.65) for s in range(20)]
    assert verdict(runs, "t14-scd-succeeds") == want
    runs = base()
    runs["s5n-tapf"] = [m(success=s >= k, collision=s < k) for s in range(20)]
    assert verdict(runs, "t14-tapf-fails-noisy") == want


def test_seeded_success_needs_the_noiseless_run_too():
    runs = base()
    runs["s5-scd"] = [m(success=False, collision=True)]
    assert verdict(runs, "t14-scd-succeeds") == "not reproduced"


# ----------------------------------------------------------------------- R-numeric
def test_single_value_flips_at_the_band_edge():
    band = (14.7 - TOLERANCE_PP, 14.7 + TOLERANCE_PP)
    assert rules.numeric(band[1], band[1], band[1], band, 14.7) == "reproduced"
    up = band[1] + 1e-6
    assert rules.numeric(up, up, up, band, 14.7) == "partly"
    assert rules.numeric(-1e-6, -1e-6, -1e-6, band, 14.7) == "not reproduced"


def _pct_seeds(mean: float, half: float, n: int = 20) -> list[float]:
    """n values with the given mean whose 95 % t-interval has half-width ``half``."""
    z = np.tile([-1.0, 1.0], n // 2)
    sem_unit = z.std(ddof=1) / math.sqrt(n)
    return list(mean + z * half / (stats.t.ppf(0.975, n - 1) * sem_unit))


@pytest.mark.parametrize(("half", "want"), [(4.9, "reproduced"), (5.1, "partly")])
def test_interval_of_the_mean_flips_at_the_band_edge(half, want):
    pct = _pct_seeds(2.6, half)
    mean, _, hi = rules.t_interval(pct)
    assert hi - mean == pytest.approx(half)
    runs = base()
    runs["s5-scd"] = [m(t=25.0)]
    runs["s5n-scd"] = [m(t=25.0 * (1 + p / 100)) for p in pct]
    assert verdict(runs, "t14-slight-difference") == want


def test_t_interval_is_scipy_students_t():
    x = [1.0, 2.0, 4.0, 7.0]
    lo, hi = stats.t.interval(0.95, 3, loc=np.mean(x), scale=stats.sem(x))
    assert rules.t_interval(x) == pytest.approx((3.5, lo, hi))


def test_cells_rule():
    assert rules.cells(["reproduced"] * 6) == "reproduced"
    assert rules.cells(["reproduced"] * 5 + ["partly"]) == "partly"
    assert rules.cells(["partly"] * 6) == "not reproduced"


# ----------------------------------------------------------------------- R-order (tie band)
def test_ordering_flips_at_the_tie_band():
    b = 100.0
    runs = base()
    runs["s3-tapf-k10"] = [m(t=b, yaw=1.55)]
    runs["s3-scd"] = [m(t=b * (1 - TIE_REL), yaw=0.45)]  # exactly 1 %: a tie
    c = {c.id: c for c in planner_claims(runs)}["t10-scd-faster"]
    assert (c.verdict, c.reason.split(":")[0]) == ("not reproduced", "tie")
    runs["s3-scd"] = [m(t=b * (1 - TIE_REL) - 1e-6, yaw=0.45)]
    assert verdict(runs, "t10-scd-faster") == "reproduced"
    runs["s3-scd"] = [m(t=b * 1.05, yaw=0.45)]
    c = {c.id: c for c in planner_claims(runs)}["t10-scd-faster"]
    assert c.verdict == "not reproduced" and "reversed" in c.reason


def test_ordering_with_a_failed_run_is_not_comparable():
    runs = base()
    runs["s3-tapf-k10"] = [m(success=False, collision=True, t=None)]
    assert verdict(runs, "t10-scd-faster") == "not comparable"


# ----------------------------------------------------------------------- R-order-seeds
def test_order_over_seeds_flips_on_one_reversed_cell():
    assert rules.order_seeds(18, 0, 18) == "reproduced"
    assert rules.order_seeds(17, 0, 18) == "partly"
    assert rules.order_seeds(17, 1, 18) == "not reproduced"


# ----------------------------------------------------------------------- records
def test_rounding_is_to_the_stated_digits():
    assert rules.rounded({"a": [1 / 3, 101.14999999999999]}) == {"a": [0.333333, 101.15]}
    assert rules.rounded(0.0) == 0.0 and rules.rounded(True) is True


def test_changelog_names_every_claim_before_the_change():
    from studies.reproduce.claims import ORDER

    for ch in rules.CHANGELOG:
        assert set(ch.before) == set(ORDER)

"""The reproduction's verdict rules: pre-registered, versioned, one definition each.

Every claim of :mod:`studies.reproduce.claims` is judged by exactly one rule of
:data:`RULES` (its record carries the rule's id and :data:`RULES_VERSION`). The rules were
written and committed before the reproduction was run under them; a rule that later proves
wrong for a reason other than where a claim lands is changed only with a new version and an
entry in :data:`CHANGELOG` that lists the verdicts before and after it
(``docs/reproduction/rules.md`` is generated from this module).

Version 1:

* **R-outcome** (one run): ``reproduced`` when our outcome (success, or failure by collision or
  by not capturing) is the paper's, else ``not reproduced``.
* **R-deadlock** (Section 4.1: TAPF "falls into a deadlock ... causing it to stop moving"):
  ``reproduced`` when the run fails and before it fails the AUV *stops*: its speed stays below
  :data:`STOP_SPEED_MPS` for at least :data:`STOP_DURATION_S`; ``partly`` when it fails
  without a stop but after a force balance (the net force loses its whole component along the
  attraction, metric ``local_minimum_s``) or a stall of progress (metric ``deadlock``);
  ``not reproduced`` when it succeeds or fails with neither.
* **R-side** (which side the AUV passes): ``reproduced`` on the paper's side; the other side
  (a reversed side) or a failed run is ``not reproduced``.
* **R-seeds** (a per-run outcome over seeds; the one way seeds are combined for an outcome):
  ``reproduced`` when the paper's outcome occurs in at least :data:`SEED_SHARE` of the seeds
  (19 of 20), ``partly`` when it occurs in some but fewer, ``not reproduced`` in none. Where
  the claim also names a noiseless single run (Table 14, "Success / Success"), that run must
  have the paper's outcome too, else ``not reproduced``.
* **R-numeric** (a value, in the paper's unit; the one way seeds are combined for a number):
  the band is the paper's value ± :data:`TOLERANCE_PP` (percentage points for the relative
  differences of Section 4.3) or the paper's own band (Section 4.2). ``reproduced`` when the
  :data:`CI_LEVEL` Student-t interval of the mean over seeds (``scipy.stats.t``; one run: the
  value itself) lies inside the band; otherwise ``not reproduced`` when the value's sign is
  the reverse of the paper's, else ``partly``. A claim over several cells (Section 4.2) is
  ``reproduced`` when every cell is, ``partly`` when some are, else ``not reproduced``.
* **R-order** (A < B, one run each): ``not comparable`` when either run failed;
  ``not reproduced`` with reason "tie" when ``|A - B| <= TIE_REL * max(|A|, |B|)``;
  else ``reproduced`` when A < B and ``not reproduced`` (reversed) when A > B.
* **R-order-seeds** (A better than B over seeds and cells, Section 4.2): per cell, the paired
  :data:`CI_LEVEL` interval of the difference; ``not reproduced`` when any cell is
  significantly reversed, ``reproduced`` when every cell is significantly on the paper's side,
  else ``partly`` (ties, none reversed).
* **R-comparable**: an ordering or number that compares a run that failed is
  ``not comparable`` (the time or yaw rate of a run that collided is not a result).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Version of the rule set below; bumped (with a :data:`CHANGELOG` entry) on any rule change.
RULES_VERSION = 1
#: R-deadlock: the AUV "stops" when its speed stays below this (m/s) ...
STOP_SPEED_MPS = 0.1
#: ... for at least this long (s).
STOP_DURATION_S = 2.0
#: R-seeds: share of seeds in which the paper's outcome must occur.
SEED_SHARE = 0.95
#: R-numeric: half-width of the band around the paper's relative differences (percentage points).
TOLERANCE_PP = 5.0
#: R-numeric, R-order-seeds: level of the intervals.
CI_LEVEL = 0.95
#: R-order: relative tie band of an ordering of two single runs.
TIE_REL = 0.01
#: Significant digits of every float in claims.json and search.json (machine-independent).
JSON_DIGITS = 6

VERDICTS = ("reproduced", "partly", "not reproduced", "not comparable")


@dataclass(frozen=True)
class Rule:
    id: str
    applies_to: str
    text: str


RULES: dict[str, Rule] = {
    r.id: r
    for r in (
        Rule(
            "R-outcome",
            "one run's outcome",
            "reproduced when our outcome (success; failure by collision or by not capturing) is "
            "the paper's, else not reproduced",
        ),
        Rule(
            "R-deadlock",
            "Section 4.1's deadlock",
            f"reproduced when the run fails and before that the AUV stops (speed below "
            f"{STOP_SPEED_MPS:g} m/s for at least {STOP_DURATION_S:g} s); partly when it fails "
            "without a stop after a force balance (`local_minimum_s`) or a stall of progress "
            "(`deadlock`); not reproduced when it succeeds or fails with neither",
        ),
        Rule(
            "R-side",
            "the side of a pass",
            "reproduced on the paper's side; the reversed side or a failed run is not reproduced",
        ),
        Rule(
            "R-seeds",
            "a per-run outcome over seeds",
            f"reproduced when the paper's outcome occurs in at least {SEED_SHARE:.0%} of the "
            "seeds, partly in some but fewer, not reproduced in none; a noiseless run the "
            "claim names must have the paper's outcome too",
        ),
        Rule(
            "R-numeric",
            "a number (one run, or the mean over seeds)",
            f"reproduced when the {CI_LEVEL:.0%} Student-t interval of the mean (one run: the "
            f"value) lies inside the band (the paper's value ± {TOLERANCE_PP:g} pp, or the "
            "paper's band); else not reproduced when the sign is reversed, partly otherwise; "
            "over cells: reproduced when every cell is, partly when some are",
        ),
        Rule(
            "R-order",
            "an ordering of two runs",
            f"not comparable when a run failed; not reproduced (tie) when the difference is at "
            f"most {TIE_REL:.0%} of the larger value; reproduced in the paper's order, not "
            "reproduced when reversed",
        ),
        Rule(
            "R-order-seeds",
            "an ordering over seeds and cells",
            f"per cell the paired {CI_LEVEL:.0%} interval of the difference: not reproduced "
            "when any cell is significantly reversed, reproduced when all are significantly on "
            "the paper's side, partly otherwise",
        ),
    )
}


# --------------------------------------------------------------------------- measurements
def stopped_at(t: Sequence[float], speed: Sequence[float]) -> float | None:
    """R-deadlock's stop: the first time from which the speed stays below
    :data:`STOP_SPEED_MPS` for at least :data:`STOP_DURATION_S` (``None`` if never).

    ``t``, ``speed``: the episode's per-step times (s) and AUV speeds (m/s).
    """
    tt = np.asarray(t, dtype=float)
    slow = np.asarray(speed, dtype=float) < STOP_SPEED_MPS
    start = None
    for i in range(tt.size):
        if slow[i]:
            start = tt[i] if start is None else start
            if tt[i] - start >= STOP_DURATION_S:
                return float(start)
        else:
            start = None
    return None


# --------------------------------------------------------------------------- the rules
def outcome(ours: str, paper: str) -> str:
    """R-outcome: ``ours``/``paper`` are "success" or "failure"."""
    return "reproduced" if ours == paper else "not reproduced"


def deadlock(failed: bool, stopped: bool, balance_or_stall: bool) -> str:
    """R-deadlock."""
    if not failed:
        return "not reproduced"
    if stopped:
        return "reproduced"
    return "partly" if balance_or_stall else "not reproduced"


def side(failed: bool, on_paper_side: bool) -> str:
    """R-side."""
    return "reproduced" if not failed and on_paper_side else "not reproduced"


def seeds(k: int, n: int, *, noiseless_ok: bool = True) -> str:
    """R-seeds: the paper's outcome in ``k`` of ``n`` seeds."""
    if n <= 0 or not noiseless_ok or k == 0:
        return "not reproduced"
    return "reproduced" if k / n >= SEED_SHARE else "partly"


def numeric(value: float, lo: float, hi: float, band: tuple[float, float], paper: float) -> str:
    """R-numeric: ``value`` (the mean) with its interval ``[lo, hi]`` against ``band``."""
    if not all(math.isfinite(x) for x in (value, lo, hi)):
        return "not comparable"
    if band[0] <= lo and hi <= band[1]:
        return "reproduced"
    return "not reproduced" if value * paper < 0 else "partly"


def cells(verdicts: Sequence[str]) -> str:
    """R-numeric over cells: every cell, some, none."""
    k = sum(v == "reproduced" for v in verdicts)
    return "reproduced" if k == len(verdicts) else "partly" if k else "not reproduced"


def is_tie(a: float, b: float) -> bool:
    """R-order's tie band."""
    return abs(a - b) <= TIE_REL * max(abs(a), abs(b))


def order(a: float, b: float, *, both_succeeded: bool = True) -> str:
    """R-order for the claim ``a < b``."""
    if not both_succeeded:
        return "not comparable"
    if is_tie(a, b) or a > b:
        return "not reproduced"
    return "reproduced"


def order_seeds(better: int, worse: int, total: int) -> str:
    """R-order-seeds from the cells significantly better / worse of ``total``."""
    if worse:
        return "not reproduced"
    return "reproduced" if better == total else "partly"


def t_interval(values: Sequence[float]) -> tuple[float, float, float]:
    """Mean and :data:`CI_LEVEL` Student-t interval (``scipy.stats.t``) of the finite values;
    one value: the value itself; none: NaNs."""
    from scipy import stats

    x = np.asarray([v for v in values if v is not None], dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return (math.nan, math.nan, math.nan)
    m = float(x.mean())
    if x.size == 1 or float(x.std(ddof=1)) == 0.0:
        return (m, m, m)
    lo, hi = stats.t.interval(CI_LEVEL, x.size - 1, loc=m, scale=stats.sem(x))
    return (m, float(lo), float(hi))


def rounded(obj: Any, digits: int = JSON_DIGITS) -> Any:
    """Every float in ``obj`` rounded to ``digits`` significant digits (JSON records)."""
    if isinstance(obj, dict):
        return {k: rounded(v, digits) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [rounded(v, digits) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and math.isfinite(obj) and obj != 0.0:
        return float(f"{obj:.{digits}g}")
    return obj


# --------------------------------------------------------------------------- the changelog
@dataclass(frozen=True)
class Change:
    """One rule change: the versions, what changed and why, and the verdicts before it (the
    verdicts after it are those of the run that generates the page, under the same cost)."""

    version: str
    rules: str
    what: str
    why: str
    before_source: str
    before: dict[str, str]


#: The verdicts of ``auvoa reproduce`` at bdf9e40 (docs/reproduction/claims.json: the toolkit's
#: default SCD-SAPF cost, 20 noisy seeds), judged by the unversioned rules of that commit.
_V0_VERDICTS = {
    "s1-tapf-deadlock": "reproduced",
    "s1-scd-passes": "reproduced",
    "s2-tapf-deadlock": "reproduced",
    "s2-scd-right": "reproduced",
    "s42-rmse-band": "reproduced",
    "s42-me-band": "reproduced",
    "s42-better": "reproduced",
    "t10-k1-fails": "not reproduced",
    "t10-k10-succeeds": "reproduced",
    "t10-scd-succeeds": "reproduced",
    "t10-scd-faster": "not reproduced",
    "t10-scd-gentler": "reproduced",
    "t12-tapf-succeeds": "reproduced",
    "t12-time-ratio": "not reproduced",
    "t12-scd-gentler": "not reproduced",
    "t14-tapf-fails-noisy": "reproduced",
    "t14-tapf-succeeds-clean": "reproduced",
    "t14-scd-succeeds": "reproduced",
    "t14-slight-difference": "reproduced",
}

CHANGELOG: tuple[Change, ...] = (
    Change(
        "0 -> 1",
        "R-deadlock, R-seeds, R-numeric, R-order, R-side, R-numeric over cells",
        "deadlock needs a stop (a force balance or stall without one is partly; a plain "
        "failure is not reproduced); TAPF's failure under noise is a per-run outcome over "
        "seeds (>= 95 %), no longer a Fisher test; every number over seeds needs its 95 % "
        "interval inside the band (was: the mean); orderings have a 1 % tie band; a left pass "
        "in scenario 2 is not reproduced (was partly); Section 4.2's bands need each cell's "
        "95 % interval inside (was: the cell mean and 95 % of single runs)",
        "the re-audit of 2026-12-25 (docs: issue 23): two rules had been loosened after the "
        "data (deadlock: a momentary balance, then an interpolated one; noisy TAPF: a Fisher "
        "test after 8/20 failures were measured), the same 20 seeds were combined three ways, "
        "and orderings turned on 0.35 s of 101 s",
        "`auvoa reproduce` at bdf9e40 (rules unversioned, the toolkit's SCD-SAPF cost)",
        _V0_VERDICTS,
    ),
)

#: Rule changes before versioning (from the audit of the history; verdicts as it reports).
HISTORY: tuple[tuple[str, str, str], ...] = (
    (
        "3802c2f",
        "deadlock: a collision without a stop, partly -> a momentary force balance counts",
        "s2-tapf-deadlock partly -> reproduced",
    ),
    (
        "4699443",
        "deadlock: the force balance interpolated between planner steps",
        "s1-tapf-deadlock partly -> reproduced",
    ),
    (
        "823b9cc",
        "noisy TAPF: 'succeeds in fewer than 50 % of seeds' -> 'fails at least once and "
        "Fisher p < 0.05 against SCD-SAPF'",
        "t14-tapf-fails-noisy not reproduced -> reproduced (then 8/20, now 6/20 failures)",
    ),
)

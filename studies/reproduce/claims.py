"""The paper's 19 claims (Sections 4.1-4.3) and their strict, machine-readable verdicts.

Every claim is judged from episode metrics (Sections 4.1, 4.3) or prediction-error cells
(Section 4.2) by exactly one pre-registered rule of :mod:`studies.reproduce.rules` (its id and
the rules' version are in the claim's record), the same for every reading set.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from studies.reproduce import rules
from studies.reproduce.rules import RULES_VERSION, SEED_SHARE, TOLERANCE_PP, VERDICTS
from studies.stats import wilson

__all__ = ["ORDER", "RUNS", "TOLERANCE_PP", "VERDICTS", "Claim", "all_claims", "claims_json"]

Metrics = Mapping[str, Sequence[Mapping[str, Any]]]


@dataclass
class Claim:
    """One claim's record (``claims.json``)."""

    id: str
    section: str
    claim: str
    paper: Any
    ours: dict[str, Any]
    verdict: str
    reason: str
    axes: list[str] = field(default_factory=list)
    rule: str = ""
    rules_version: int = RULES_VERSION

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


# --------------------------------------------------------------------------- the runs
#: label -> (scenario, planner, planner params beyond the reading, noisy?)
RUNS: dict[str, tuple[str, str, dict[str, Any], bool]] = {
    "s1-tapf": ("paper-s1", "tapf", {}, False),
    "s1-scd": ("paper-s1", "scd-sapf", {}, False),
    "s2-tapf": ("paper-s2", "tapf", {}, False),
    "s2-scd": ("paper-s2", "scd-sapf", {}, False),
    "s3-tapf-k1": ("paper-s3", "tapf", {"k_rep": 1.0}, False),
    "s3-tapf-k10": ("paper-s3", "tapf", {"k_rep": 10.0}, False),
    "s3-scd": ("paper-s3", "scd-sapf", {}, False),
    "s4-tapf": ("paper-s4", "tapf", {}, False),
    "s4-scd": ("paper-s4", "scd-sapf", {}, False),
    "s5-tapf": ("paper-s5", "tapf", {}, False),
    "s5-scd": ("paper-s5", "scd-sapf", {}, False),
    "s5n-tapf": ("paper-s5-noisy", "tapf", {}, True),
    "s5n-scd": ("paper-s5-noisy", "scd-sapf", {}, True),
}
#: The axes of Sections 4.1/4.3 each planner's runs depend on.
TAPF_AXES = ["tapf_attraction", "tapf_speed", "auv_speed", "obstacle_radius"]
SCD_AXES = ["auv_speed", "obstacle_radius", "scd_cost"]
NOISE_AXES = ["s5_noise"]
S42_AXES = ["agauss_b", "sigma2_floor", "table6_ay", "table7_y220"]


def _fate(m: Mapping[str, Any]) -> str:
    if m["success"]:
        return "success"
    return "collision" if m["collision"] else "not captured"


def _one(m: Mapping[str, Any]) -> dict[str, Any]:
    return {
        "outcome": _fate(m),
        "deadlock": bool(m["deadlock"]),
        "local_minimum_s": m.get("local_minimum_s"),
        "stopped_s": m.get("stopped_s"),
        "tracking_time_s": m["tracking_time_s"],
        "max_yaw_rate_radps": m["max_yaw_rate_radps"],
        "min_clearance_m": m["min_clearance_m"],
    }


def _rate(ms: Sequence[Mapping[str, Any]], key: str = "success") -> dict[str, Any]:
    k = sum(bool(m[key]) for m in ms)
    p, lo, hi = wilson(k, len(ms))
    return {"count": k, "n": len(ms), "rate": p, "ci95": [lo, hi]}


def _mean(values: Sequence[float]) -> dict[str, Any]:
    m, lo, hi = rules.t_interval(values)
    return {"mean": m, "ci95": [lo, hi], "n": len([v for v in values if v is not None])}


def _outcome_claim(
    cid: str, sec: str, text: str, paper: str, m: Mapping[str, Any], *, want: str, axes: list[str]
) -> Claim:
    """``want``: "success" or "failure" (R-outcome), or "deadlock" (R-deadlock)."""
    fate = _fate(m)
    if want == "deadlock":
        lm, stop = m.get("local_minimum_s"), m.get("stopped_s")
        verdict = rules.deadlock(
            not m["success"], stop is not None, lm is not None or bool(m["deadlock"])
        )
        if m["success"]:
            reason = f"succeeds (clearance {m['min_clearance_m']:.2f} m)"
        else:
            how = [f"stops at {stop:.2f} s"] if stop is not None else ["no stop"]
            how += [f"force balance at {lm:.2f} s"] if lm is not None else []
            how += ["progress stalls"] if m["deadlock"] else []
            reason = f"{', '.join(how)}, then {fate}"
        return Claim(cid, sec, text, paper, _one(m), verdict, reason, axes, "R-deadlock")
    verdict = rules.outcome("success" if m["success"] else "failure", want)
    if m["success"]:
        reason = f"succeeds (clearance {m['min_clearance_m']:.2f} m, {m['tracking_time_s']:.1f} s)"
    else:
        reason = f"fails ({fate}, clearance {m['min_clearance_m']:.2f} m)"
    return Claim(cid, sec, text, paper, _one(m), verdict, reason, axes, "R-outcome")


def _order_claim(
    cid: str,
    sec: str,
    text: str,
    paper: str,
    a: Mapping[str, Any],
    b: Mapping[str, Any],
    key: str,
    names: tuple[str, str],
    axes: list[str],
) -> Claim:
    """Claim ``a[key] < b[key]`` (e.g. SCD-SAPF faster than TAPF), by R-order."""
    ours = {names[0]: a[key], names[1]: b[key]}
    both = bool(a["success"] and b["success"])
    if not both:
        failed = [n for n, m in zip(names, (a, b), strict=True) if not m["success"]]
        return Claim(
            cid, sec, text, paper, ours, "not comparable", f"{' and '.join(failed)} failed",
            axes, "R-order",
        )  # fmt: skip
    verdict = rules.order(a[key], b[key])
    reason = f"{names[0]} {a[key]:.3f} vs {names[1]} {b[key]:.3f}"
    if rules.is_tie(a[key], b[key]):
        reason = f"tie: {reason} (within {rules.TIE_REL:.0%})"
    elif a[key] > b[key]:
        reason += ": reversed"
    return Claim(cid, sec, text, paper, ours, verdict, reason, axes, "R-order")


def _numeric(value: float, paper: float, lo: float | None = None, hi: float | None = None):
    """R-numeric for a relative difference (%), ``[lo, hi]`` its interval (one run: none)."""
    lo = value if lo is None else lo
    hi = value if hi is None else hi
    band = (paper - TOLERANCE_PP, paper + TOLERANCE_PP)
    v = rules.numeric(value, lo, hi, band, paper)
    if v == "not comparable":
        return v, "no value"
    where = f"{value:+.1f} %" if lo == hi else f"{value:+.1f} % [{lo:+.1f}, {hi:+.1f}]"
    if v == "reproduced":
        return v, f"{where} inside {paper:+.1f} ± {TOLERANCE_PP:g} pp"
    if v == "partly":
        return v, f"{where}, not inside {paper:+.1f} ± {TOLERANCE_PP:g} pp"
    return v, f"{where}: the sign is reversed (paper {paper:+.1f} %)"


def planner_claims(runs: Metrics) -> list[Claim]:
    """Claims 1-4 and 8-19 from the metrics of :data:`RUNS` (one list per label)."""
    one = {k: v[0] for k, v in runs.items()}
    ta, sa = TAPF_AXES, SCD_AXES
    out = [
        _outcome_claim(
            "s1-tapf-deadlock", "4.1", "Scenario 1: TAPF falls into a deadlock",
            "deadlock near (1.3, 12.9) (Fig. 10a,b)", one["s1-tapf"], want="deadlock", axes=ta,
        ),
        _outcome_claim(
            "s1-scd-passes", "4.1", "Scenario 1: SCD-SAPF escapes the local minimum",
            "passes (Fig. 10a,b)", one["s1-scd"], want="success", axes=sa,
        ),
        _outcome_claim(
            "s2-tapf-deadlock", "4.1", "Scenario 2 (collinear): TAPF falls into a deadlock",
            "deadlock (Fig. 10c,d)", one["s2-tapf"], want="deadlock", axes=ta,
        ),
    ]  # fmt: skip
    m = one["s2-scd"]
    lat = m["lateral_offset_m"]
    v = rules.side(not m["success"], lat > 0)
    if not m["success"]:
        r = f"fails ({_fate(m)})"
    elif lat > 0:
        r = f"passes to the right ({lat:+.2f} m to starboard)"
    else:
        r = f"passes to the left ({lat:+.2f} m): reversed side"
    out.append(
        Claim(
            "s2-scd-right", "4.1", "Scenario 2: SCD-SAPF passes, to the right",
            "passes to the right (Fig. 10c,d)", {**_one(m), "lateral_offset_m": lat}, v, r, sa,
            "R-side",
        )
    )  # fmt: skip
    out += [
        _outcome_claim(
            "t10-k1-fails", "4.3", "Table 10: TAPF with k_rep = 1 fails",
            "Failure, 100.841 s, 0.394 rad/s", one["s3-tapf-k1"], want="failure", axes=ta,
        ),
        _outcome_claim(
            "t10-k10-succeeds", "4.3", "Table 10: TAPF with k_rep = 10 succeeds",
            "Success, 109.264 s, 1.553 rad/s", one["s3-tapf-k10"], want="success", axes=ta,
        ),
        _outcome_claim(
            "t10-scd-succeeds", "4.3", "Table 10: SCD-SAPF succeeds",
            "Success, 101.145 s, 0.451 rad/s", one["s3-scd"], want="success", axes=sa,
        ),
        _order_claim(
            "t10-scd-faster", "4.3", "Table 10: SCD-SAPF tracks faster than TAPF k_rep = 10",
            "101.145 s < 109.264 s", one["s3-scd"], one["s3-tapf-k10"], "tracking_time_s",
            ("SCD-SAPF", "TAPF k_rep=10"), [*ta, "scd_cost"],
        ),
        _order_claim(
            "t10-scd-gentler", "4.3", "Table 10: SCD-SAPF turns less than TAPF k_rep = 10",
            "0.451 rad/s < 1.553 rad/s", one["s3-scd"], one["s3-tapf-k10"],
            "max_yaw_rate_radps", ("SCD-SAPF", "TAPF k_rep=10"), [*ta, "scd_cost"],
        ),
        _outcome_claim(
            "t12-tapf-succeeds", "4.3", "Table 12: TAPF succeeds in scenario 4",
            "Success, 50.154 s", one["s4-tapf"], want="success", axes=ta,
        ),
    ]  # fmt: skip
    a, b = one["s4-tapf"], one["s4-scd"]
    ours_pct = (
        (1.0 - b["tracking_time_s"] / a["tracking_time_s"]) * 100.0
        if a["success"] and b["success"]
        else math.nan
    )
    if a["success"] and b["success"]:
        v, r = _numeric(ours_pct, 14.7)
    else:
        failed = [n for n, mm in (("TAPF", a), ("SCD-SAPF", b)) if not mm["success"]]
        v, r = "not comparable", f"{' and '.join(failed)} failed"
    out.append(
        Claim(
            "t12-time-ratio", "4.3", "Table 12: SCD-SAPF's tracking time is 14.7 % shorter",
            14.7, {"shorter_pct": ours_pct, "TAPF_s": a["tracking_time_s"],
                   "SCD-SAPF_s": b["tracking_time_s"]}, v, r, [*ta, "scd_cost"], "R-numeric",
        )
    )  # fmt: skip
    out.append(
        _order_claim(
            "t12-scd-gentler",
            "4.3",
            "Table 12: SCD-SAPF turns less than TAPF",
            "0.431 rad/s < 1.747 rad/s",
            b,
            a,
            "max_yaw_rate_radps",
            ("SCD-SAPF", "TAPF"),
            [*ta, "scd_cost"],
        )
    )
    out += table14_claims(runs)
    return out


def table14_claims(runs: Metrics) -> list[Claim]:
    tn, sn = runs["s5n-tapf"], runs["s5n-scd"]
    tc, sc = runs["s5-tapf"][0], runs["s5-scd"][0]
    ax = TAPF_AXES + NOISE_AXES
    fails_t = sum(not m["success"] for m in tn)
    fail_rate = _rate([{"failed": not m["success"]} for m in tn], "failed")
    v = rules.seeds(fails_t, len(tn))
    r = (
        f"TAPF fails in {fails_t}/{len(tn)} noisy seeds "
        f"(Wilson {fail_rate['ci95'][0]:.0%}-{fail_rate['ci95'][1]:.0%}; needs >= {SEED_SHARE:.0%})"
    )
    out = [
        Claim(
            "t14-tapf-fails-noisy", "4.3", "Table 14: TAPF fails with noise", "Fail",
            {"failure": fail_rate}, v, r, ax, "R-seeds",
        ),
        _outcome_claim(
            "t14-tapf-succeeds-clean", "4.3", "Table 14: TAPF succeeds without noise",
            "Success, 25.183 s", tc, want="success", axes=TAPF_AXES,
        ),
    ]  # fmt: skip
    rate = _rate(sn)
    v = rules.seeds(rate["count"], rate["n"], noiseless_ok=bool(sc["success"]))
    r = (
        f"noiseless: {_fate(sc)}; noisy: {rate['count']}/{rate['n']} succeed "
        f"(needs >= {SEED_SHARE:.0%})"
    )
    out.append(
        Claim(
            "t14-scd-succeeds", "4.3", "Table 14: SCD-SAPF succeeds with and without noise",
            "Success / Success", {"noiseless": _one(sc), "noisy_success": rate}, v, r,
            SCD_AXES + NOISE_AXES, "R-seeds",
        )
    )  # fmt: skip
    times = [m["tracking_time_s"] for m in sn if m["success"]]
    if sc["success"] and times:
        pct = [(t / sc["tracking_time_s"] - 1.0) * 100.0 for t in times]
        stat = _mean(pct)
        v, r = _numeric(stat["mean"], 2.6, *stat["ci95"])
        r += f" ({CI_PCT} interval of the mean over the {stat['n']} noisy seeds that succeed)"
    else:
        stat = {"mean": math.nan, "ci95": [math.nan, math.nan], "n": len(times)}
        v, r = (
            "not comparable",
            "SCD-SAPF fails without noise" if not sc["success"] else ("no noisy seed succeeds"),
        )
    out.append(
        Claim(
            "t14-slight-difference", "4.3",
            "Table 14: SCD-SAPF's time differs only slightly with noise",
            2.6, {"noisy_minus_noiseless_pct": stat}, v, r,
            SCD_AXES + NOISE_AXES, "R-numeric",
        )
    )  # fmt: skip
    return out


CI_PCT = f"{rules.CI_LEVEL:.0%}"


# --------------------------------------------------------------------------- Section 4.2
def section42_claims(cells: Mapping[tuple[str, str], Mapping[str, np.ndarray]]) -> list[Claim]:
    """Claims 5-7: the paper's I-Gauss (+ IMM) bands (R-numeric over cells) and ordering
    (R-order-seeds), from per-seed cells."""
    from studies.section42.page import _better_counts, band_cells
    from studies.section42.study import COMPARED, LABELS, ME_BAND, MOTIONS, RMSE_BAND

    model = "imm-igauss"
    out = []
    for cid, key, band, text, paper in (
        ("s42-rmse-band", "rmse", RMSE_BAND, "I-Gauss RMSE of x and y within [0, 1]", [0, 1]),
        ("s42-me-band", "me", ME_BAND, "I-Gauss ME of x and y within [-0.1, 0.1]", [-0.1, 0.1]),
    ):
        per_cell, where = band_cells(cells, model, key, tuple(band))  # type: ignore[arg-type]
        k, n = sum(x == "reproduced" for x in per_cell), len(per_cell)
        vals = [float(np.mean(cells[(mid, model)][key][:, a])) for mid in MOTIONS for a in (0, 1)]
        extreme = max(vals, key=abs) if key == "me" else max(vals)
        out.append(
            Claim(
                cid, "4.2", text, paper,
                {"cells_inside": k, "cells": n, "extreme_mean": extreme},
                rules.cells(per_cell),
                f"{CI_PCT} interval of the mean inside in {k}/{n} motion-axis cells "
                f"(widest {where})", S42_AXES, "R-numeric",
            )
        )  # fmt: skip
    counts = {o: _better_counts(cells, model, o) for o in COMPARED}  # type: ignore[arg-type]
    better = sum(c[0] for c in counts.values())
    worse = sum(c[1] for c in counts.values())
    total = sum(sum(c) for c in counts.values())
    v = rules.order_seeds(better, worse, total)
    r = "; ".join(
        f"vs {LABELS[o]}: better {b}, worse {w}, tied {t}" for o, (b, w, t) in counts.items()
    )
    out.append(
        Claim(
            "s42-better", "4.2", "I-Gauss predicts better than CV, CA and adaptive Gauss",
            "better than all three (Fig. 12)",
            {o: {"better": b, "worse": w, "tied": t} for o, (b, w, t) in counts.items()},
            v, r + f" (of {2 * len(MOTIONS)} cells each)", S42_AXES, "R-order-seeds",
        )
    )  # fmt: skip
    return out


#: Claim ids in the order of the paper.
ORDER = (
    "s1-tapf-deadlock", "s1-scd-passes", "s2-tapf-deadlock", "s2-scd-right",
    "s42-rmse-band", "s42-me-band", "s42-better",
    "t10-k1-fails", "t10-k10-succeeds", "t10-scd-succeeds", "t10-scd-faster", "t10-scd-gentler",
    "t12-tapf-succeeds", "t12-time-ratio", "t12-scd-gentler",
    "t14-tapf-fails-noisy", "t14-tapf-succeeds-clean", "t14-scd-succeeds", "t14-slight-difference",
)  # fmt: skip


def all_claims(
    runs: Metrics, cells: Mapping[tuple[str, str], Mapping[str, np.ndarray]]
) -> list[Claim]:
    """The 19 claims in the paper's order."""
    by_id = {c.id: c for c in planner_claims(runs) + section42_claims(cells)}
    return [by_id[i] for i in ORDER]


def _clean(obj: Any) -> Any:
    """JSON-safe: NaN becomes null, numpy scalars become Python numbers, floats rounded to
    :data:`studies.reproduce.rules.JSON_DIGITS` significant digits."""
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return rules.rounded(obj)


def claims_json(claims: Sequence[Claim], meta: Mapping[str, Any]) -> dict[str, Any]:
    """The ``claims.json`` document: metadata and one record per claim."""
    counts = {v: sum(c.verdict == v for c in claims) for v in VERDICTS}
    return _clean(
        {
            "format": "auvoa-claims/1",
            **dict(meta),
            "rules_version": RULES_VERSION,
            "float_digits": rules.JSON_DIGITS,
            "tolerance_pp": TOLERANCE_PP,
            "counts": counts,
            "claims": [c.to_dict() for c in claims],
        }
    )

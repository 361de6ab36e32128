"""The paper's 19 claims (Sections 4.1-4.3) and their strict, machine-readable verdicts.

Every claim is judged from episode metrics (Sections 4.1, 4.3) or prediction-error cells
(Section 4.2) by the rules below, the same for every reading set:

* **outcome** (one run): ``reproduced`` when our outcome is the paper's; else ``not
  reproduced``. A "deadlock" (Section 4.1) is the local minimum the paper describes: "the
  repulsive forces ... are equal in magnitude but opposite in direction to the target
  attraction force", and its remedy makes "the net force at this point ... not zero". It is
  reproduced when the run fails and, before it fails, TAPF's net force loses its whole
  component along the attraction (metric ``local_minimum_s``) or the AUV stops making
  progress (metric ``deadlock``); ``partly`` when it fails without either. (At the primary's
  constant speed the AUV cannot "stop moving" there: it turns back and is run over; with
  ``tapf_speed = projection`` it slows to a stop.)
* **success over seeds**: ``reproduced`` when at least 95 % of the seeds succeed (19 of 20),
  ``partly`` when more than half do, else ``not reproduced``; the rate has a Wilson interval.
* **failure under noise** (Table 14, TAPF): ``reproduced`` when TAPF fails in some noisy seeds
  *and* significantly more often than SCD-SAPF on the same seeds (one-sided Fisher exact test,
  p < 0.05); ``partly`` when it fails sometimes, not significantly; ``not reproduced`` when
  never.
* **ordering** (A faster / gentler than B): ``not comparable`` when either run failed (a time
  or yaw rate of a run that collided is not a result); ``reproduced`` when the order is the
  paper's; ``not reproduced`` when reversed.
* **numeric** (a relative difference in %): the one tolerance rule, :data:`TOLERANCE_PP`
  percentage points: ``reproduced`` when our (mean) value lies within it of the paper's;
  ``partly`` when outside it with the paper's sign; ``not reproduced`` when the sign is
  reversed; ``not comparable`` when a run it compares failed.
* **bands** (Section 4.2): ``reproduced`` when the mean over seeds lies in the band in every
  motion-axis cell and >= 95 % of single runs do; ``partly`` in some cells; else not.
* **better than** (Section 4.2): per cell, the paired 95 % interval of the RMSE difference;
  ``not reproduced`` when any comparison is significantly reversed, ``reproduced`` when all
  are significantly better, ``partly`` when none is reversed but some are ties.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from studies.stats import mean_ci, wilson

#: The tolerance (percentage points) of every numeric claim (all are relative differences).
TOLERANCE_PP = 5.0
#: Share of seeds that must succeed for a "succeeds" claim over seeds.
SUCCESS_RATE = 0.95
#: Significance of "fails more often than" (one-sided Fisher exact test).
ALPHA = 0.05
VERDICTS = ("reproduced", "partly", "not reproduced", "not comparable")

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
SCD_AXES = ["auv_speed", "obstacle_radius"]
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
        "tracking_time_s": m["tracking_time_s"],
        "max_yaw_rate_radps": m["max_yaw_rate_radps"],
        "min_clearance_m": m["min_clearance_m"],
    }


def _rate(ms: Sequence[Mapping[str, Any]], key: str = "success") -> dict[str, Any]:
    k = sum(bool(m[key]) for m in ms)
    p, lo, hi = wilson(k, len(ms))
    return {"count": k, "n": len(ms), "rate": p, "ci95": [lo, hi]}


def _mean(values: Sequence[float]) -> dict[str, Any]:
    m, lo, hi = mean_ci(values)
    return {"mean": m, "ci95": [lo, hi], "n": len([v for v in values if v is not None])}


def _outcome_claim(
    cid: str, sec: str, text: str, paper: str, m: Mapping[str, Any], *, want: str, axes: list[str]
) -> Claim:
    """``want``: "success", "failure" or "deadlock"."""
    fate = _fate(m)
    if want == "success":
        verdict = "reproduced" if m["success"] else "not reproduced"
        reason = (
            "succeeds"
            if m["success"]
            else f"fails ({fate}, clearance {m['min_clearance_m']:.2f} m)"
        )
    elif m["success"]:
        verdict, reason = (
            "not reproduced",
            (f"succeeds (clearance {m['min_clearance_m']:.2f} m, {m['tracking_time_s']:.1f} s)"),
        )
    elif want == "deadlock" and not (m["deadlock"] or m.get("local_minimum_s") is not None):
        verdict, reason = "partly", f"fails by {fate}, without reaching a local minimum"
    elif want == "deadlock":
        lm = m.get("local_minimum_s")
        how = (
            [f"net force along the attraction reaches zero at {lm:.2f} s"] if lm is not None else []
        )
        how += ["stops making progress"] if m["deadlock"] else []
        verdict, reason = "reproduced", f"local minimum ({' and '.join(how)}), then {fate}"
    else:
        verdict = "reproduced"
        reason = f"fails ({fate}{', deadlock' if m['deadlock'] else ''})"
    return Claim(cid, sec, text, paper, _one(m), verdict, reason, axes)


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
    """Claim ``a[key] < b[key]`` (e.g. SCD-SAPF faster than TAPF)."""
    ours = {names[0]: a[key], names[1]: b[key]}
    if not (a["success"] and b["success"]):
        failed = [n for n, m in zip(names, (a, b), strict=True) if not m["success"]]
        return Claim(
            cid, sec, text, paper, ours, "not comparable", f"{' and '.join(failed)} failed", axes
        )
    ok = a[key] < b[key]
    reason = f"{names[0]} {a[key]:.3f} vs {names[1]} {b[key]:.3f}" + ("" if ok else ": reversed")
    return Claim(
        cid, sec, text, paper, ours, "reproduced" if ok else "not reproduced", reason, axes
    )


def _numeric(value: float, paper: float) -> tuple[str, str]:
    if not math.isfinite(value):
        return "not comparable", "no value"
    if abs(value - paper) <= TOLERANCE_PP:
        return "reproduced", f"{value:+.1f} % within {TOLERANCE_PP:g} pp of {paper:+.1f} %"
    if value * paper > 0:
        return "partly", f"{value:+.1f} %, outside {TOLERANCE_PP:g} pp of {paper:+.1f} %"
    return "not reproduced", f"{value:+.1f} %: the sign is reversed (paper {paper:+.1f} %)"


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
    side = m["lateral_offset_m"]
    if not m["success"]:
        v, r = "not reproduced", f"fails ({_fate(m)})"
    elif side > 0:
        v, r = "reproduced", f"passes to the right ({side:+.2f} m to starboard)"
    else:
        v, r = "partly", f"passes, to the left ({side:+.2f} m)"
    out.append(
        Claim(
            "s2-scd-right", "4.1", "Scenario 2: SCD-SAPF passes, to the right",
            "passes to the right (Fig. 10c,d)", {**_one(m), "lateral_offset_m": side}, v, r, sa,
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
            ("SCD-SAPF", "TAPF k_rep=10"), [*ta, "auv_speed"],
        ),
        _order_claim(
            "t10-scd-gentler", "4.3", "Table 10: SCD-SAPF turns less than TAPF k_rep = 10",
            "0.451 rad/s < 1.553 rad/s", one["s3-scd"], one["s3-tapf-k10"],
            "max_yaw_rate_radps", ("SCD-SAPF", "TAPF k_rep=10"), ta,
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
                   "SCD-SAPF_s": b["tracking_time_s"]}, v, r, ta,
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
            ta,
        )
    )
    out += table14_claims(runs)
    return out


def table14_claims(runs: Metrics) -> list[Claim]:
    from scipy.stats import fisher_exact

    tn, sn = runs["s5n-tapf"], runs["s5n-scd"]
    tc, sc = runs["s5-tapf"][0], runs["s5-scd"][0]
    ax = TAPF_AXES + NOISE_AXES
    fails_t = sum(not m["success"] for m in tn)
    fails_s = sum(not m["success"] for m in sn)
    p = float(
        fisher_exact(
            [[fails_t, len(tn) - fails_t], [fails_s, len(sn) - fails_s]], alternative="greater"
        ).pvalue
    )
    fail_rate = _rate([{"failed": not m["success"]} for m in tn], "failed")
    if fails_t == 0:
        v, r = "not reproduced", f"TAPF succeeds in all {len(tn)} noisy seeds"
    elif p < ALPHA:
        v, r = (
            "reproduced",
            (
                f"TAPF fails in {fails_t}/{len(tn)} noisy seeds, SCD-SAPF in {fails_s}/{len(sn)} "
                f"(Fisher p = {p:.3g})"
            ),
        )
    else:
        v, r = (
            "partly",
            (
                f"TAPF fails in {fails_t}/{len(tn)} noisy seeds, not significantly more than "
                f"SCD-SAPF's {fails_s}/{len(sn)} (Fisher p = {p:.3g})"
            ),
        )
    out = [
        Claim(
            "t14-tapf-fails-noisy", "4.3", "Table 14: TAPF fails with noise", "Fail",
            {"failure": fail_rate, "fisher_p": p}, v, r, ax,
        ),
        _outcome_claim(
            "t14-tapf-succeeds-clean", "4.3", "Table 14: TAPF succeeds without noise",
            "Success, 25.183 s", tc, want="success", axes=TAPF_AXES,
        ),
    ]  # fmt: skip
    rate = _rate(sn)
    if sc["success"] and rate["rate"] >= SUCCESS_RATE:
        v = "reproduced"
    elif sc["success"] and rate["rate"] > 0.5:
        v = "partly"
    else:
        v = "not reproduced"
    r = (
        f"noiseless: {_fate(sc)}; noisy: {rate['count']}/{rate['n']} succeed "
        f"(needs >= {SUCCESS_RATE:.0%})"
    )
    out.append(
        Claim(
            "t14-scd-succeeds", "4.3", "Table 14: SCD-SAPF succeeds with and without noise",
            "Success / Success", {"noiseless": _one(sc), "noisy_success": rate}, v, r,
            SCD_AXES + NOISE_AXES,
        )
    )  # fmt: skip
    times = [m["tracking_time_s"] for m in sn if m["success"]]
    if sc["success"] and times:
        pct = [(t / sc["tracking_time_s"] - 1.0) * 100.0 for t in times]
        stat = _mean(pct)
        v, r = _numeric(stat["mean"], 2.6)
        r += f" (mean over the {stat['n']} noisy seeds that succeed)"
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
            2.6, {"noisy_minus_noiseless_pct": stat}, v, r, SCD_AXES + NOISE_AXES,
        )
    )  # fmt: skip
    return out


# --------------------------------------------------------------------------- Section 4.2
def section42_claims(cells: Mapping[tuple[str, str], Mapping[str, np.ndarray]]) -> list[Claim]:
    """Claims 5-7: the paper's I-Gauss (+ IMM) bands and ordering, from per-seed cells."""
    from studies.section42.page import _band_check, _better_counts
    from studies.section42.study import COMPARED, LABELS, ME_BAND, MOTIONS, RMSE_BAND

    model = "imm-igauss"
    out = []
    for cid, key, band, text, paper in (
        ("s42-rmse-band", "rmse", RMSE_BAND, "I-Gauss RMSE of x and y within [0, 1]", [0, 1]),
        ("s42-me-band", "me", ME_BAND, "I-Gauss ME of x and y within [-0.1, 0.1]", [-0.1, 0.1]),
    ):
        k, n, frac, worst = _band_check(cells, model, key, band)  # type: ignore[arg-type]
        v = "reproduced" if k == n and frac >= 0.95 else "partly" if k > 0 else "not reproduced"
        vals = [float(np.mean(cells[(mid, model)][key][:, a])) for mid in MOTIONS for a in (0, 1)]
        extreme = max(vals, key=abs) if key == "me" else max(vals)
        out.append(
            Claim(
                cid, "4.2", text, paper,
                {"cells_inside": k, "cells": n, "single_runs_inside": frac, "extreme_mean": extreme},
                v, f"mean inside in {k}/{n} motion-axis cells (extreme {worst}); single runs "
                f"inside {frac:.0%}", S42_AXES,
            )
        )  # fmt: skip
    counts = {o: _better_counts(cells, model, o) for o in COMPARED}  # type: ignore[arg-type]
    better = sum(c[0] for c in counts.values())
    worse = sum(c[1] for c in counts.values())
    total = sum(sum(c) for c in counts.values())
    if worse:
        v = "not reproduced"
    elif better == total:
        v = "reproduced"
    else:
        v = "partly"
    r = "; ".join(
        f"vs {LABELS[o]}: better {b}, worse {w}, tied {t}" for o, (b, w, t) in counts.items()
    )
    out.append(
        Claim(
            "s42-better", "4.2", "I-Gauss predicts better than CV, CA and adaptive Gauss",
            "better than all three (Fig. 12)",
            {o: {"better": b, "worse": w, "tied": t} for o, (b, w, t) in counts.items()},
            v, r + f" (of {2 * len(MOTIONS)} cells each)", S42_AXES,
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
    """JSON-safe: NaN becomes null, numpy scalars become Python numbers."""
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def claims_json(claims: Sequence[Claim], meta: Mapping[str, Any]) -> dict[str, Any]:
    """The ``claims.json`` document: metadata and one record per claim."""
    counts = {v: sum(c.verdict == v for c in claims) for v in VERDICTS}
    return _clean(
        {
            "format": "auvoa-claims/1",
            **dict(meta),
            "tolerance_pp": TOLERANCE_PP,
            "counts": counts,
            "claims": [c.to_dict() for c in claims],
        }
    )

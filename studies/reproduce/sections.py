"""Sections 4.1 and 4.3 of the reproduction: tables, verdicts and figures."""

from __future__ import annotations

import math
from pathlib import Path

from studies.atomic import write_bytes_atomic
from studies.reproduce.runs import Run, _outcome, _rate, _run, _stat
from studies.stats import markdown_table


def _figure(run: Run, out_dir: Path, name: str) -> str:
    from studies.plots import episode_figure

    write_bytes_atomic(out_dir / "img" / f"{name}.png", episode_figure(run.episode, dpi=90))
    return f"![{run.label} on {run.scenario}](img/{name}.png)"


def _verdict(ok: bool | None, partly: bool = False) -> str:
    if ok is None:
        return "not reproduced"
    return "reproduced" if ok else ("partly" if partly else "not reproduced")


def section_4_1(out: Path) -> str:
    rows, figs = [], []
    claims = {
        "paper-s1": ("TAPF deadlocks near (1.3, 12.9); SCD-SAPF passes", "Fig. 10a,b"),
        "paper-s2": ("TAPF deadlocks (collinear); SCD-SAPF passes to the right", "Fig. 10c,d"),
    }
    for sc, (claim, fig) in claims.items():
        t = _run("TAPF", sc, "tapf")
        s = _run("SCD-SAPF", sc, "scd-sapf")
        tm, sm = t.metrics[0], s.metrics[0]
        side = ""
        if sc == "paper-s2":
            xs = s.episode.rows["auv_x"]
            side = "right (x > 0)" if max(xs) > -min(xs) else "left (x < 0)"
        scd_ok = sm["success"] and (sc != "paper-s2" or side.startswith("right"))
        ok = scd_ok and tm["deadlock"] and not tm["success"]
        partly = scd_ok or not tm["success"]
        reasons = []
        if not tm["success"] and not tm["deadlock"]:
            reasons.append(
                "TAPF fails by collision, not by the deadlock the paper shows "
                "(constant speed: it is pushed through the obstacle, see the TAPF page)"
            )
        if tm["success"]:
            reasons.append("our TAPF escapes the local minimum")
        if not scd_ok:
            reasons.append("SCD-SAPF does not pass as the paper's does")
        rows.append(
            [
                sc,
                fig,
                claim,
                _outcome(t),
                _outcome(s) + (f", passes {side}" if side else ""),
                f"{tm['min_clearance_m']:.2f} / {sm['min_clearance_m']:.2f}",
                _verdict(ok, partly) + (": " + "; ".join(reasons) if reasons else ""),
            ]
        )
        figs.append(_figure(t, out, f"{sc}-tapf"))
        figs.append(_figure(s, out, f"{sc}-scd-sapf"))
    head = [
        "scenario",
        "paper",
        "paper's claim",
        "TAPF (ours)",
        "SCD-SAPF (ours)",
        "min clearance TAPF / SCD-SAPF (m)",
        "verdict",
    ]
    return markdown_table(head, rows) + "\n" + "\n".join(figs) + "\n"


def section_4_3(out: Path, *, seeds: int) -> str:
    parts = []
    # Table 10, scenario 3.
    r1 = _run("TAPF k_rep=1", "paper-s3", "tapf", k_rep=1.0)
    r10 = _run("TAPF k_rep=10", "paper-s3", "tapf", k_rep=10.0)
    rs = _run("SCD-SAPF", "paper-s3", "scd-sapf")
    paper10 = {
        "TAPF k_rep=1": ("Failure", 100.841, 0.394),
        "TAPF k_rep=10": ("Success", 109.264, 1.553),
        "SCD-SAPF": ("Success", 101.145, 0.451),
    }
    rows = []
    for r in (r1, r10, rs):
        p = paper10[r.label]
        rows.append(
            [
                r.label,
                p[0],
                p[1],
                p[2],
                _outcome(r),
                _stat(r, "tracking_time_s"),
                _stat(r, "max_yaw_rate_radps"),
            ]
        )
    m1, m10, ms = r1.metrics[0], r10.metrics[0], rs.metrics[0]
    ok = ms["success"] and not m1["success"] and m10["success"]
    order = (
        ms["success"]
        and m10["success"]
        and ms["max_yaw_rate_radps"] < m10["max_yaw_rate_radps"]
        and (ms["tracking_time_s"] < m10["tracking_time_s"])
    )
    parts.append(
        "### Table 10: scenario 3\n\n"
        + markdown_table(
            [
                "planner",
                "paper result",
                "paper time (s)",
                "paper max yaw (rad/s)",
                "our result",
                "our time (s)",
                "our max yaw (rad/s)",
            ],
            rows,
        )
    )
    why_ok = []
    if m1["success"]:
        why_ok.append(
            f"TAPF k_rep = 1 succeeds, clearance {m1['min_clearance_m']:.2f} m, where the "
            "paper's meets obstacle 2 (a near miss that the unstated obstacle size decides)"
        )
    if not m10["success"]:
        why_ok.append("TAPF k_rep = 10 fails")
    if not ms["success"]:
        why_ok.append("SCD-SAPF fails")
    why_order = []
    if ms["success"] and m10["success"]:
        if not ms["tracking_time_s"] < m10["tracking_time_s"]:
            why_order.append(
                f"SCD-SAPF {ms['tracking_time_s']:.1f} s vs TAPF k_rep = 10 "
                f"{m10['tracking_time_s']:.1f} s"
            )
        if not ms["max_yaw_rate_radps"] < m10["max_yaw_rate_radps"]:
            why_order.append(
                f"SCD-SAPF turns at {ms['max_yaw_rate_radps']:.3f} rad/s, TAPF k_rep = 10 at "
                f"{m10['max_yaw_rate_radps']:.3f} rad/s: our linear-attraction TAPF hardly turns"
            )
    parts.append(
        f"Outcomes (k=1 fails, k=10 and SCD-SAPF succeed): **{_verdict(ok, ms['success'])}**"
        + (f" ({'; '.join(why_ok)})" if why_ok else "")
        + f". SCD-SAPF faster and gentler than k_rep = 10: **{_verdict(order, ms['success'])}**"
        + (f" ({'; '.join(why_order)})" if why_order else "")
        + ".\n"
    )
    parts.append(
        _figure(r1, out, "paper-s3-tapf-k1")
        + "\n"
        + _figure(r10, out, "paper-s3-tapf-k10")
        + "\n"
        + _figure(rs, out, "paper-s3-scd-sapf")
        + "\n"
    )
    # Table 12, scenario 4.
    t4 = _run("TAPF", "paper-s4", "tapf")
    s4 = _run("SCD-SAPF", "paper-s4", "scd-sapf")
    rows = [
        [
            "TAPF",
            50.154,
            0.0,
            1.747,
            _outcome(t4),
            _stat(t4, "tracking_time_s"),
            _stat(t4, "max_accel_mps2"),
            _stat(t4, "max_yaw_rate_radps"),
        ],
        [
            "SCD-SAPF",
            42.756,
            0.453,
            0.431,
            _outcome(s4),
            _stat(s4, "tracking_time_s"),
            _stat(s4, "max_accel_mps2"),
            _stat(s4, "max_yaw_rate_radps"),
        ],
    ]
    a, b = t4.metrics[0], s4.metrics[0]
    faster = (
        b["success"]
        and a["tracking_time_s"] is not None
        and b["tracking_time_s"] < a["tracking_time_s"]
    )
    gentler = b["max_yaw_rate_radps"] < a["max_yaw_rate_radps"]
    ratio = (
        (1 - b["tracking_time_s"] / a["tracking_time_s"]) * 100
        if (a["tracking_time_s"] and b["tracking_time_s"])
        else math.nan
    )
    parts.append(
        "### Table 12: scenario 4\n\n"
        + markdown_table(
            [
                "planner",
                "paper time (s)",
                "paper max accel (m/s²)",
                "paper max yaw (rad/s)",
                "our result",
                "our time (s)",
                "our max accel (m/s²)",
                "our max yaw (rad/s)",
            ],
            rows,
        )
    )
    parts.append(
        f"SCD-SAPF shorter tracking time: **{_verdict(faster, b['success'])}** "
        f"(paper: 14.7 % shorter; ours: {ratio:.1f} % shorter); lower maximum yaw rate: "
        f"**{_verdict(gentler and b['success'], b['success'])}**"
        + (
            ""
            if gentler
            else f" (our TAPF drives almost straight, {a['max_yaw_rate_radps']:.3f} rad/s, into "
            "the accelerating obstacle; the paper's TAPF zigzags at 1.747 rad/s)"
        )
        + f". TAPF succeeds here in the paper; ours: {_outcome(t4)} (see the TAPF page).\n"
    )
    parts.append(
        _figure(t4, out, "paper-s4-tapf") + "\n" + _figure(s4, out, "paper-s4-scd-sapf") + "\n"
    )
    # Table 14, scenario 5.
    rows = []
    res = {}
    for planner, label in (("tapf", "TAPF"), ("scd-sapf", "SCD-SAPF")):
        noisy = _run(label, "paper-s5-noisy", planner, seeds=seeds)
        clean = _run(label, "paper-s5", planner)
        res[planner] = (noisy, clean)
    paper14 = {
        "tapf": ("Fail", "Success", 26.126, 25.183),
        "scd-sapf": ("Success", "Success", 26.112, 25.459),
    }
    for planner, (noisy, clean) in res.items():
        p = paper14[planner]
        rows.append(
            [
                noisy.label,
                p[0],
                p[1],
                p[2],
                p[3],
                _outcome(noisy),
                _outcome(clean),
                _stat(noisy, "tracking_time_s"),
                _stat(clean, "tracking_time_s"),
            ]
        )
    parts.append(
        f"### Table 14: scenario 5 ({seeds} noisy seeds)\n\n"
        + markdown_table(
            [
                "planner",
                "paper noisy",
                "paper noiseless",
                "paper time noisy (s)",
                "paper time noiseless (s)",
                "our noisy",
                "our noiseless",
                "our time noisy (s)",
                "our time noiseless (s)",
            ],
            rows,
        )
    )
    tn, tc = res["tapf"]
    sn, sc = res["scd-sapf"]
    v_scd = _rate(sn) >= 0.95 and sc.metrics[0]["success"]
    v_tapf = _rate(tn) < 0.5 and tc.metrics[0]["success"]
    parts.append(
        f"SCD-SAPF succeeds with and without noise (>= 95 % of noisy seeds): "
        f"**{_verdict(v_scd, _rate(sn) > 0.5)}**; TAPF fails with noise and succeeds without: "
        f"**{_verdict(v_tapf, tc.metrics[0]['success'])}**"
        + (
            ""
            if v_tapf
            else f" (TAPF succeeds in {sum(m['success'] for m in tn.metrics)}/{len(tn.metrics)} "
            f"noisy seeds, smallest clearance {min(m['min_clearance_m'] for m in tn.metrics):.2f} m: "
            "with our AUV speed and heading the obstacle passes 1.5 m from the AUV's centre, and "
            "0.3 m of noise, or the tracker's lag, does not close that gap; see the TAPF page)"
        )
        + ".\n"
    )
    parts.append(
        _figure(tn, out, "paper-s5-noisy-tapf")
        + "\n"
        + _figure(sn, out, "paper-s5-noisy-scd-sapf")
        + "\n"
    )
    return "\n".join(parts)

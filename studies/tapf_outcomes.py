"""TAPF's outcomes on the paper scenarios beside the paper's claims (``docs/tapf.md``).

Regenerate with::

    python -m studies.tapf_outcomes            # writes docs/generated/tapf_outcomes.md
    python -m studies.tapf_outcomes --quick    # fewer noisy seeds (CI)

One parameter set for every scenario (the paper's Section 4.1: rho_0 = 2 m, k_att = 1,
k_rep = 5; Table 10 varies k_rep to 1 and 10 in scenario 3, as the paper does). Each attraction
form is run on every scenario; nothing is tuned per scenario. The planner acts on tracked
estimates (``tracker`` below), as the paper's does.

Every run is under the reproduction's primary reading set (its scenario overrides and TAPF
speed mode; ``studies/configs/readings/primary.toml``), and every verdict is the reproduction's
own rule (:mod:`studies.reproduce.rules`), so the row of the primary's attraction form is the
claims page's verdict: one source, one reading, named on the page.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from studies.atomic import write_text_atomic
from studies.reproduce import rules
from studies.reproduce.readings import ReadingSet, primary_reading
from studies.reproduce.runs import settings_for
from studies.spec import for_scenario
from studies.spec import run as run_spec
from studies.stats import fmt_ci, markdown_table, mean_ci, wilson

#: (attraction form, distance measure) pairs: every named TAPF form.
FORMS = tuple((a, d) for d in ("centre", "surface") for a in ("linear", "unit", "capped"))


@dataclass(frozen=True)
class Case:
    scenario: str
    params: dict[str, Any]
    paper: str  # the paper's reported outcome
    paper_success: bool
    noisy: bool = False


CASES = (
    Case("paper-s1", {}, "deadlock near (1.3, 12.9) (Fig. 10a,b)", False),
    Case("paper-s2", {}, "deadlock, collinear (Fig. 10c,d)", False),
    Case("paper-s3", {"k_rep": 1.0}, "failure, 100.841 s, 0.394 rad/s (Table 10)", False),
    Case("paper-s3", {"k_rep": 10.0}, "success, 109.264 s, 1.553 rad/s (Table 10)", True),
    Case("paper-s4", {}, "success, 50.154 s, 1.747 rad/s (Table 12)", True),
    Case("paper-s5", {}, "success, 25.183 s (Table 14)", True),
    Case("paper-s5-noisy", {}, "fail (Table 14)", False, noisy=True),
)


def _episode(scenario: str, params: dict[str, Any], tracker: dict[str, Any], seed: int,
             reading: ReadingSet) -> dict[str, Any]:  # fmt: skip
    """One TAPF episode under ``reading`` with ``params`` over the reading's: the run spec of
    :func:`studies.reproduce.runs.settings_for`, run by :func:`studies.spec.run`."""
    st = settings_for("tapf", reading, scenario, tracker=tracker, **params)
    ep, m = run_spec(for_scenario(st, scenario, seed, source="tapf_outcomes"))
    return {**m, "stopped_s": rules.stopped_at(ep.rows["t"], ep.rows["auv_speed"])}


def run(
    *, seeds: int, tracker: dict[str, Any], reading: ReadingSet | None = None
) -> list[dict[str, Any]]:
    reading = reading or primary_reading()
    rows = []
    for case in CASES:
        for form, dist in FORMS:
            params = {
                "attraction": form,
                "distance": dist,
                "speed_mode": reading.tapf_speed,
                **case.params,
            }
            ms = [
                _episode(case.scenario, params, tracker, s, reading)
                for s in range(seeds if case.noisy else 1)
            ]
            rows.append({"case": case, "form": f"{form} / {dist}", "params": params, "metrics": ms})
    return rows


def _verdict(case: Case, ms: list[dict[str, Any]]) -> str:
    """The reproduction's rule for this kind of claim (R-deadlock, R-seeds, R-outcome)."""
    if case.noisy:
        k = sum(m["success"] == case.paper_success for m in ms)
        return f"{rules.seeds(k, len(ms))} (R-seeds)"
    m = ms[0]
    if "deadlock" in case.paper:
        v = rules.deadlock(
            not m["success"],
            m["stopped_s"] is not None,
            m["local_minimum_s"] is not None or bool(m["deadlock"]),
        )
        return f"{v} (R-deadlock)"
    want = "success" if case.paper_success else "failure"
    return f"{rules.outcome('success' if m['success'] else 'failure', want)} (R-outcome)"


def render(
    rows: list[dict[str, Any]],
    *,
    seeds: int,
    tracker: dict[str, Any],
    command: str,
    reading: ReadingSet | None = None,
) -> str:
    reading = reading or primary_reading()
    table = []
    for r in rows:
        case, ms = r["case"], r["metrics"]
        n = len(ms)
        k = sum(m["success"] for m in ms)
        rate, lo, hi = wilson(k, n)
        if n == 1:
            m = ms[0]
            outcome = (
                "success" if m["success"] else ("collision" if m["collision"] else "not captured")
            )
            if m["local_minimum_s"] is not None:
                outcome += f" (force balance at {m['local_minimum_s']:.2f} s)"
            if m["stopped_s"] is not None:
                outcome += f" (stops at {m['stopped_s']:.2f} s)"
        else:
            outcome = f"success {k}/{n} ({fmt_ci(rate, lo, hi)})"
        tt = fmt_ci(*mean_ci([m["tracking_time_s"] for m in ms]), digits=1)
        yaw = fmt_ci(*mean_ci([m["max_yaw_rate_radps"] for m in ms]), digits=3)
        clr = fmt_ci(*mean_ci([m["min_clearance_m"] for m in ms]), digits=2)
        kr = r["params"].get("k_rep", 5.0)
        table.append(
            [
                case.scenario,
                kr,
                r["form"]
                + (" (primary)" if r["form"] == f"{reading.tapf_attraction} / centre" else ""),
                outcome,
                tt,
                yaw,
                clr,
                case.paper,
                _verdict(case, ms),
            ]
        )
    head = [
        "scenario",
        "k_rep",
        "attraction",
        "our outcome",
        "tracking time (s)",
        "max yaw rate (rad/s)",
        "min clearance (m)",
        "paper",
        f"verdict (rules v{rules.RULES_VERSION})",
    ]
    tr = ", ".join(f"{k}={v}" for k, v in tracker.items()) or "defaults"
    return (
        f"<!-- generated by `{command}`; do not edit -->\n\n"
        f"Reading set `{reading.name}` (`studies/configs/readings/primary.toml`: AUV speed "
        f"`{reading.auv_speed}`, obstacle radius {reading.obstacle_radius:g} m, scenario 5 noise "
        f"`{reading.s5_noise}`, TAPF speed `{reading.tapf_speed}`), the reproduction's; the "
        "row marked *(primary)* is the primary's TAPF form, the one the [claims page]"
        "(reproduction/claims.md) judges. Tracker: "
        f"`{tr}`. Noisy scenario: {seeds} seeds (mean and 95 % interval; success rate "
        "with Wilson interval). Deterministic scenarios: one run.\n\n" + markdown_table(head, table)
    )


TRACKERS = ("raw", "cv", "ca", "igauss", "imm-igauss")


def tracker_table(*, seeds: int, reading: ReadingSet | None = None) -> str:
    """TAPF (the primary's form) on the noisy scenario 5 with each tracker: is the lag the
    cause?"""
    reading = reading or primary_reading()
    params = reading.planner_params("tapf")
    rows = []
    for model in TRACKERS:
        ms = [
            _episode("paper-s5-noisy", params, {"model": model}, s, reading) for s in range(seeds)
        ]
        k = sum(m["success"] for m in ms)
        rows.append(
            [model, f"{k}/{len(ms)}", fmt_ci(*mean_ci([m["min_clearance_m"] for m in ms])),
             f"{min(m['min_clearance_m'] for m in ms):.2f}"]
        )  # fmt: skip
    return (
        f"\nTAPF ({reading.tapf_attraction} / centre) on `paper-s5-noisy` with each tracker, "
        f"{seeds} seeds:\n\n"
        + markdown_table(
            ["tracker", "successes", "min clearance (m)", "smallest over seeds (m)"], rows
        )
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="5 noisy seeds instead of 20")
    ap.add_argument("--seeds", type=int, default=None)
    ap.add_argument("--out", default="docs/generated/tapf_outcomes.md")
    ap.add_argument("--figure", default="docs/img/paper-s4-tapf.png", help="README figure")
    args = ap.parse_args(argv)
    seeds = args.seeds or (5 if args.quick else 20)
    from studies.reproduce.runs import TRACKER

    tracker: dict[str, Any] = dict(TRACKER)
    rows = run(seeds=seeds, tracker=tracker)
    cmd = "python -m studies.tapf_outcomes" + (" --quick" if args.quick else "")
    text = render(rows, seeds=seeds, tracker=tracker, command=cmd) + tracker_table(seeds=seeds)
    write_text_atomic(Path(args.out), text)
    from studies.atomic import write_bytes_atomic
    from studies.plots import episode_png

    st = settings_for("tapf", primary_reading(), "paper-s4", tracker=tracker)
    ep, _ = run_spec(for_scenario(st, "paper-s4", 0, source="tapf_outcomes"))
    write_bytes_atomic(Path(args.figure), episode_png(ep, dpi=80))
    print(text)
    return 0


if __name__ == "__main__":
    from studies.entry import module_main

    raise SystemExit(module_main("studies.tapf_outcomes", main))

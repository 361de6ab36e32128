"""Sections 4.1 and 4.3 of the reproduction: tables, verdicts and figures.

The verdicts are the claim records of :mod:`studies.reproduce.claims` (the same records as
``claims.json``); this module only lays them out beside the paper's tables.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from studies.atomic import write_bytes_atomic
from studies.reproduce.claims import Claim
from studies.reproduce.runs import Run, _outcome, _stat
from studies.stats import markdown_table


def _figure(run: Run, out_dir: Path, name: str, *, fig: str | None = None) -> str:
    from studies.plots import episode_png

    label = f"{fig}: {run.label}" if fig else run.label
    png = episode_png(run.episode, label=label, dpi=90)
    write_bytes_atomic(out_dir / "img" / f"{name}.png", png)
    return f"![{label} on {run.scenario}](img/{name}.png)"


def _comparison(runs: list[tuple[str, Run]], out_dir: Path, name: str, *, title: str) -> str:
    """Side-by-side figure of the first episode of each run (Figs. 14, 15)."""
    from studies.plots import comparison_png

    png = comparison_png([(label, r.episode) for label, r in runs], title=title, dpi=90)
    write_bytes_atomic(out_dir / "img" / f"{name}.png", png)
    return f"![{title}](img/{name}.png)"


def claims_table(claims: list[Claim]) -> str:
    """The claims of one section with their verdicts and reasons."""
    rows = [[f"`{c.id}`", c.claim, str(c.paper), f"**{c.verdict}**", c.reason] for c in claims]
    return markdown_table(["claim", "paper's claim", "paper", "verdict", "ours (reason)"], rows)


def _pick(claims: Mapping[str, Claim], *ids: str) -> list[Claim]:
    return [claims[i] for i in ids]


def section_4_1(runs: Mapping[str, Run], claims: Mapping[str, Claim], out: Path) -> str:
    rows, figs = [], []
    for sc, key, fig in (("paper-s1", "s1", "Fig. 10a,b"), ("paper-s2", "s2", "Fig. 10c,d")):
        t, s = runs[f"{key}-tapf"], runs[f"{key}-scd"]
        tm, sm = t.metrics[0], s.metrics[0]
        rows.append(
            [
                sc,
                fig,
                _outcome(t),
                _outcome(s),
                f"{tm['min_clearance_m']:.2f} / {sm['min_clearance_m']:.2f}",
                f"{sm['lateral_offset_m']:+.2f}",
            ]
        )
        figs.append(_figure(t, out, f"{sc}-tapf"))
        figs.append(_figure(s, out, f"{sc}-scd-sapf"))
    head = [
        "scenario",
        "paper",
        "TAPF (ours)",
        "SCD-SAPF (ours)",
        "min clearance TAPF / SCD-SAPF (m)",
        "SCD-SAPF lateral offset (m, + = right)",
    ]
    return (
        "## Verdicts\n\n"
        + claims_table(
            _pick(claims, "s1-tapf-deadlock", "s1-scd-passes", "s2-tapf-deadlock", "s2-scd-right")
        )
        + "\n## Runs\n\n"
        + markdown_table(head, rows)
        + "\n"
        + "\n".join(figs)
        + "\n"
    )


def section_4_3(
    runs: Mapping[str, Run], claims: Mapping[str, Claim], out: Path, *, seeds: int
) -> str:
    parts = []
    # Table 10, scenario 3.
    r1, r10, rs = runs["s3-tapf-k1"], runs["s3-tapf-k10"], runs["s3-scd"]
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
                _stat(r, "min_clearance_m"),
            ]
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
                "our min clearance (m)",
            ],
            rows,
        )
    )
    parts.append(
        claims_table(
            _pick(
                claims,
                "t10-k1-fails",
                "t10-k10-succeeds",
                "t10-scd-succeeds",
                "t10-scd-faster",
                "t10-scd-gentler",
            )
        )
    )
    parts.append(
        _figure(r1, out, "paper-s3-tapf-k1", fig="Fig. 13a")
        + "\n"
        + _figure(r10, out, "paper-s3-tapf-k10", fig="Fig. 13b")
        + "\n"
        + _figure(rs, out, "paper-s3-scd-sapf", fig="Fig. 13c,d")
        + "\n"
    )
    # Table 12, scenario 4.
    t4, s4 = runs["s4-tapf"], runs["s4-scd"]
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
        claims_table(_pick(claims, "t12-tapf-succeeds", "t12-time-ratio", "t12-scd-gentler"))
    )
    parts.append(
        _comparison(
            [("TAPF", t4), ("SCD-SAPF", s4)],
            out,
            "paper-s4-fig14",
            title="Fig. 14: scenario 4, paths, speed and course of TAPF and SCD-SAPF",
        )
        + "\n\n"
        + _figure(t4, out, "paper-s4-tapf")
        + "\n"
        + _figure(s4, out, "paper-s4-scd-sapf")
        + "\n"
    )
    # Table 14, scenario 5.
    paper14 = {
        "tapf": ("Fail", "Success", 26.126, 25.183),
        "scd-sapf": ("Success", "Success", 26.112, 25.459),
    }
    rows = []
    for planner, key in (("tapf", "tapf"), ("scd-sapf", "scd")):
        noisy, clean = runs[f"s5n-{key}"], runs[f"s5-{key}"]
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
    parts.append(
        claims_table(
            _pick(
                claims,
                "t14-tapf-fails-noisy",
                "t14-tapf-succeeds-clean",
                "t14-scd-succeeds",
                "t14-slight-difference",
            )
        )
    )
    parts.append(
        _comparison(
            [
                ("SCD-SAPF, noiseless", runs["s5-scd"]),
                ("SCD-SAPF, noisy (seed 0)", runs["s5n-scd"]),
            ],
            out,
            "paper-s5-scd-sapf-fig15",
            title="Fig. 15: SCD-SAPF in scenario 5 without and with noise",
        )
        + "\n\n"
        + _comparison(
            [("TAPF, noiseless", runs["s5-tapf"]), ("TAPF, noisy (seed 0)", runs["s5n-tapf"])],
            out,
            "paper-s5-tapf-fig15",
            title="TAPF in scenario 5 without and with noise",
        )
        + "\n\n"
        + _figure(runs["s5n-tapf"], out, "paper-s5-noisy-tapf")
        + "\n"
        + _figure(runs["s5n-scd"], out, "paper-s5-noisy-scd-sapf")
        + "\n"
    )
    return "\n".join(parts)

"""Study summaries: per-variant rates and means with 95 % intervals, paired differences, plots.

Per variant (planner, solver): the success rate with its Wilson interval; tracking time (over
captured episodes), maximum yaw rate, maximum acceleration and minimum clearance (over episodes
with obstacles) as means with Student-t 95 % intervals. Against a baseline variant, paired by
(scenario, seed): the mean difference ``variant - baseline`` of each metric with its 95 %
interval, over the pairs where both values exist (success as 0/1).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from studies.stats import fmt_ci, markdown_table, mean_ci, wilson

#: Metric columns summarised as means (column, label, unit).
MEAN_METRICS = (
    ("tracking_time_s", "tracking time", "s"),
    ("max_yaw_rate_radps", "max yaw rate", "rad/s"),
    ("max_accel_mps2", "max acceleration", "m/s^2"),
    ("min_clearance_m", "min clearance", "m"),
)


def _finite(x: float) -> float | None:
    return x if isinstance(x, float | int) and math.isfinite(x) else None


def _ci(values: Sequence[Any]) -> dict[str, Any]:
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    m, lo, hi = mean_ci(vals)
    return {"mean": _finite(m), "lo": _finite(lo), "hi": _finite(hi), "n": len(vals)}


def _groups(rows: Sequence[Mapping[str, Any]]) -> dict[str, list[Mapping[str, Any]]]:
    out: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        out.setdefault(r["variant"], []).append(r)
    return out


def summarize(
    rows: Sequence[Mapping[str, Any]],
    *,
    variant_order: Sequence[str] = (),
    baseline: str | None = None,
) -> dict[str, Any]:
    """The summary as plain JSON-ready data: ``{"variants": [...], "paired": [...]}``."""
    groups = _groups(rows)
    order = [v for v in variant_order if v in groups] + [
        v for v in groups if v not in variant_order
    ]
    variants = []
    for name in order:
        g = groups[name]
        n = len(g)
        k = sum(bool(r["success"]) for r in g)
        p, lo, hi = wilson(k, n)
        entry: dict[str, Any] = {
            "variant": name,
            "planner": g[0]["planner"],
            "solver": g[0]["solver"],
            "n": n,
            "success": {"rate": _finite(p), "lo": _finite(lo), "hi": _finite(hi), "k": k},
            "collisions": sum(bool(r["collision"]) for r in g),
            "deadlocks": sum(bool(r["deadlock"]) for r in g),
        }
        for col, _, _ in MEAN_METRICS:
            entry[col] = _ci([r.get(col) for r in g])
        variants.append(entry)
    paired = []
    if baseline is not None and baseline in groups:
        base = {(r["scenario"], r["seed"]): r for r in groups[baseline]}
        for name in order:
            if name == baseline:
                continue
            pairs = [
                (r, base[(r["scenario"], r["seed"])])
                for r in groups[name]
                if (r["scenario"], r["seed"]) in base
            ]
            d: dict[str, Any] = {"variant": name, "baseline": baseline, "pairs": len(pairs)}
            d["success"] = _ci(
                [float(bool(a["success"])) - float(bool(b["success"])) for a, b in pairs]
            )
            for col, _, _ in MEAN_METRICS:
                d[col] = _ci(
                    [
                        a[col] - b[col]
                        for a, b in pairs
                        if a.get(col) is not None and b.get(col) is not None
                    ]
                )
            paired.append(d)
    return {"baseline": baseline, "variants": variants, "paired": paired}


def _fmt(c: Mapping[str, Any], digits: int = 2) -> str:
    if c["mean"] is None:
        return "–"
    return fmt_ci(c["mean"], c["lo"], c["hi"], digits)


def format_summary(summary: Mapping[str, Any]) -> str:
    """The summary as Markdown tables (what ``auvoa compare`` prints)."""
    header = ["variant", "planner", "solver", "n", "success [95% Wilson]", "collisions"]
    header += [f"{label} ({unit})" for _, label, unit in MEAN_METRICS]
    body = []
    for v in summary["variants"]:
        s = v["success"]
        body.append(
            [
                v["variant"],
                v["planner"],
                v["solver"] or "–",
                v["n"],
                fmt_ci(s["rate"], s["lo"], s["hi"]) if s["rate"] is not None else "–",
                v["collisions"],
            ]
            + [_fmt(v[col]) for col, _, _ in MEAN_METRICS]
        )
    text = markdown_table(header, body)
    if summary["paired"]:
        text += f"\nPaired differences (variant - {summary['baseline']}, by scenario and seed):\n\n"
        ph = ["variant", "pairs", "success"] + [
            f"Δ {label} ({unit})" for _, label, unit in MEAN_METRICS
        ]
        pb = [
            [d["variant"], d["pairs"], _fmt(d["success"])]
            + [_fmt(d[col]) + f" (n={d[col]['n']})" for col, _, _ in MEAN_METRICS]
            for d in summary["paired"]
        ]
        text += markdown_table(ph, pb)
    return text


def plot_summary(
    summary: Mapping[str, Any], rows: Sequence[Mapping[str, Any]], path: str | Path
) -> Path:
    """A per-metric comparison figure: success rate (Wilson bars) and each mean metric
    (per-episode points, mean and 95 % interval), one column per variant. Returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from studies.atomic import write_bytes_atomic

    names = [v["variant"] for v in summary["variants"]]
    x = np.arange(len(names))
    groups = _groups(rows)
    fig, axes = plt.subplots(1, 1 + len(MEAN_METRICS), figsize=(4 + 3.2 * len(MEAN_METRICS), 3.6))
    ax = axes[0]
    rates = [v["success"]["rate"] or 0.0 for v in summary["variants"]]
    # Rounding can put a Wilson bound a hair on the wrong side of the rate: clip at zero.
    lo = [
        max(0.0, r - (v["success"]["lo"] or 0.0))
        for r, v in zip(rates, summary["variants"], strict=True)
    ]
    hi = [
        max(0.0, (v["success"]["hi"] or 0.0) - r)
        for r, v in zip(rates, summary["variants"], strict=True)
    ]
    ax.bar(x, rates, yerr=[lo, hi], capsize=4, color="tab:blue", alpha=0.7)
    ax.set_ylim(0, 1.05)
    ax.set_title("success rate (95% Wilson)")
    for ax, (col, label, unit) in zip(axes[1:], MEAN_METRICS, strict=True):
        rng = np.random.default_rng(0)  # fixed jitter: the figure is reproducible
        for i, name in enumerate(names):
            vals = np.array([r[col] for r in groups[name] if r.get(col) is not None], dtype=float)
            if vals.size:
                ax.plot(
                    i + rng.uniform(-0.15, 0.15, vals.size), vals, ".", alpha=0.35, color="grey"
                )
            c = summary["variants"][i][col]
            if c["mean"] is not None:
                ax.errorbar(
                    i,
                    c["mean"],
                    yerr=[[max(0.0, c["mean"] - c["lo"])], [max(0.0, c["hi"] - c["mean"])]],
                    fmt="o",
                    color="tab:red",
                    capsize=4,
                )
        ax.set_title(f"{label} ({unit})")
    for ax in axes:
        ax.set_xticks(x, names, rotation=30, ha="right")
        ax.set_xlim(-0.6, len(names) - 0.4)
    fig.tight_layout()
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    p = Path(path)
    write_bytes_atomic(p, buf.getvalue())
    return p

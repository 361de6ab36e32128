"""Study summaries: per-scenario and pooled rates and means with 95 % intervals, paired
differences, plots.

Samples are *distinct episodes*. Episodes of one variant and one scenario whose outcomes are
identical under different seeds (a noiseless scenario and a planner that draws nothing give
bit-identical episodes) are one deterministic episode: it is reported as such ("deterministic:
N seeds identical") and counts once in every rate and interval, never as N independent
samples. Outcomes are compared on :data:`OUTCOME_COLUMNS` (every metric but the wall times).

Per scenario and variant, and pooled over scenarios per variant (planner, solver): the success
rate with its Wilson interval; tracking time (over captured episodes), maximum yaw rate,
maximum acceleration and minimum clearance (over episodes with obstacles) as means with 95 %
intervals that respect their quantity (:func:`studies.stats.metric_ci`, chosen by the
metric's name, never its values): the percentile bootstrap for the quantities that cannot be
negative (times, yaw rates, accelerations), so their interval never goes below zero; the
Student t interval for the clearance, which is signed (negative inside an obstacle).
Against a baseline variant, paired by (scenario, seed): the mean difference
``variant - baseline`` of each metric with its 95 % Student t interval (a difference is
signed), over the pairs where both values exist (success as 0/1); pairs whose two episodes
both repeat an earlier pair of the same scenario count once. :func:`interval_note` names the
methods on a page.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from studies.stats import METHODS, fmt_ci, markdown_table, mean_ci, method_for, metric_ci, wilson

#: Metric columns summarised as means (column, label, unit).
MEAN_METRICS = (
    ("tracking_time_s", "tracking time", "s"),
    ("max_yaw_rate_radps", "max yaw rate", "rad/s"),
    ("max_accel_mps2", "max acceleration", "m/s^2"),
    ("min_clearance_m", "min clearance", "m"),
)

#: The columns that make an episode's outcome (all metrics but the wall-clock step times).
OUTCOME_COLUMNS = (
    "success",
    "captured",
    "collision",
    "deadlock",
    "tracking_time_s",
    "min_clearance_m",
    "max_accel_mps2",
    "max_yaw_rate_radps",
    "path_length_m",
    "steps",
    "final_time_s",
    "solver_failures",
    "solver_max_consecutive_failures",
)


def _finite(x: float) -> float | None:
    return x if isinstance(x, float | int) and math.isfinite(x) else None


def _ci(metric: str | None, values: Sequence[Any]) -> dict[str, Any]:
    """Mean and 95 % interval of the finite ``values``: of the named ``metric`` by
    :func:`studies.stats.metric_ci` (bootstrap if it cannot be negative, else Student t), or
    of a signed difference (``metric`` None) by the Student t interval."""
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    if metric is None:
        method = "t"
        m, lo, hi = mean_ci(vals)
    else:
        method = method_for(metric)
        m, lo, hi = metric_ci(metric, vals)
    return {
        "mean": _finite(m),
        "lo": _finite(lo),
        "hi": _finite(hi),
        "n": len(vals),
        "method": method,
    }


def interval_note() -> str:
    """One sentence naming the interval of every column of the summary tables."""
    by: dict[str, list[str]] = {}
    for col, label, _ in MEAN_METRICS:
        by.setdefault(method_for(col), []).append(label)
    parts = [f"success rate: {METHODS['wilson']}"]
    parts += [f"{', '.join(labels)}: {METHODS[m]}" for m, labels in by.items()]
    parts.append(f"paired differences: {METHODS['t']}")
    return "Intervals are 95 % (" + "; ".join(parts) + ")."


def _norm(v: Any) -> Any:
    # pandas may hand back NaN for a missing value and numpy scalars for numbers.
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return None
    return v.item() if hasattr(v, "item") else v


def outcome(row: Mapping[str, Any]) -> tuple[Any, ...]:
    """The outcome signature of a result row (equal signatures: identical episodes)."""
    return tuple(_norm(row.get(c)) for c in OUTCOME_COLUMNS)


def distinct(rows: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """The rows that are independent samples: the first of each set of rows with the same
    variant, scenario and outcome (deterministic duplicates under other seeds dropped)."""
    seen: set[tuple[Any, ...]] = set()
    out = []
    for r in rows:
        key = (r["variant"], r["scenario"], *outcome(r))
        if key not in seen:
            seen.add(key)
            out.append(r)
    return out


def _groups(rows: Sequence[Mapping[str, Any]], *keys: str) -> dict[Any, list[Mapping[str, Any]]]:
    out: dict[Any, list[Mapping[str, Any]]] = {}
    for r in rows:
        k = r[keys[0]] if len(keys) == 1 else tuple(r[c] for c in keys)
        out.setdefault(k, []).append(r)
    return out


def _stats(g: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Counts, rate and means of a group of rows, over its distinct episodes."""
    d = distinct(g)
    k = sum(bool(r["success"]) for r in d)
    p, lo, hi = wilson(k, len(d))
    entry: dict[str, Any] = {
        "n": len(g),
        "distinct": len(d),
        "success": {"rate": _finite(p), "lo": _finite(lo), "hi": _finite(hi), "k": k},
        "collisions": sum(bool(r["collision"]) for r in d),
        "deadlocks": sum(bool(r["deadlock"]) for r in d),
    }
    for col, _, _ in MEAN_METRICS:
        entry[col] = _ci(col, [r.get(col) for r in d])
    return entry


def summarize(
    rows: Sequence[Mapping[str, Any]],
    *,
    variant_order: Sequence[str] = (),
    baseline: str | None = None,
) -> dict[str, Any]:
    """The summary as plain JSON-ready data.

    ``{"baseline", "variants": [...], "scenarios": [...], "paired": [...]}``: ``variants``
    pools each variant over the scenarios, ``scenarios`` has one entry per (scenario, variant)
    with ``deterministic`` set when several seeds gave one identical episode. In every entry
    ``n`` counts rows and ``distinct`` the independent samples that the rates and intervals
    are computed over (``collisions`` and ``deadlocks`` count distinct episodes too).
    """
    groups = _groups(rows, "variant")
    order = [v for v in variant_order if v in groups] + [
        v for v in groups if v not in variant_order
    ]
    variants = []
    for name in order:
        g = groups[name]
        variants.append(
            {"variant": name, "planner": g[0]["planner"], "solver": g[0]["solver"], **_stats(g)}
        )
    scenarios = []
    by_cell = _groups(rows, "scenario", "variant")
    for scen in dict.fromkeys(r["scenario"] for r in rows):
        for name in order:
            g = by_cell.get((scen, name))
            if not g:
                continue
            st = _stats(g)
            det = st["n"] > 1 and st["distinct"] == 1
            if det:
                # One episode, seen n times: its outcome is a fact, not an estimate.
                st["success"].update(lo=None, hi=None)
            scenarios.append({"scenario": scen, "variant": name, "deterministic": det, **st})
    paired = []
    if baseline is not None and baseline in groups:
        base = {(r["scenario"], r["seed"]): r for r in groups[baseline]}
        for name in order:
            if name == baseline:
                continue
            all_pairs = [
                (r, base[(r["scenario"], r["seed"])])
                for r in groups[name]
                if (r["scenario"], r["seed"]) in base
            ]
            seen: set[tuple[Any, ...]] = set()
            pairs = []
            for a, b in all_pairs:
                key = (a["scenario"], outcome(a), outcome(b))
                if key not in seen:
                    seen.add(key)
                    pairs.append((a, b))
            d: dict[str, Any] = {
                "variant": name,
                "baseline": baseline,
                "pairs": len(pairs),
                "paired_rows": len(all_pairs),
            }
            d["success"] = _ci(
                None, [float(bool(a["success"])) - float(bool(b["success"])) for a, b in pairs]
            )
            for col, _, _ in MEAN_METRICS:
                d[col] = _ci(
                    None,
                    [
                        a[col] - b[col]
                        for a, b in pairs
                        if a.get(col) is not None and b.get(col) is not None
                    ],
                )
            paired.append(d)
    return {"baseline": baseline, "variants": variants, "scenarios": scenarios, "paired": paired}


def _fmt(c: Mapping[str, Any], digits: int = 2) -> str:
    if c["mean"] is None:
        return "–"
    return fmt_ci(c["mean"], c["lo"], c["hi"], digits)


def _rate(s: Mapping[str, Any]) -> str:
    if s["rate"] is None:
        return "–"
    if s["lo"] is None:
        return f"{s['rate']:.2f}"
    return fmt_ci(s["rate"], s["lo"], s["hi"])


def _samples(v: Mapping[str, Any]) -> str:
    """``n`` rows as samples: ``5``, or ``1 of 5 (deterministic)``, or ``3 of 5``."""
    if v["distinct"] == v["n"]:
        return str(v["n"])
    if v["distinct"] == 1:
        return f"1 of {v['n']} (deterministic)"
    return f"{v['distinct']} of {v['n']}"


def format_summary(summary: Mapping[str, Any], *, note: bool = True) -> str:
    """The summary as Markdown tables (what ``auvoa compare`` prints): per scenario, pooled,
    and the paired differences; ``note``: then the sentence naming the intervals
    (:func:`interval_note`)."""
    metric_head = [f"{label} ({unit})" for _, label, unit in MEAN_METRICS]
    blocks = []
    cells = summary.get("scenarios") or []
    multi = len({c["scenario"] for c in cells}) > 1
    if cells:
        header = ["scenario", "variant", "samples", "success [95% Wilson]", "collisions"]
        body = [
            [c["scenario"], c["variant"], _samples(c), _rate(c["success"]), c["collisions"]]
            + [_fmt(c[col]) for col, _, _ in MEAN_METRICS]
            for c in cells
        ]
        text = "Per scenario (samples: distinct episodes of the seeds run):\n\n"
        text += markdown_table(header + metric_head, body)
        det = [c for c in cells if c["deterministic"]]
        if det:
            text += (
                f"\n{len(det)} of {len(cells)} cells are deterministic: every seed gave the same "
                "episode, which counts once (no interval).\n"
            )
        blocks.append(text)
    if multi or not cells:
        header = ["variant", "planner", "solver", "samples", "success [95% Wilson]", "collisions"]
        body = [
            [v["variant"], v["planner"], v["solver"] or "–", _samples(v), _rate(v["success"])]
            + [v["collisions"]]
            + [_fmt(v[col]) for col, _, _ in MEAN_METRICS]
            for v in summary["variants"]
        ]
        title = "All scenarios pooled, per variant:\n\n" if cells else ""
        blocks.append(title + markdown_table(header + metric_head, body))
    if summary["paired"]:
        ph = ["variant", "pairs", "success"] + [
            f"Δ {label} ({unit})" for _, label, unit in MEAN_METRICS
        ]
        pb = [
            [d["variant"], _pairs(d), _fmt(d["success"])]
            + [_fmt(d[col]) + f" (n={d[col]['n']})" for col, _, _ in MEAN_METRICS]
            for d in summary["paired"]
        ]
        blocks.append(
            f"Paired differences (variant - {summary['baseline']}, by scenario and seed):\n\n"
            + markdown_table(ph, pb)
        )
    if note:
        blocks.append(interval_note() + "\n")
    return "\n".join(blocks)


def _pairs(d: Mapping[str, Any]) -> str:
    rows = d.get("paired_rows", d["pairs"])
    return str(d["pairs"]) if rows == d["pairs"] else f"{d['pairs']} of {rows}"


def plot_summary(
    summary: Mapping[str, Any], rows: Sequence[Mapping[str, Any]], path: str | Path
) -> Path:
    """A per-metric comparison figure: success rate (Wilson bars) and each mean metric
    (a point per distinct episode, mean and 95 % interval), one column per variant, pooled
    over the scenarios. Returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from studies.atomic import write_bytes_atomic

    names = [v["variant"] for v in summary["variants"]]
    x = np.arange(len(names))
    groups = _groups(distinct(rows), "variant")  # one point per distinct episode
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


# --------------------------------------------------------------------------- compact layout
def scenario_group(scenario: str) -> str:
    """The group a scenario is pooled in by the compact layout: ``Imazu`` (the standard
    situations, ``family:imazu/seed=0``), ``Imazu perturbed`` (other seeds), ``paper`` (``paper-s1`` .. ``paper-s5``), ``static``
    (``static-*`` files and the ``static-field`` family), else ``other``."""
    if scenario.startswith("family:imazu/seed=0/"):
        return "Imazu"
    if scenario.startswith("family:imazu/"):
        return "Imazu perturbed"
    if scenario in {f"paper-s{k}" for k in range(1, 6)}:
        return "paper"
    if scenario.startswith(("static-", "family:static-field/")):
        return "static"
    return "other"


COMPACT_GROUPS = ("Imazu", "Imazu perturbed", "paper", "static", "other")


def _group_counts(rows: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, dict[str, int]]]:
    """``{variant: {group: {"k": successes, "n": distinct episodes}}}``."""
    out: dict[str, dict[str, dict[str, int]]] = {}
    for r in distinct(rows):
        g = out.setdefault(r["variant"], {}).setdefault(
            scenario_group(r["scenario"]), {"k": 0, "n": 0}
        )
        g["n"] += 1
        g["k"] += int(bool(r["success"]))
    return out


def _worst(rows: Sequence[Mapping[str, Any]], col: str) -> dict[str, float | None]:
    vals: dict[str, list[float]] = {}
    for r in distinct(rows):
        v = r.get(col)
        if v is not None and math.isfinite(float(v)):
            vals.setdefault(r["variant"], []).append(float(v))
    return {k: min(v) for k, v in vals.items()}


def format_compact(summary: Mapping[str, Any], rows: Sequence[Mapping[str, Any]]) -> str:
    """The compact layout: one row per variant (success over all scenarios with its Wilson
    interval, successes per scenario group, tracking time, clearance, yaw rate), then the
    per-scenario table and the paired differences folded (HTML ``<details>``)."""
    counts = _group_counts(rows)
    groups = [g for g in COMPACT_GROUPS if any(g in c for c in counts.values())]
    worst = _worst(rows, "min_clearance_m")
    header = ["variant", "success [95% Wilson]", *(f"{g} (k/n)" for g in groups), "collisions",
              "tracking time (s)", "min clearance (m): worst, mean", "max yaw rate (rad/s)"]  # fmt: skip
    body = []
    for v in summary["variants"]:
        c = counts.get(v["variant"], {})
        w = worst.get(v["variant"])
        body.append(
            [f"`{v['variant']}`", _rate(v["success"])]
            + [f"{c[g]['k']}/{c[g]['n']}" if g in c else "–" for g in groups]
            + [v["collisions"], _fmt(v["tracking_time_s"])]
            + [("–" if w is None else f"{w:.2f}") + ", " + _fmt(v["min_clearance_m"])]
            + [_fmt(v["max_yaw_rate_radps"])]
        )
    text = [
        "Pooled over every scenario, per variant (groups: `Imazu` the 22 standard situations, "
        "`Imazu perturbed` the same perturbed by another seed, `paper` the paper's five scenarios, `static` the static-disc fields, `other` the rest; "
        "k/n: successes of distinct episodes):\n",
        markdown_table(header, body),
        interval_note() + "\n",
    ]
    rest = format_summary({**summary, "variants": summary["variants"]}, note=False)
    text.append(
        "\n<details><summary>Per-scenario tables and paired differences</summary>\n\n"
        + _html_tables(rest)
        + "\n</details>\n"
    )
    return "\n".join(text)


def _html_tables(markdown: str) -> str:
    """Markdown tables (and the paragraphs between them) as HTML, so that they render inside
    a ``<details>`` block without a Markdown extension."""
    import html

    out: list[str] = []
    table: list[list[str]] = []

    def flush() -> None:
        if not table:
            return
        head, *rest = table
        out.append("<table>\n<thead><tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in head)
                   + "</tr></thead>\n<tbody>")  # fmt: skip
        for row in rest:
            out.append("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>")
        out.append("</tbody>\n</table>")
        table.clear()

    for line in markdown.splitlines():
        s = line.strip()
        if s.startswith("|"):
            cells = [c.strip() for c in s.strip("|").split("|")]
            if all(set(c) <= {"-", ":"} and c for c in cells):
                continue  # the separator row
            table.append(cells)
            continue
        flush()
        if s:
            out.append(f"<p>{html.escape(s)}</p>")
    flush()
    return "\n".join(out)


def _robust_limits(values: Sequence[float]) -> tuple[float, float] | None:
    """Axis limits from the 5th-95th percentile range widened by half its width each way
    (and to include 0 when near), so one outlier does not flatten the rest."""
    import numpy as np

    v = np.asarray([x for x in values if math.isfinite(x)], dtype=float)
    if not v.size:
        return None
    lo, hi = np.percentile(v, [5, 95])
    span = max(hi - lo, 1e-6 + 0.1 * abs(hi))
    lo, hi = lo - 0.5 * span, hi + 0.5 * span
    return float(max(lo, v.min())), float(min(hi, v.max()) + 0.05 * span)


def plot_compact(
    summary: Mapping[str, Any], rows: Sequence[Mapping[str, Any]], path: str | Path
) -> Path:
    """The compact figure: success rate per variant (Wilson bars), then tracking time, minimum
    clearance and maximum yaw rate (a point per distinct episode, mean and 95 % interval) on
    axes limited to the bulk of the points; points beyond an axis are drawn on its edge as
    triangles and counted in the panel's title."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from studies.atomic import write_bytes_atomic

    metrics = [m for m in MEAN_METRICS if m[0] != "max_accel_mps2"]
    names = [v["variant"] for v in summary["variants"]]
    y = np.arange(len(names))[::-1]  # first variant on top
    groups = _groups(distinct(rows), "variant")
    fig, axes = plt.subplots(
        1, 1 + len(metrics), figsize=(3.0 + 3.0 * (1 + len(metrics)), 0.9 + 0.42 * len(names)),
        sharey=True,
    )  # fmt: skip
    ax = axes[0]
    for yi, v in zip(y, summary["variants"], strict=True):
        s = v["success"]
        r = s["rate"] or 0.0
        ax.barh(yi, r, color="tab:blue", alpha=0.7)
        if s["lo"] is not None:
            ax.errorbar(r, yi, xerr=[[max(0.0, r - s["lo"])], [max(0.0, s["hi"] - r)]],
                        color="black", capsize=3, lw=1)  # fmt: skip
        ax.text(0.02, yi, f"{s['k']}/{v['distinct']}", va="center", fontsize=7, color="white")
    ax.set_xlim(0, 1.02)
    ax.set_title("success (95% Wilson)", fontsize=9)
    ax.set_yticks(y, names, fontsize=8)
    for ax, (col, label, unit) in zip(axes[1:], metrics, strict=True):
        every = [float(r[col]) for g in groups.values() for r in g if r.get(col) is not None]
        lim = _robust_limits(every)
        rng = np.random.default_rng(0)  # fixed jitter: the figure is reproducible
        beyond = 0
        for yi, v in zip(y, summary["variants"], strict=True):
            vals = np.array(
                [r[col] for r in groups.get(v["variant"], []) if r.get(col) is not None],
                dtype=float,
            )
            jit = yi + rng.uniform(-0.18, 0.18, vals.size)
            if lim is not None and vals.size:
                lo, hi = lim
                inside = (vals >= lo) & (vals <= hi)
                ax.plot(vals[inside], jit[inside], ".", alpha=0.35, color="grey", ms=4)
                beyond += int((~inside).sum())
                ax.plot(
                    np.full((vals > hi).sum(), hi), jit[vals > hi], ">", color="tab:orange", ms=4
                )
                ax.plot(
                    np.full((vals < lo).sum(), lo), jit[vals < lo], "<", color="tab:orange", ms=4
                )
            c = v[col]
            if c["mean"] is not None:
                xerr = None
                if c["lo"] is not None and c["hi"] is not None:
                    xerr = [[max(0.0, c["mean"] - c["lo"])], [max(0.0, c["hi"] - c["mean"])]]
                ax.errorbar(c["mean"], yi, xerr=xerr, fmt="o", color="tab:red", capsize=3, ms=4)
        if lim is not None:
            ax.set_xlim(*lim)
        if col == "min_clearance_m":
            ax.axvline(0.0, color="black", lw=0.8, ls=":")
        extra = f"; {beyond} beyond the axis" if beyond else ""
        ax.set_title(f"{label} ({unit}){extra}", fontsize=9)
        ax.tick_params(axis="x", labelsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    p = Path(path)
    write_bytes_atomic(p, buf.getvalue())
    return p

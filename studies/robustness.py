"""The robustness page: every planner and solver under each plant and current condition.

    auvoa compare --config studies/configs/robustness.toml --executor process --out robustness.parquet
    python -m studies.robustness robustness.parquet --config studies/configs/robustness.toml

writes ``docs/generated/robustness.md`` (the tables) and ``docs/img/robustness.png`` (success
rates as a heat map). Variants are named ``PLANNER[+SOLVER]@CONDITION`` by the study config's
``[[conditions]]``. Rates count *distinct* episodes: where the seeds of a scenario gave
identical episodes (a deterministic planner in a noiseless scenario), they are one sample,
not several, so the Wilson intervals are not narrowed by copies.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from studies.atomic import write_bytes_atomic, write_text_atomic
from studies.plots import png_bytes
from studies.stats import markdown_table, mean_ci, wilson

#: Columns that identify an episode's outcome (timings excluded: they vary between reruns).
OUTCOME = (
    "success", "captured", "collision", "tracking_time_s", "min_clearance_m",
    "max_yaw_rate_radps", "max_accel_mps2", "path_length_m",
)  # fmt: skip


def _split(variant: str) -> tuple[str, str]:
    head, _, cond = variant.rpartition("@")
    return (head, cond) if head else (variant, "")


def distinct_episodes(rows: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """One row per distinct (variant, scenario, outcome): seeds that repeat an episode fold."""
    seen: set[tuple] = set()
    out = []
    for r in sorted(rows, key=lambda r: (r["variant"], r["scenario"], r["seed"])):
        key = (
            r["variant"],
            r["scenario"],
            *tuple(None if r.get(c) is None else round(float(r[c]), 9) for c in OUTCOME),
        )
        if key not in seen:
            seen.add(key)
            out.append(r)
    return out


def tabulate(
    rows: Sequence[Mapping[str, Any]], conditions: Sequence[str], order: Sequence[str] = ()
) -> dict[str, Any]:
    """Per (planner, condition): distinct episodes, successes, Wilson interval, clearance.

    ``order`` lists the planner (variant-without-condition) names in the order to show.
    """
    rows = distinct_episodes(rows)
    planners: list[str] = list(order)
    cells: dict[tuple[str, str], dict[str, Any]] = {}
    for r in rows:
        p, c = _split(r["variant"])
        if p not in planners:
            planners.append(p)
        cells.setdefault((p, c), {"rows": []})["rows"].append(r)
    planners = [p for p in planners if any(k[0] == p for k in cells)]
    for cell in cells.values():
        g = cell["rows"]
        k = sum(bool(r["success"]) for r in g)
        cell["k"], cell["n"] = k, len(g)
        cell["rate"], cell["lo"], cell["hi"] = wilson(k, len(g))
        cl = [r["min_clearance_m"] for r in g if r.get("min_clearance_m") is not None]
        cell["clearance"] = mean_ci(cl)
        cell["failed"] = sorted({r["scenario"] for r in g if not r["success"]})
    return {"planners": planners, "conditions": list(conditions), "cells": cells}


def _cell(c: Mapping[str, Any] | None) -> str:
    if c is None:
        return "–"
    return f"{c['k']}/{c['n']} ({c['lo']:.2f}–{c['hi']:.2f})"


def breaks_first(tab: Mapping[str, Any]) -> list[str]:
    """Per planner: the first condition (in the config's order) whose success rate falls below
    the first condition's, and the scenarios that failed there."""
    lines = []
    conds = tab["conditions"]
    for p in tab["planners"]:
        ref = tab["cells"].get((p, conds[0]))
        if ref is None:
            continue
        worse = None
        for c in conds[1:]:
            cell = tab["cells"].get((p, c))
            if cell is not None and cell["rate"] < ref["rate"]:
                worse = (c, cell)
                break
        tight = min(
            (c for c in conds if (p, c) in tab["cells"]),
            key=lambda c: (
                tab["cells"][(p, c)]["clearance"][0]
                if math.isfinite(tab["cells"][(p, c)]["clearance"][0])
                else math.inf
            ),
        )
        tight_m = tab["cells"][(p, tight)]["clearance"][0]
        tail = f"; its clearance is smallest under `{tight}` ({tight_m:.2f} m)"
        if worse is None:
            lines.append(
                f"- `{p}`: no condition lowers its success rate below `{conds[0]}`'s "
                f"({ref['k']}/{ref['n']}){tail}."
            )
        else:
            c, cell = worse
            failed = ", ".join(f"`{s}`" for s in cell["failed"]) or "–"
            lines.append(
                f"- `{p}`: first drops under `{c}` ({cell['k']}/{cell['n']}, from "
                f"{ref['k']}/{ref['n']} under `{conds[0]}`); failed there: {failed}{tail}."
            )
    return lines


def render(
    tab: Mapping[str, Any], *, n_rows: int, code: str, command: str, descriptions: Mapping[str, str]
) -> str:
    conds = tab["conditions"]
    succ = [[f"`{p}`"] + [_cell(tab["cells"].get((p, c))) for c in conds] for p in tab["planners"]]
    clear = []
    for p in tab["planners"]:
        row = [f"`{p}`"]
        for c in conds:
            cell = tab["cells"].get((p, c))
            m = cell["clearance"][0] if cell else math.nan
            row.append(f"{m:.2f}" if math.isfinite(m) else "–")
        clear.append(row)
    cond_rows = [[f"`{c}`", descriptions.get(c, "")] for c in conds]
    return "\n".join(
        [
            f"<!-- generated by `{command}`; do not edit -->\n",
            f"{n_rows} episodes ({sum(cell['n'] for cell in tab['cells'].values())} distinct); "
            f"code version `{code}`.\n",
            "Conditions:\n",
            markdown_table(["condition", "what it is"], cond_rows),
            "Successes / distinct episodes (Wilson 95 % interval), per planner and condition:\n",
            markdown_table(["planner"] + [f"`{c}`" for c in conds], succ),
            "Mean minimum clearance (m; negative: a collision), over distinct episodes:\n",
            markdown_table(["planner"] + [f"`{c}`" for c in conds], clear),
            "What breaks first (conditions in the order above):\n",
            "\n".join(breaks_first(tab)) + "\n",
        ]
    )


def figure(tab: Mapping[str, Any], *, dpi: int = 90) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    P, C = tab["planners"], tab["conditions"]
    rate = np.full((len(P), len(C)), np.nan)
    for i, p in enumerate(P):
        for j, c in enumerate(C):
            cell = tab["cells"].get((p, c))
            if cell is not None:
                rate[i, j] = cell["rate"]
    fig, ax = plt.subplots(figsize=(1.0 + 0.95 * len(C), 0.9 + 0.45 * len(P)))
    im = ax.imshow(rate, vmin=0.0, vmax=1.0, cmap="RdYlGn", aspect="auto")
    for i, p in enumerate(P):
        for j, c in enumerate(C):
            cell = tab["cells"].get((p, c))
            if cell is not None:
                ax.text(j, i, f"{cell['k']}/{cell['n']}", ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(C)), C, rotation=35, ha="right", fontsize=8)
    ax.set_yticks(range(len(P)), P, fontsize=8)
    ax.set_title("success rate by planner and plant / current condition", fontsize=10)
    fig.colorbar(im, ax=ax, fraction=0.03, pad=0.02)
    fig.tight_layout()
    data = png_bytes(fig, dpi=dpi)
    plt.close(fig)
    return data


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", help="the study's .parquet result file")
    ap.add_argument("--config", required=True, help="the study config that produced it")
    ap.add_argument("--out", default="docs/generated/robustness.md")
    ap.add_argument("--figure", default="docs/img/robustness.png")
    args = ap.parse_args(argv)
    from studies.sweep import read_provenance, read_results
    from toolkit.scenarios import read_toml

    raw = read_toml(args.config)
    conditions = [c["name"] for c in raw.get("conditions", [])]
    descriptions = {c["name"]: c.get("description", "") for c in raw.get("conditions", [])}
    df = read_results(args.results)
    rows = df.astype(object).where(df.notna(), None).to_dict("records")
    prov = read_provenance(args.results)
    from studies.sweep.provenance import code_label

    code = code_label(prov)
    from studies.sweep import load_study

    order = list(dict.fromkeys(_split(v.name)[0] for v in load_study(args.config).variants))
    tab = tabulate(rows, conditions, order)
    command = (
        f"auvoa compare --config {args.config} --executor process --out {Path(args.results).name}"
        f" && python -m studies.robustness {Path(args.results).name} --config {args.config}"
    )
    text = render(tab, n_rows=len(rows), code=str(code), command=command, descriptions=descriptions)
    write_text_atomic(Path(args.out), text)
    write_bytes_atomic(Path(args.figure), figure(tab))
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

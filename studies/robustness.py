"""The robustness page: every planner under each plant, hull and current condition.

One command runs (or resumes) the study and writes the page::

    nice -n 10 python -m studies.robustness --config studies/configs/robustness.toml \
        --executor process --workers 2

runs every episode of the config not yet in ``--results`` (default: the config's ``out``,
``robustness.parquet``; finished episodes are never rerun) and writes
``docs/generated/robustness.md`` (the tables) and ``docs/img/robustness.png`` (success rates as
a heat map). ``--quick`` runs a small slice of it (a paper scenario and two family draws, two
planners, three conditions) for tests. Variants are named ``PLANNER[+SOLVER]@CONDITION`` by the
study config's ``[[conditions]]``.

Before any episode runs, every condition's step is checked on every scenario of the study
(:func:`step_guard`, :func:`toolkit.plant.step_error`): a step too coarse for the hull exits 2
with one line naming the condition, the scenario and the largest stable step.

Samples: the encounters are grouped into *suites* (:func:`suite_of`): the paper scenarios, each
scenario family (its seeded draws, ``family:NAME/seed=S/index=I``, each drawn from its own
``SeedSequence([S, crc32(NAME), I])``) and the Imazu situations. The page shows the overall
table per (planner, condition) and one table per suite, and says how many samples each cell
has (:func:`samples_table`). Rates count *distinct* episodes: where the seeds of a scenario
gave identical episodes (a deterministic planner in a noiseless scenario), they are one sample,
not several, so the Wilson intervals are not narrowed by copies. Paired comparisons count, per
planner, the encounters that succeed under a condition and fail under the reference condition
(``eq2``) and the reverse, with the two-sided exact sign test on those discordant pairs.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from studies.atomic import write_bytes_atomic, write_text_atomic
from studies.plots import png_bytes
from studies.stats import markdown_table, mean_ci, wilson

#: Columns that identify an episode's outcome (timings excluded: they vary between reruns).
OUTCOME = (
    "success", "captured", "collision", "diverged", "tracking_time_s", "min_clearance_m",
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


def suite_of(scenario: str) -> str:
    """The suite an encounter belongs to: its family's name (``family:NAME/...``), ``paper``
    for the paper scenarios, else the scenario's own name."""
    if scenario.startswith("family:"):
        from toolkit.scenarios.families import parse_case_id

        return parse_case_id(scenario)[0]
    if scenario.startswith("paper-"):
        return "paper"
    return scenario


def suites(scenarios: Sequence[str]) -> dict[str, list[str]]:
    """The study's scenarios grouped by :func:`suite_of`, in the order they first appear."""
    out: dict[str, list[str]] = {}
    for s in scenarios:
        out.setdefault(suite_of(s), []).append(s)
    return out


def _ranges(values: Sequence[int]) -> str:
    """``0–19`` for a run of integers, ``0–2, 5`` otherwise."""
    v = sorted(set(values))
    parts, start = [], 0
    for i in range(1, len(v) + 1):
        if i == len(v) or v[i] != v[i - 1] + 1:
            a, b = v[start], v[i - 1]
            parts.append(f"{a}" if a == b else f"{a}–{b}")
            start = i
    return ", ".join(parts)


def suite_kind(name: str, members: Sequence[str]) -> str:
    """``"seeded draws"`` for a family's cases, ``"fixed encounters"`` for the paper scenarios
    and the unperturbed Imazu situations (``family:imazu/seed=0``), ``"encounters"`` else."""
    from toolkit.scenarios.families import parse_case_id

    if name == "paper":
        return "fixed encounters"
    if not all(m.startswith("family:") for m in members):
        return "encounters"
    if name == "imazu" and {parse_case_id(m)[1] for m in members} == {0}:
        return "fixed encounters"
    return "seeded draws"


def samples_table(scenarios: Sequence[str], seeds: Sequence[int]) -> list[list[str]]:
    """Per suite: how many encounters each (planner, condition) cell holds and what they are.

    A family's cases are independent draws (each from its own ``SeedSequence([S, crc32(NAME),
    I])``); ``family:imazu/seed=0`` is the unperturbed standard suite (fixed situations).
    """
    from toolkit.scenarios.families import parse_case_id

    ep = ", ".join(str(x) for x in seeds)
    out = []
    for name, members in suites(scenarios).items():
        kind = suite_kind(name, members)
        fam = [parse_case_id(m) for m in members if m.startswith("family:")]
        if name == "paper":
            what = f"the paper scenarios ({', '.join(members)}), fixed"
        elif name == "imazu" and kind == "fixed encounters":
            nos = _ranges([f[2] + 1 for f in fam])
            what = f"the standard Imazu situations (seed 0, unperturbed; no. {nos}), fixed"
        elif kind == "seeded draws":
            fseeds = sorted({f[1] for f in fam})
            what = (
                f"independently seeded draws: family seed {', '.join(map(str, fseeds))}, "
                f"index {_ranges([f[2] for f in fam])}"
            )
        else:
            what = ", ".join(members)
        out.append([f"`{name}`", str(len(members)), what, ep])
    return out


def step_guard(study: Any) -> str | None:
    """Why some condition's step is too coarse for its hull (None if every step is fine):
    :func:`studies.sweep.guard.step_problem` naming the condition."""
    from studies.sweep.guard import step_problem

    return step_problem(study, label=lambda v: f"condition {_split(v.name)[1] or v.name!r}")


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
        cell["diverged"] = sum(bool(r.get("diverged")) for r in g)
        cell["collisions"] = sum(bool(r["collision"]) for r in g)
    return {"planners": planners, "conditions": list(conditions), "cells": cells}


def paired(
    rows: Sequence[Mapping[str, Any]], conditions: Sequence[str], reference: str,
    planners: Sequence[str],
) -> list[list[str]]:  # fmt: skip
    """Per planner and condition: ``b / c`` discordant encounters against ``reference`` (``b``:
    succeeds here, fails there) and the exact two-sided sign-test p-value of ``b`` among
    ``b + c``; encounters are matched by (scenario, seed)."""
    from scipy.stats import binomtest

    won: dict[tuple[str, str], dict[tuple[str, int], bool]] = {}
    for r in rows:
        p, c = _split(r["variant"])
        won.setdefault((p, c), {})[(r["scenario"], int(r["seed"]))] = bool(r["success"])
    out = []
    for p in planners:
        ref = won.get((p, reference))
        if ref is None:
            continue
        line = [f"`{p}`"]
        for c in conditions:
            if c == reference:
                continue
            here = won.get((p, c), {})
            keys = sorted(set(ref) & set(here))
            b = sum(here[k] and not ref[k] for k in keys)
            d = sum(ref[k] and not here[k] for k in keys)
            pv = binomtest(b, b + d).pvalue if b + d else 1.0
            line.append(f"+{b} / -{d} (p {pv:.2f})")
        out.append(line)
    return out


def hull_table() -> list[list[str]]:
    """Each coefficient set: its source, cross-flow damping, steady turn at full rudder and
    zero rudder (1 m/s), and the Eq. (1) fit at 1 m/s (:func:`toolkit.identification.identify_eq1`)."""
    from studies.manoeuvres import steady_turn
    from toolkit.identification import identify_eq1
    from toolkit.plant import HULLS, VehicleModelSpec
    from toolkit.vehicle import VehicleParams

    params = VehicleParams(cruise_speed=1.0, max_speed=2.0)
    out = []
    for name, h in HULLS.items():
        spec = VehicleModelSpec(plant="eq2", hull=name)  # type: ignore[arg-type]
        fit = identify_eq1(spec, params)
        full = steady_turn(name, 1.0, h.max_rudder)
        zero = steady_turn(name, 1.0, 0.0)
        zero_s = "straight" if not math.isfinite(zero[1]) else f"{zero[1]:.1f} m"
        out.append([
            f"`{name}`", h.source, f"{h.Y_vv:.0f} / {h.N_rr:.1f}",
            f"{math.degrees(h.max_rudder):.1f}", f"{full[1]:.1f} m, {full[0]:.1f} deg/s", zero_s,
            f"{fit.tau_v:.2f} / {fit.tau_psi:.2f} / {math.degrees(fit.max_yaw_rate):.2f}",
        ])  # fmt: skip
    return out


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
            failed = ", ".join(f"`{s}`" for s in cell["failed"][:6]) or "–"
            if len(cell["failed"]) > 6:
                failed += f" and {len(cell['failed']) - 6} more"
            lines.append(
                f"- `{p}`: first drops under `{c}` ({cell['k']}/{cell['n']}, from "
                f"{ref['k']}/{ref['n']} under `{conds[0]}`); failed there: {failed}{tail}."
            )
    return lines


def render(
    tab: Mapping[str, Any], *, n_rows: int, code: str, command: str, total: int | None = None,
    descriptions: Mapping[str, str], pairs: Sequence[Sequence[str]] = (), reference: str = "",
    hulls: Sequence[Sequence[str]] = (), samples: Sequence[Sequence[str]] = (),
    by_suite: Mapping[str, Mapping[str, Any]] | None = None,
) -> str:  # fmt: skip
    conds = tab["conditions"]

    def succ_rows(t: Mapping[str, Any]) -> list[list[str]]:
        return [[f"`{p}`"] + [_cell(t["cells"].get((p, c))) for c in conds] for p in t["planners"]]

    succ = succ_rows(tab)
    clear = []
    for p in tab["planners"]:
        row = [f"`{p}`"]
        for c in conds:
            cell = tab["cells"].get((p, c))
            m = cell["clearance"][0] if cell else math.nan
            row.append(f"{m:.2f}" if math.isfinite(m) else "–")
        clear.append(row)
    cond_rows = [[f"`{c}`", descriptions.get(c, "")] for c in conds]
    coll = [
        [f"`{p}`"] + [
            (lambda cell: "–" if cell is None else f"{cell['collisions']} / {cell['diverged']}")(
                tab["cells"].get((p, c))
            )
            for c in conds
        ]
        for p in tab["planners"]
    ]  # fmt: skip
    extra: list[str] = []
    if hulls:
        extra += [
            "Coefficient sets (Y_vv kg/m, N_rr kg m^2; steady turns at 1 m/s; the Eq. (1) fit at "
            "1 m/s: tau_v s / tau_psi s / r_max deg/s, which the Eq. (1) planners predict with):\n",
            markdown_table(
                [
                    "hull",
                    "source",
                    "Y_vv / N_rr",
                    "rudder limit (deg)",
                    "full-rudder turn",
                    "zero-rudder turn",
                    "Eq. 1 fit",
                ],
                hulls,
            ),
        ]
    per_suite: list[str] = []
    for name, t in (by_suite or {}).items():
        n = sorted({cell["n"] for cell in t["cells"].values()})
        per_suite += [
            f"`{name}` ({'/'.join(map(str, n))} {t.get('kind', 'encounters')} per cell): "
            "successes / distinct episodes (Wilson 95 % interval):\n",
            markdown_table(["planner"] + [f"`{c}`" for c in conds], succ_rows(t)),
        ]
    if pairs:
        others = [c for c in conds if c != reference]
        extra += [
            f"Paired against `{reference}` (same encounters): +encounters that succeed here and "
            f"fail under `{reference}` / -the reverse (exact sign-test p on the discordant "
            "pairs):\n",
            markdown_table(["planner"] + [f"`{c}`" for c in others], [list(r) for r in pairs]),
        ]
    return "\n".join(
        [
            f"<!-- generated by `{command}`; do not edit -->\n",
            f"{n_rows} episodes ({sum(cell['n'] for cell in tab['cells'].values())} distinct); "
            f"code version `{code}`.\n",
            *(
                [f"**Incomplete**: {n_rows} of the study's {total} episodes (the rest not run).\n"]
                if total is not None and n_rows < total
                else []
            ),
            "Conditions:\n",
            markdown_table(["condition", "what it is"], cond_rows),
            *(
                [
                    "Samples: every (planner, condition) cell runs the same encounters "
                    "(paired), one episode per encounter and episode seed. A family's samples "
                    "are independently seeded draws; a fixed suite's are its encounters, one "
                    "deterministic episode each (the sensors are noiseless: another episode "
                    "seed would repeat it):\n",
                    markdown_table(
                        ["suite", "encounters per cell", "what they are", "episode seeds"], samples
                    ),
                ]
                if samples
                else []
            ),
            "Successes / distinct episodes (Wilson 95 % interval), per planner and condition, "
            "all suites:\n",
            markdown_table(["planner"] + [f"`{c}`" for c in conds], succ),
            "Mean minimum clearance (m; negative: a collision), over distinct episodes:\n",
            markdown_table(["planner"] + [f"`{c}`" for c in conds], clear),
            "Collisions / diverged integrations (the rest of the failures: target not captured "
            "in time):\n",
            markdown_table(["planner"] + [f"`{c}`" for c in conds], coll),
            *extra,
            "What breaks first (conditions in the order above):\n",
            "\n".join(breaks_first(tab)) + "\n",
            *(["Per suite (the same episodes as above, split by suite):\n"] if per_suite else []),
            *per_suite,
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
    ax.set_title("success rate by planner and condition (all suites)", fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.03, pad=0.02)
    fig.tight_layout()
    data = png_bytes(fig, dpi=dpi)
    plt.close(fig)
    return data


#: ``--quick``: a small slice of the study, for tests (the same code path): a paper scenario
#: and two draws of one family, so the per-suite tables and the samples table are exercised.
QUICK = {
    "scenarios": ["paper-s4", {"family": "head-on", "count": 2, "seed": 3}],
    "planners": ["tapf", "vo"],
    "solvers": [],
    "baseline": None,
}
QUICK_CONDITIONS = ("eq1", "eq2", "eq2-c0.5-cross")

#: Exit status of bad input (one line on stderr) and of an interrupt.
EXIT_BAD_INPUT, EXIT_INTERRUPTED = 2, 130


def main(argv: list[str] | None = None) -> int:
    """Run the study (or render its results) and write the page; 2 on bad input."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", required=True, help="the study config (robustness.toml)")
    ap.add_argument("--results", help="the study's .parquet result file (default: its out)")
    ap.add_argument("--executor", default="serial", choices=["serial", "process"])
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--quick", action="store_true", help="a small slice of the study (tests)")
    ap.add_argument(
        "--no-run", action="store_true", help="render the result file as it is (run nothing)"
    )
    ap.add_argument("--out", default="docs/generated/robustness.md")
    ap.add_argument("--figure", default="docs/img/robustness.png")
    args = ap.parse_args(argv)
    from studies.entry import run_guarded

    # ConfigError, a too-coarse step, the library's argument checks, a full disk, Ctrl-C.
    return run_guarded("python -m studies.robustness", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    from studies.atomic import check_output_file
    from studies.lifeline import check_workers
    from studies.sweep import read_provenance, run_study
    from studies.sweep.config import resolve_study
    from studies.sweep.provenance import code_label
    from toolkit.scenarios import read_toml

    check_workers(args.workers, "--workers")
    raw = read_toml(args.config)
    if args.quick:
        raw.update(QUICK)
        raw["conditions"] = [c for c in raw.get("conditions", []) if c["name"] in QUICK_CONDITIONS]
    study = resolve_study(raw, source=args.config, base=Path(args.config).parent,
                          out=args.results)  # fmt: skip
    for path, flag in ((study.out, "--results"), (Path(args.out), "--out"),
                       (Path(args.figure), "--figure")):  # fmt: skip
        check_output_file(path, flag)
    if args.no_run:  # render what the result file holds (an interrupted study: partial)
        from studies.sweep import expand_tasks, read_results

        df = read_results(study.out)
        keys = {t.task_key for t in expand_tasks(study)}  # rows of this study only
        rows = [
            r
            for r in df.astype(object).where(df.notna(), None).to_dict("records")
            if r["task_key"] in keys
        ]
        total = len(keys)
    else:
        # Before any episode: a step too coarse for a condition's hull (not task by task).
        too_coarse = step_guard(study)
        if too_coarse:
            raise ValueError(f"{args.config}: {too_coarse}")
        res = run_study(study, executor=args.executor, workers=args.workers, quiet=True)
        if res.errors:
            for key, err in res.errors.items():
                sys.stderr.write(f"python -m studies.robustness: task {key} failed: {err}\n")
            return 1
        rows, total = [dict(r) for r in res.rows], res.total
    conditions = [c["name"] for c in raw.get("conditions", [])]
    descriptions = {c["name"]: c.get("description", "") for c in raw.get("conditions", [])}
    code = code_label(read_provenance(study.out))
    order = list(dict.fromkeys(_split(v.name)[0] for v in study.variants))
    tab = tabulate(rows, conditions, order)
    groups = suites(study.scenarios)
    by_suite = {}
    for name, members in groups.items():
        keep = set(members)
        by_suite[name] = tabulate(
            [r for r in rows if r["scenario"] in keep], conditions, tab["planners"]
        )
        by_suite[name]["kind"] = suite_kind(name, members)
    reference = "eq2" if "eq2" in conditions else conditions[0]
    command = (
        f"nice -n 10 python -m studies.robustness --config {args.config}"
        + (" --quick" if args.quick else "")
        + " --executor process --workers 2"
    )
    text = render(
        tab, n_rows=len(rows), total=total, code=str(code), command=command, descriptions=descriptions,
        pairs=paired(rows, conditions, reference, tab["planners"]), reference=reference,
        hulls=hull_table(), samples=samples_table(study.scenarios, study.seeds), by_suite=by_suite,
    )  # fmt: skip
    write_text_atomic(Path(args.out), text)
    write_bytes_atomic(Path(args.figure), figure(tab))
    print(text)
    return 0


if __name__ == "__main__":
    from studies.entry import module_main

    raise SystemExit(module_main("studies.robustness", main))

"""``auvoa reproduce --search``: every claim over the combinations of reading alternatives.

A reading set is applied to every scenario at once (never per scenario). The claims split
into two independent groups by the axes they depend on (:mod:`studies.reproduce.claims`):
Sections 4.1/4.3 (planner and scenario axes) and Section 4.2 (tracker and data axes). Each
group's combinations are evaluated exhaustively when there are at most ``max_exhaustive`` of
them, otherwise ``budget`` of them are sampled by Optuna's TPE sampler (seeded), maximising
the number of reproduced claims; a full reading set's verdicts are the union of its two
groups', so the set that reproduces the most claims is the best of each group.

The episodes run on the sweep machinery (:func:`studies.sweep.run.run_study` with explicit
tasks: journaled, resumable, any executor); a task's key is the hash of its complete
configuration, so an episode shared by many reading sets (every SCD-SAPF run, for instance,
ignores the TAPF axes) runs once. The Section 4.2 cells run in this process (a batched
tracker bank per motion and model, cached on their effective inputs).
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from studies.atomic import write_text_atomic
from studies.reproduce.claims import (
    ORDER,
    RUNS,
    S42_AXES,
    Claim,
    planner_claims,
    section42_claims,
)
from studies.reproduce.readings import AXES, ReadingSet, primary_reading, with_choices
from studies.reproduce.runs import settings_for
from studies.stats import markdown_table

PLANNER_AXES = (
    "tapf_attraction",
    "tapf_speed",
    "auv_speed",
    "s5_noise",
    "obstacle_radius",
    "scd_cost",
)
#: Largest group evaluated exhaustively; larger groups are sampled with Optuna.
MAX_EXHAUSTIVE = 256
#: Seeds of the noisy scenario and of the Section 4.2 cells (full / --quick): the full search
#: runs the noisy scenario on the claim pages' 20 seeds, so that the primary set's row agrees
#: with them.
SEEDS = {"full": (20, 5), "quick": (2, 2)}


@dataclass(frozen=True)
class GroupResult:
    """Claims of one group for each evaluated combination (``choices`` -> claims)."""

    axes: tuple[str, ...]
    combos: list[dict[str, Any]]
    claims: list[list[Claim]]
    method: str


def _combos(axes: Sequence[str], fixed: Mapping[str, Any]) -> list[dict[str, Any]]:
    alts = [AXES[a].alternatives if a not in fixed else (fixed[a],) for a in axes]
    return [dict(zip(axes, c, strict=True)) for c in itertools.product(*alts)]


# --------------------------------------------------------------------------- planner group
def _tasks_for(reading: ReadingSet, noisy_seeds: int) -> dict[str, list[Any]]:
    """Sweep tasks of every run the planner claims need, by run label: the run spec's settings
    of each run (:func:`studies.reproduce.runs.settings_for`, what ``auvoa reproduce`` runs)
    on its seeds."""
    from studies.sweep.config import stable_hash
    from studies.sweep.provenance import source_hash
    from studies.sweep.tasks import scenario_hash, task_for

    out: dict[str, list[Any]] = {}
    for label, (scenario, planner, extra, noisy) in RUNS.items():
        st = settings_for(planner, reading, scenario, **extra)
        # Resolved (every default filled in), as the sweep's variants are: a changed default
        # is a different task. The source's hash keys it too, so a rerun after a code change
        # (committed or not) never reuses an episode of the old code.
        h = stable_hash({**st.to_dict(), "code": source_hash()})
        sha = scenario_hash(scenario)
        out[label] = [
            task_for(st, f"{label}-{h[:8]}", h, scenario, sha, seed)
            for seed in range(noisy_seeds if noisy else 1)
        ]
    return out


#: The runs judged by R-deadlock, whose stop needs the episode's speed trace (the sweep store
#: keeps metrics only): re-simulated in this process (TAPF, well under a second each).
DEADLOCK_RUNS = ("s1-tapf", "s2-tapf")


def _stopped_s(t: Any) -> float | None:
    """R-deadlock's stop of one task's episode (:func:`studies.reproduce.rules.stopped_at`)."""
    from studies.reproduce.rules import stopped_at
    from studies.spec import for_scenario, run

    ep, _ = run(for_scenario(t.settings(), t.scenario, t.seed, source="reproduce"))
    return stopped_at(ep.rows["t"], ep.rows["auv_speed"])


def rebuild_if_corrupt(store: Path) -> bool:
    """Delete the hidden episode cache at ``store`` (Parquet file and journal) when it cannot
    be read, so that the search rebuilds it instead of failing until a user finds it.

    Returns True when it was deleted (a line on stderr says so)."""
    import sys

    from studies.sweep.store import ResultStore

    rs = ResultStore(store)
    try:
        rs.load()
    except (OSError, ValueError) as exc:  # pyarrow's ArrowInvalid and decode errors included
        for p in (rs.path, rs.journal):
            p.unlink(missing_ok=True)
        print(
            f"auvoa reproduce --search: cache {store} unreadable ({type(exc).__name__}); "
            "rebuilding it",
            file=sys.stderr,
        )
        return True
    return False


def _run_tasks(tasks: list[Any], out: Path, executor: str, workers: int | None) -> dict[str, Any]:
    """Run the tasks not yet in the store at ``out``; returns ``task_key -> row``."""
    import dataclasses

    from studies.sweep.config import Study
    from studies.sweep.run import run_study

    unique = list({t.task_key: t for t in tasks}.values())
    ordered = [dataclasses.replace(t, order=i) for i, t in enumerate(unique)]
    study = Study(
        name="reproduce-search",
        description="auvoa reproduce --search: the claims' episodes under every reading set",
        variants=(),
        scenarios=tuple(sorted({t.scenario for t in ordered})),
        seeds=tuple(sorted({t.seed for t in ordered})),
        seed_entropy=None,
        baseline=None,
        out=out,
        source="auvoa reproduce --search",
    )
    _drop_if_corrupt(out)
    res = run_study(study, executor=executor, workers=workers, tasks=ordered, prune=True)
    if res.errors:
        first = next(iter(res.errors.values()))
        raise RuntimeError(f"{len(res.errors)} search episodes failed, e.g. {first}")
    return {r["task_key"]: r for r in res.rows}


def _drop_if_corrupt(path: Path) -> bool:
    """The hidden episode cache verifies itself: a file that cannot be read back whole (cut,
    overwritten, not an auvoa result file) is removed, with its journal, and rebuilt by the
    run, instead of wedging every later ``--search``. True if it was removed."""
    import sys

    from studies.sweep.store import ResultStore

    store = ResultStore(path)
    if not (store.path.exists() or store.journal.exists()):
        return False
    try:
        store.load()
        return False
    except Exception as exc:  # pyarrow's ArrowInvalid, OSError, a ConfigError, bad JSON
        reason = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        for f in (store.path, store.journal):
            f.unlink(missing_ok=True)
        sys.stderr.write(f"auvoa reproduce: {path} was unreadable ({reason}); rebuilding it\n")
        return True


def planner_group(
    fixed: Mapping[str, Any],
    *,
    noisy_seeds: int,
    store: Path,
    executor: str,
    workers: int | None,
    budget: int,
) -> GroupResult:
    base = primary_reading()
    combos = _combos(PLANNER_AXES, fixed)

    def readings(cs: list[dict[str, Any]]) -> list[ReadingSet]:
        return [with_choices(base, c, "search") for c in cs]

    stops: dict[str, float | None] = {}

    def evaluate(cs: list[dict[str, Any]]) -> list[list[Claim]]:
        rs = readings(cs)
        plans = [_tasks_for(r, noisy_seeds) for r in rs]
        rows = _run_tasks(
            [t for p in plans for ts in p.values() for t in ts], store, executor, workers
        )
        for p in plans:
            for lab in DEADLOCK_RUNS:
                for t in p[lab]:
                    if t.task_key not in stops:
                        stops[t.task_key] = _stopped_s(t)
        return [
            planner_claims(
                {
                    lab: [{**rows[t.task_key], "stopped_s": stops.get(t.task_key)} for t in ts]
                    for lab, ts in p.items()
                }
            )
            for p in plans
        ]

    if len(combos) <= MAX_EXHAUSTIVE:
        return GroupResult(PLANNER_AXES, combos, evaluate(combos), "exhaustive")
    chosen = _optuna_pick(PLANNER_AXES, fixed, budget, lambda c: evaluate([c])[0])
    return GroupResult(PLANNER_AXES, chosen, evaluate(chosen), f"optuna TPE, {budget} trials")


def _optuna_pick(
    axes: Sequence[str], fixed: Mapping[str, Any], budget: int, score: Any
) -> list[dict[str, Any]]:
    """``budget`` distinct combinations chosen by TPE maximising the reproduced count."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="maximize", sampler=optuna.samplers.TPESampler(seed=0))
    seen: dict[str, dict[str, Any]] = {}

    def objective(trial: Any) -> float:
        c = {
            a: fixed[a]
            if a in fixed
            else AXES[a].alternatives[
                trial.suggest_categorical(a, list(range(len(AXES[a].alternatives))))
            ]
            for a in axes
        }
        seen[json.dumps(c, sort_keys=True)] = c
        return float(sum(cl.verdict == "reproduced" for cl in score(c)))

    study.optimize(objective, n_trials=budget)
    return [seen[k] for k in sorted(seen)]


# --------------------------------------------------------------------------- Section 4.2 group
def section42_group(fixed: Mapping[str, Any], *, seeds: int) -> GroupResult:
    from studies.section42.page import _cells, reading_inputs
    from studies.section42.study import (
        HORIZON,
        MOTIONS,
        WARMUP_S,
        motion_setup,
        prediction_errors,
    )
    from studies.sweep.config import stable_hash

    base = primary_reading()
    combos = _combos(S42_AXES, fixed)
    models = ("cv", "ca", "agauss", "imm-igauss")
    cache: dict[str, Any] = {}
    out = []
    for c in combos:
        kw = reading_inputs(with_choices(base, c, "search"))
        study = {}
        for mid in MOTIONS:
            setup = motion_setup(mid, overrides=kw["scenario_overrides"].get(mid))
            truth_key = stable_hash(setup.motion.model_dump(mode="json"))
            for model in models:
                tr = dict(kw["tracker_overrides"])
                if model != "agauss":
                    tr.pop("agauss_b", None)  # only Eq. 14 reads b
                key = stable_hash({"m": truth_key, "model": model, "tr": tr, "s": seeds})
                if key not in cache:
                    cache[key] = prediction_errors(
                        setup, model=model, seeds=range(seeds), tracker_overrides=tr
                    )
                study[(mid, model)] = cache[key]
        out.append(section42_claims(_cells(study, HORIZON, WARMUP_S)))
    return GroupResult(tuple(S42_AXES), combos, out, "exhaustive")


# --------------------------------------------------------------------------- report
def _n_reproduced(claims: Sequence[Claim]) -> int:
    return sum(c.verdict == "reproduced" for c in claims)


def _distance(c: Mapping[str, Any], primary: Mapping[str, Any]) -> int:
    return sum(c[a] != primary[a] for a in c)


def summarise(groups: Sequence[GroupResult]) -> dict[str, Any]:
    """Per claim: verdict under the primary set, under each one-axis change, the share of
    combinations in which it holds; and the best full set (ties: fewest changes from primary)."""
    primary = primary_reading().choices()
    claims: dict[str, Any] = {}
    best: dict[str, Any] = {}
    best_count = 0
    for g in groups:
        ranked = sorted(
            range(len(g.combos)),
            key=lambda i: (-_n_reproduced(g.claims[i]), _distance(g.combos[i], primary)),
        )
        b = ranked[0]
        best.update(g.combos[b])
        best_count += _n_reproduced(g.claims[b])
        prim = next((i for i, c in enumerate(g.combos) if all(c[a] == primary[a] for a in c)), None)
        for k, cid in enumerate(c.id for c in g.claims[0]):
            holds = [
                g.combos[i] for i in range(len(g.combos)) if g.claims[i][k].verdict == "reproduced"
            ]
            single = {}
            for i, c in enumerate(g.combos):
                d = [a for a in c if c[a] != primary[a]]
                if len(d) == 1:
                    single[f"{d[0]}={c[d[0]]}"] = g.claims[i][k].verdict
            claims[cid] = {
                "primary": g.claims[prim][k].verdict if prim is not None else None,
                "primary_reason": g.claims[prim][k].reason if prim is not None else None,
                "one_axis_changes": single,
                "holds_in": len(holds),
                "of": len(g.combos),
                "holds_nearest": min(holds, key=lambda c: _distance(c, primary)) if holds else None,
                "best_set": g.claims[b][k].verdict,
            }
    return {
        "groups": [
            {"axes": list(g.axes), "combinations": len(g.combos), "method": g.method}
            for g in groups
        ],
        "claims": {cid: claims[cid] for cid in ORDER if cid in claims},
        "best_set": best,
        "best_set_reproduced": best_count,
        "primary_reproduced": sum(v["primary"] == "reproduced" for v in claims.values()),
    }


RULES: dict[str, str] = {
    "tapf_attraction": "unit: the paper runs both planners 'under the same conditions'; "
    "SCD-SAPF's attraction is a unit vector, so TAPF's is too",
    "tapf_speed": "constant: three statements (Section 3.1's definition, Section 4.3's 'at a "
    "constant speed', Table 12's zero acceleration) against one (Section 4.1's 'stop moving')",
    "auv_speed": "derived: the paper's own TAPF times fix the speed by one rule; the files' "
    "speeds were our guess",
    "s5_noise": "path: the literal 'introduced along the obstacle's path'",
    "obstacle_radius": "1.0: not stated anywhere; the files' value, fixed before any run",
    "scd_cost": "toolkit: Eq. 20 is not ambiguous, so this axis is not a reading of the text but "
    "our change to it; the pages show the cost that avoids, and claims.md states the count "
    "under the literal Eq. 20 first and names every term the others add",
    "agauss_b": "matched: Eq. 15 replaces Eq. 14's 1/b² by λ/2; equal gains at the fuzzy "
    "output M compare the two laws under the same conditions",
    "sigma2_floor": "envelope: the Section 4.2 study's rule, stated before any run",
    "table6_ay": "implied: the table's own 200 s row implies 1 m/s²",
    "table7_y220": "corrected: the table's own 200 s row carried on gives 2180 m",
}


def readings_page(summary: Mapping[str, Any], cmd: str, seeds: tuple[int, int]) -> str:
    primary = primary_reading()
    p = [
        "# Readings of the paper\n",
        f"<!-- generated by `{cmd}`; do not edit by hand -->\n",
        "Every ambiguity the reproduction depends on is a named axis with alternatives "
        "(`studies/reproduce/readings.py`); a reading set picks one per axis and applies it to "
        "every scenario alike. The primary set "
        "(`studies/configs/readings/primary.toml`) is chosen by the rule in the last column, "
        "from the paper's text, before and independently of the search below; `auvoa "
        "reproduce --reading FILE` runs any other set.\n",
        "## The axes\n",
        markdown_table(
            ["axis", "alternatives", "the paper's text", "sets", "primary (rule)"],
            [
                [
                    f"`{a.name}`",
                    ", ".join(f"`{v}`" for v in a.alternatives),
                    a.paper,
                    a.sets,
                    f"`{getattr(primary, a.name)}`: {RULES[a.name].split(': ', 1)[1]}",
                ]
                for a in AXES.values()
            ],
        ),
        "## The search\n",
        f"Noisy scenario 5: {seeds[0]} seeds per set; Section 4.2: {seeds[1]} seeds per cell "
        "(the claim pages use 20). "
        + "; ".join(
            f"{', '.join(g['axes'])}: {g['combinations']} combinations ({g['method']})"
            for g in summary["groups"]
        )
        + f". Under the primary set {summary['primary_reproduced']} of {len(summary['claims'])} "
        f"claims are reproduced; the set that reproduces the most "
        f"({summary['best_set_reproduced']}) is "
        + ", ".join(f"`{a}={v}`" for a, v in summary["best_set"].items())
        + ".\n",
        "### Claims x readings\n",
        "Each column changes one axis from the primary set (R reproduced, p partly, "
        "n not reproduced, c not comparable); *holds in* counts the combinations of the "
        "claim's group in which it is reproduced, and *nearest* is the reading set closest "
        "to the primary under which it holds.\n",
    ]
    abbrev = {"reproduced": "R", "partly": "p", "not reproduced": "n", "not comparable": "c"}
    present = {k for v in summary["claims"].values() for k in v["one_axis_changes"]}
    cols = [
        f"{a.name}={alt}"
        for a in AXES.values()
        for alt in a.alternatives
        if f"{a.name}={alt}" in present
    ]
    rows = []
    for cid, v in summary["claims"].items():
        near = v["holds_nearest"]
        changes = (
            "–"
            if near is None
            else ", ".join(f"{a}={near[a]}" for a in near if near[a] != getattr(primary, a))
            or "primary"
        )
        rows.append(
            [f"`{cid}`", abbrev.get(v["primary"], "?")]
            + [abbrev.get(v["one_axis_changes"].get(c, ""), "") for c in cols]
            + [f"{v['holds_in']}/{v['of']}", changes]
        )
    claims_v = summary["claims"].values()
    rows.append(
        ["**reproduced**", str(sum(v["primary"] == "reproduced" for v in claims_v))]
        + [
            str(sum(v["one_axis_changes"].get(c, v["primary"]) == "reproduced" for v in claims_v))
            for c in cols
        ]
        + ["", ""]
    )
    p.append(markdown_table(["claim", "primary", *cols, "holds in", "nearest"], rows))
    p.append(
        "\nA claim with `–` under *nearest* is short under every reading tried. For the others "
        "short under the primary set, the readings that would reproduce them and why the "
        "primary keeps its own (choosing a reading because it makes a claim hold would fit the "
        "paper to itself; the rule of each axis is in the axes table):\n"
    )
    short = []
    for cid, v in summary["claims"].items():
        near = v["holds_nearest"]
        if v["primary"] == "reproduced" or near is None:
            continue
        changed = [a for a in near if near[a] != getattr(primary, a)]
        short.append(
            [
                f"`{cid}`",
                v["primary"],
                ", ".join(f"`{a}={near[a]}`" for a in changed),
                "; ".join(f"{a}: primary {RULES[a]}" for a in changed),
            ]
        )
    if short:
        p.append(
            markdown_table(
                [
                    "claim",
                    "primary verdict",
                    "would hold under",
                    "why the primary keeps its reading",
                ],
                short,
            )
        )
    else:
        p.append("None: every claim short under the primary set is short under every reading.\n")
    return "\n".join(p)


def main_search(
    *,
    out: Path,
    quick: bool,
    executor: str = "process",
    workers: int | None = None,
    fixed: Mapping[str, Any] | None = None,
    budget: int = 40,
) -> dict[str, Any]:
    """Run the search; write ``search.json`` and ``readings.md`` under ``out``.

    ``fixed`` pins axes to one alternative (e.g. to keep a test small).
    """
    fixed = dict(fixed or {})
    unknown = [a for a in fixed if a not in AXES]
    if unknown:
        raise ValueError(f"main_search: unknown axis {unknown[0]!r} (known: {', '.join(AXES)})")
    noisy_seeds, s42_seeds = SEEDS["quick" if quick else "full"]
    out.mkdir(parents=True, exist_ok=True)
    # A dot directory: mkdocs skips it, and .gitignore keeps it out of the repository.
    store = out / ".search" / ("quick.parquet" if quick else "episodes.parquet")
    store.parent.mkdir(parents=True, exist_ok=True)
    rebuild_if_corrupt(store)
    groups = [
        planner_group(
            fixed,
            noisy_seeds=noisy_seeds,
            store=store,
            executor=executor,
            workers=workers,
            budget=budget,
        ),
        section42_group(fixed, seeds=s42_seeds),
    ]
    summary = summarise(groups)
    cmd = "auvoa reproduce --search" + (" --quick" if quick else "")
    from studies.reproduce.rules import JSON_DIGITS, RULES_VERSION, rounded

    doc = rounded(
        {
            "format": "auvoa-reading-search/1",
            "command": cmd,
            "rules_version": RULES_VERSION,
            "float_digits": JSON_DIGITS,
            "fixed": fixed,
            **summary,
        }
    )
    write_text_atomic(out / "search.json", json.dumps(doc, indent=1, allow_nan=False) + "\n")
    write_text_atomic(out / "readings.md", readings_page(summary, cmd, (noisy_seeds, s42_seeds)))
    return doc

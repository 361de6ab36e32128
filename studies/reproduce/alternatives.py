"""The claims under every SCD-SAPF cost alternative, and their sensitivity to our choices.

``auvoa reproduce`` judges the paper's claims under the reading set's own ``scd_cost`` and,
beside it, under every other alternative of that axis (:data:`COST_ORDER`, the literal Eq. 20
first): the TAPF runs and the Section 4.2 cells do not depend on SCD-SAPF's cost and are
shared. Two choices that are ours, not the paper's, are then varied instead of fixed at one
point (:func:`sensitivity`):

* the toolkit cost's tuned weights across their flat optimum (heading :data:`HEADINGS`, with
  and without the approach term, :data:`APPROACHES`);
* the paper TAPF time behind scenario 3's derived AUV speed (Table 10 gives two TAPF times:
  k_rep = 1's, the primary's, and k_rep = 10's).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from studies.reproduce.claims import RUNS, Claim, all_claims
from studies.reproduce.readings import SCD_COSTS, ReadingSet, derived_speed, with_choices
from studies.reproduce.runs import Run, _run, collect_runs

#: The SCD-SAPF cost alternatives in the order the claims page states them.
COST_ORDER = ("literal", "eq20-hinge", "toolkit")
#: The toolkit cost's heading weights across the flat optimum of its tuning.
HEADINGS = (0.03, 0.1, 0.2, 0.35)
#: The approach term's weight: off, and the toolkit's 10.
APPROACHES = (0.0, 10.0)
#: Table 10's two TAPF times (s): the one the primary's scenario 3 speed uses, and the other.
S3_TIMES = {"k_rep = 1": 100.841, "k_rep = 10": 109.264}


def _metrics(runs: Mapping[str, Run]) -> dict[str, list[dict[str, Any]]]:
    return {k: r.metrics for k, r in runs.items()}


def runs_by_cost(
    reading: ReadingSet, runs: dict[str, Run], seeds: int
) -> dict[str, dict[str, Run]]:
    """``runs`` (under ``reading``) with SCD-SAPF rerun under each other cost alternative."""
    out = {}
    for alt in COST_ORDER:
        if alt == reading.scd_cost:
            out[alt] = runs
            continue
        other = with_choices(reading, {"scd_cost": alt}, reading.name)
        out[alt] = {**runs, **collect_runs(other, seeds=seeds, planners=("scd-sapf",))}
    return out


def claims_by_cost(by_cost: Mapping[str, Mapping[str, Run]], cells: Any) -> dict[str, list[Claim]]:
    return {alt: all_claims(_metrics(runs), cells) for alt, runs in by_cost.items()}


def _toolkit_cost(heading: float, approach: float) -> dict[str, Any]:
    from toolkit.cost import cost_preset

    cost = cost_preset(SCD_COSTS["toolkit"])
    w = cost.weights.model_copy(update={"heading": heading, "approach": approach})
    return cost.model_copy(update={"weights": w}).model_dump(mode="json")


def sensitivity(
    reading: ReadingSet,
    by_cost: Mapping[str, Mapping[str, Run]],
    by_cost_claims: Mapping[str, Sequence[Claim]],
    cells: Any,
    seeds: int,
) -> list[dict[str, Any]]:
    """Rows ``{variant, scd_cost, reproduced, counts, changed}``: the claims under each varied
    choice; ``changed`` lists the claims whose verdict differs from the alternative's own."""
    rows = []

    def row(variant: str, alt: str, claims: list[Claim], show: tuple[str, ...] = ()) -> None:
        base = {c.id: c.verdict for c in by_cost_claims[alt]}
        rows.append(
            {
                "variant": variant,
                "scd_cost": alt,
                "reproduced": sum(c.verdict == "reproduced" for c in claims),
                "changed": {
                    c.id: [base[c.id], c.verdict] for c in claims if c.verdict != base[c.id]
                },
                "reasons": {c.id: c.reason for c in claims if c.id in show},
            }
        )

    toolkit = by_cost["toolkit"]
    for a in APPROACHES:
        for h in HEADINGS:
            if (h, a) == (0.35, 10.0):
                row(
                    "heading 0.35, approach 10 (the toolkit default)",
                    "toolkit",
                    list(by_cost_claims["toolkit"]),
                )
                continue
            cost = _toolkit_cost(h, a)
            scd = {
                key: _run(
                    "SCD-SAPF",
                    sc,
                    "scd-sapf",
                    seeds=seeds if noisy else 1,
                    reading=reading,
                    cost=cost,
                )
                for key, (sc, planner, _, noisy) in RUNS.items()
                if planner == "scd-sapf"
            }
            row(
                f"heading {h:g}, approach {a:g}",
                "toolkit",
                all_claims(_metrics({**toolkit, **scd}), cells),
            )
    if reading.auv_speed == "derived":
        v = derived_speed("paper-s3", S3_TIMES["k_rep = 10"])
        extra = {"paper-s3": {"auv.cruise_speed": v, "auv.speed": v}}
        for alt in COST_ORDER:
            r = with_choices(reading, {"scd_cost": alt}, reading.name)
            s3 = collect_runs(r, seeds=seeds, scenarios=("paper-s3",), scenario_extra=extra)
            claims = all_claims(_metrics({**by_cost[alt], **s3}), cells)
            row(
                f"scenario 3 speed from TAPF k_rep = 10's 109.264 s ({v:.3f} m/s)",
                alt,
                claims,
                ("t10-scd-faster",),
            )
    return rows

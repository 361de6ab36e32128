"""Checks a study passes before any episode runs.

:func:`step_problem`: a simulation step too coarse for some variant's hull, found once per
distinct (scenario overrides, sim settings, reading) rather than as one failed task per
episode. ``auvoa compare`` and ``python -m studies.robustness`` both call it after checking
their output paths; each episode still makes the same check at its start
(:func:`toolkit.plant.step_error`), so a library caller is guarded too.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any


def step_problem(study: Any, *, label: Callable[[Any], str] | None = None) -> str | None:
    """Why some variant's step is too coarse for its hull, or None if every step is fine.

    Every scenario of ``study`` is checked under each distinct set of the variants' scenario
    overrides, sim settings and reading (the first seed's scenario: the step bound depends
    on the vehicle, the step and the sub-steps, not on the seed). The answer is one line
    naming the variant (``label(variant)``, default ``variant 'NAME'``), the scenario, the
    fields and the largest stable step.
    """
    from studies.spec import for_scenario
    from toolkit.plant import step_error
    from toolkit.simulation import SimConfig

    seen: set[str] = set()
    checked: dict[tuple[Any, ...], str | None] = {}
    seed = int(study.seeds[0]) if study.seeds else 0
    for v in study.variants:
        s = v.settings
        key = json.dumps([s.scenario_overrides, s.sim, s.reading], sort_keys=True, default=str)
        if key in seen:
            continue
        seen.add(key)
        substeps = SimConfig.model_validate(s.sim).substeps
        for name in study.scenarios:
            sc = for_scenario(s, name, seed).scenario
            k = (sc.vehicle, sc.auv.params, float(sc.dt), substeps)
            if k not in checked:
                checked[k] = step_error(sc.vehicle, sc.auv.params, sc.dt, substeps)
            if checked[k]:
                who = label(v) if label is not None else f"variant {v.name!r}"
                return f"{who}, scenario {name!r}: {checked[k]}"
    return None

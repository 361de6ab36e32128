"""A small tuning run: Optuna searches a planner's parameters on scenario-family encounters.

    python examples/tuning.py                      # VO, 6 trials on 4 family encounters
    python examples/tuning.py --trials 20 --storage vo-study.log

The same as ``auvoa tune`` with a config file (docs/tuning.md): a study of ``trials`` trials,
each running the planner with the trial's parameters on every encounter of the suite, scored
by the weighted objective (failures, time, yaw). Tune on families, never on the paper's
scenarios, and judge the result on encounters the study did not see.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from studies.tune.config import resolve_tune
from studies.tune.run import best_trial, run_tune

ENCOUNTERS = [
    "family:head-on/seed=0/index=0",
    "family:crossing-port/seed=0/index=0",
    "family:crossing-starboard/seed=0/index=0",
    "family:overtaking/seed=0/index=0",
]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=6)
    ap.add_argument("--storage", help="Optuna journal file (default: a temporary directory)")
    args = ap.parse_args(argv)

    with tempfile.TemporaryDirectory() as tmp:
        storage = args.storage or str(Path(tmp) / "study.log")
        cfg = resolve_tune(
            {
                "study": "example-vo",
                "planner": "vo",
                "objective": "weighted",
                "trials": args.trials,
                "seed": 0,
                "storage": storage,
                "suite": {"scenarios": ENCOUNTERS, "seeds": [0]},
                "weights": {"failure": 1.0, "time": 0.3, "yaw": 0.1},
                "space": [
                    {"name": "planner.horizon_s", "low": 2.0, "high": 20.0},
                    {"name": "planner.safety.margin", "low": 0.0, "high": 2.0},
                ],
            },
            source="examples/tuning.py",
        )
        result = run_tune(
            cfg, workers=1, resume=args.storage is not None and Path(storage).exists()
        )
        best = best_trial(result.study, cfg)
        print(f"{result.complete} trials; best value {best.value:.4f} (trial {best.number})")
        for k, v in sorted(best.params.items()):
            print(f"  {k} = {v:.4g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

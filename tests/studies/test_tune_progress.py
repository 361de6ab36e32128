"""``auvoa tune`` reports each finished trial with the best value so far (an Optuna callback)."""

from __future__ import annotations

import pickle
import re
import warnings
from pathlib import Path

import optuna
from optuna.trial import TrialState

from studies.tune.progress import TrialProgress

optuna.logging.set_verbosity(optuna.logging.WARNING)


def test_line_names_the_trial_its_value_and_the_best_so_far():
    study = optuna.create_study()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        study.set_metric_names(["weighted"])
    p = TrialProgress(target=4)
    lines = []
    for x in (3.0, 1.0, 2.0):
        t = study.ask()
        lines.append(p.line(study, study.tell(t, x)))
    assert lines[0] == "trial 0 COMPLETE  weighted 3   best 3 (trial 0)   1/4 complete"
    assert lines[1] == "trial 1 COMPLETE  weighted 1   best 1 (trial 1)   2/4 complete"
    assert lines[2] == "trial 2 COMPLETE  weighted 2   best 1 (trial 1)   3/4 complete"
    t = study.ask()
    t.set_user_attr("failed_reason", "ValueError: bad point")
    frozen = study.tell(t, state=TrialState.FAIL)
    line = TrialProgress(target=4, worker=1).line(study, frozen)
    assert line == (
        "trial 3 FAIL (ValueError: bad point)   best 1 (trial 1)   3/4 complete   [worker 1]"
    )
    assert pickle.loads(pickle.dumps(p)) == p  # goes to spawned worker processes


def test_multi_objective_reports_the_pareto_front():
    study = optuna.create_study(directions=["minimize", "minimize"])
    for a, b in ((1.0, 2.0), (2.0, 1.0), (3.0, 3.0)):
        frozen = study.tell(study.ask(), [a, b])
    line = TrialProgress(target=3).line(study, frozen)
    assert line.endswith("Pareto front 2 trial(s)   3/3 complete")
    assert "value 0 3, value 1 3" in line


def test_tune_prints_a_line_per_trial(tmp_path: Path, capsys):
    from studies.cli import main

    argv = ["tune", "--planner", "tapf", "--suite", "smoke", "--trials", "2"]
    argv += ["--storage", str(tmp_path / "t.log"), "--study", "p"]
    assert main(argv) == 0
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2
    for k, line in enumerate(err):
        assert re.fullmatch(
            rf"trial {k} COMPLETE  weighted \S+   best \S+ \(trial \d\)   {k + 1}/2 complete", line
        ), line
    assert main([*argv[:-2], "--study", "q", "--quiet"]) == 0
    assert capsys.readouterr().err == ""

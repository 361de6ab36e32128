"""The tuning journal fsyncs the records that end a trial or change the study, not every one."""

from __future__ import annotations

# Optuna keeps the codes private; importing them catches a renumbering.
from optuna.storages.journal._storage import JournalOperation as Op

from studies.tune.journal import needs_fsync


def _log(op: Op, **kw: object) -> dict[str, object]:
    return {"op_code": int(op), "worker_id": "w", **kw}


def test_a_running_trials_records_are_not_fsynced_one_by_one():
    for op in (Op.SET_TRIAL_PARAM, Op.SET_TRIAL_USER_ATTR, Op.SET_TRIAL_SYSTEM_ATTR):
        assert not needs_fsync([_log(op, trial_id=0)])
    assert not needs_fsync([_log(Op.SET_TRIAL_INTERMEDIATE_VALUE, trial_id=0)])
    assert not needs_fsync([_log(Op.CREATE_TRIAL, study_id=0)])  # created RUNNING by ask()


def test_ending_a_trial_enqueueing_one_and_study_changes_are_fsynced():
    assert needs_fsync([_log(Op.SET_TRIAL_STATE_VALUES, trial_id=0, state=1, values=[0.5])])
    assert needs_fsync([_log(Op.CREATE_TRIAL, study_id=0, state=3)])  # enqueued (WAITING)
    for op in (Op.CREATE_STUDY, Op.DELETE_STUDY, Op.SET_STUDY_USER_ATTR):
        assert needs_fsync([_log(op, study_id=0)])
    # A batch is durable if any of its records must be.
    assert needs_fsync([_log(Op.SET_TRIAL_PARAM), _log(Op.SET_TRIAL_STATE_VALUES, state=1)])

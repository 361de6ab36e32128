"""What a tuning trial writes to its journal: the result as one record, no start heartbeat; and
the readers that take studies written either way (issue 28: per-trial storage overhead)."""

from __future__ import annotations

import json
import socket
import time
from collections import Counter
from pathlib import Path

import optuna
from optuna.trial import TrialState

from studies.tune import run_tune
from studies.tune.objective import RESULT_ATTR, RESULT_KEYS, trial_result
from studies.tune.run import ORPHAN_AFTER_S, _worker_alive, default_vs_best
from tests.studies.test_tune import _cfg  # the smoke-suite TAPF study of the tune tests

optuna.logging.set_verbosity(optuna.logging.WARNING)

# optuna.storages.journal.JournalOperation codes
_CREATE_TRIAL, _SET_PARAM, _SET_STATE, _SET_USER_ATTR = 4, 5, 6, 8


def _records_by_trial(path: Path) -> dict[int, list[dict]]:
    """Journal records of each trial (by trial id: trials are created in id order)."""
    out: dict[int, list[dict]] = {}
    created = 0
    for line in path.read_text().splitlines():
        log = json.loads(line)
        op = log["op_code"]
        if op == _CREATE_TRIAL:
            out[created] = [log]
            created += 1
        elif "trial_id" in log:
            out[int(log["trial_id"])].append(log)
    return out


def test_a_trial_writes_its_parameters_worker_result_and_state_and_nothing_else(tmp_path):
    cfg = _cfg(tmp_path)
    res = run_tune(cfg)
    n_params = len(cfg.space)
    records = _records_by_trial(tmp_path / "t.log")
    assert len(records) == 3
    for tid, logs in records.items():
        ops = Counter(log["op_code"] for log in logs)
        attrs = [k for log in logs if log["op_code"] == _SET_USER_ATTR for k in log["user_attr"]]
        # Trial 0 is the enqueued default: created WAITING (its attributes in the creation
        # record), then taken (RUNNING), then finished.
        assert ops[_SET_STATE] == (2 if tid == 0 else 1), ops
        assert ops[_SET_PARAM] == n_params
        assert sorted(attrs) == ["result", "worker"], attrs
        assert len(logs) == 1 + n_params + 2 + ops[_SET_STATE]  # create, params, attrs, states
    for t in res.study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        r = trial_result(t)
        assert r is not None and set(r) == set(RESULT_KEYS)
        assert r["episodes"] == len(cfg.episodes) and r["eval_s"] > 0
        assert t.values[0] == r["weighted"]


def _frozen(attrs: dict, value: float = 0.5):
    return optuna.trial.create_trial(
        state=TrialState.COMPLETE,
        value=value,
        params={"x": 1.0},
        distributions={"x": optuna.distributions.FloatDistribution(0.0, 2.0)},
        user_attrs=attrs,
    )


def test_trial_result_reads_the_one_record_and_the_attributes_of_older_studies():
    new = {"failure": 0.0, "time": 0.4, "yaw": 0.2, "weighted": 0.14, "episodes": 2, "eval_s": 1.5}
    assert trial_result(_frozen({RESULT_ATTR: new})) == new
    assert trial_result(_frozen(dict(new))) == new  # written before the one record
    old = {"failure": 1.0, "time": 1.0, "yaw": 0.5}  # no weighted/episodes/eval_s yet
    assert trial_result(_frozen(old)) == {**old, "weighted": None, "episodes": None, "eval_s": None}
    assert trial_result(_frozen({"worker": {"pid": 1}})) is None


def test_default_vs_best_reads_an_older_study(tmp_path):
    """A study whose trials kept the result as separate attributes still reports."""
    cfg = _cfg(tmp_path, trials=2)
    study = optuna.create_study(storage=f"sqlite:///{tmp_path / 'old.db'}", study_name="t")
    for i, w in enumerate((0.8, 0.3)):
        terms = {"failure": w, "time": 0.5, "yaw": 0.25, "weighted": w, "episodes": 1}
        study.add_trial(
            _frozen({**terms, "eval_s": 1.0, **({"default": True} if i == 0 else {})}, w)
        )
    out = default_vs_best(study, cfg)
    assert out["default"]["failure"] == 0.8 and out["best"]["failure"] == 0.3
    assert out["improvement"] > 0


def test_a_trial_of_another_host_counts_from_its_start_until_its_first_beat():
    other = {"host": socket.gethostname() + "-elsewhere", "pid": 1, "start": None}
    now = time.time()
    assert _worker_alive(other, None, now - 5.0, stale_after=120.0)  # started 5 s ago
    assert _worker_alive(other, None, now - 100.0, stale_after=120.0)  # > ORPHAN_AFTER_S
    assert not _worker_alive(other, None, now - 130.0, stale_after=120.0)
    assert _worker_alive(other, now - 1.0, now - 500.0, stale_after=120.0)  # beat 1 s ago
    assert not _worker_alive(other, now - 121.0, now - 500.0, stale_after=120.0)
    # Killed between ask and recording its worker: orphaned after ORPHAN_AFTER_S.
    assert _worker_alive(None, None, now - ORPHAN_AFTER_S / 2, stale_after=120.0)
    assert not _worker_alive(None, None, now - ORPHAN_AFTER_S - 1.0, stale_after=120.0)
    assert not _worker_alive({}, None, now - 60.0, stale_after=120.0)  # an empty record too

"""Distributed tuning (issue 27): processes sharing a study with the same ``--seed`` draw
distinct points, reproducibly; the journal backend holds a dead worker's slot between its
FAIL and the enqueue of its retry (the RDB slot rule)."""

from __future__ import annotations

import time

import optuna
from optuna.trial import TrialState

from studies.tune.config import load_tune
from studies.tune.run import _counts, _distributions, _sampler, open_storage

optuna.logging.set_verbosity(optuna.logging.WARNING)


def _cfg(tmp_path, **kw):
    return load_tune(
        None,
        overrides={"planner": "tapf", "storage": str(tmp_path / "t.log"), "trials": 4, **kw},
    )


def _process_view(cfg):
    """What one ``auvoa tune`` process opens: its own storage and sampler, built alike."""
    storage = open_storage(cfg.storage)
    return optuna.load_study(study_name=cfg.study, storage=storage, sampler=_sampler(cfg, 0, 0))


def test_three_processes_with_the_same_seed_draw_distinct_points(tmp_path):
    cfg = _cfg(tmp_path)
    optuna.create_study(study_name=cfg.study, storage=open_storage(cfg.storage))
    dists = _distributions(cfg)
    views = [_process_view(cfg) for _ in range(3)]  # same --seed, worker 0, no trials yet
    params = []
    for v in views:
        t = v.ask(fixed_distributions=dists)
        params.append(tuple(sorted(t.params.items())))
    assert len(set(params)) == 3, params


def test_the_per_trial_seed_is_reproducible(tmp_path):
    cfg_a, cfg_b = _cfg(tmp_path / "a"), _cfg(tmp_path / "b")
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    draws = []
    for cfg in (cfg_a, cfg_b):
        study = optuna.create_study(
            study_name=cfg.study, storage=open_storage(cfg.storage), sampler=_sampler(cfg)
        )
        dists = _distributions(cfg)
        draws.append([study.ask(fixed_distributions=dists).params for _ in range(3)])
    assert draws[0] == draws[1]
    assert draws[0][0] != draws[0][1]
    other = _cfg(tmp_path / "c", seed=cfg_a.seed + 1)
    (tmp_path / "c").mkdir()
    study = optuna.create_study(
        study_name=other.study, storage=open_storage(other.storage), sampler=_sampler(other)
    )
    assert study.ask(fixed_distributions=_distributions(other)).params != draws[0][0]


def test_a_dead_workers_trial_holds_its_slot_until_its_retry_is_enqueued(tmp_path):
    cfg = _cfg(tmp_path)
    storage = open_storage(cfg.storage)
    study = optuna.create_study(study_name=cfg.study, storage=storage)
    dists = _distributions(cfg)
    t = study.ask(fixed_distributions=dists)
    # The recoverer's first step (studies.tune.run.recover_stale), then it dies.
    t.set_user_attr("failed_reason", "worker died")
    study.tell(t, state=TrialState.FAIL)
    complete, held = _counts(study)
    assert complete == 0 and [tr.number for _, tr in held] == [t.number]
    # Its retry enqueued: the WAITING copy holds the slot, keyed by the original trial.
    study.enqueue_trial(dict(t.params), user_attrs={"retry_of": t.number})
    complete, held = _counts(study)
    assert [(k, tr.state) for k, tr in held] == [(t.number, TrialState.WAITING)]
    # A recoverer that died for good: the slot is given up after PENDING_RETRY_S.
    u = study.ask(fixed_distributions=dists)  # takes the WAITING retry
    v = study.ask(fixed_distributions=dists)
    v.set_user_attr("failed_reason", "worker died")
    study.tell(v, state=TrialState.FAIL)
    from studies.tune.run import PENDING_RETRY_S

    _, held = _counts(study)
    assert {tr.number for _, tr in held} == {u.number, v.number}
    _, held = _counts(study, now=time.time() + PENDING_RETRY_S + 1)
    assert {tr.number for _, tr in held} == {u.number}

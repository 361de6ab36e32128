"""Tuning on a real PostgreSQL server: three ``auvoa tune`` processes (three machines) on one
study, and one of them killed with -9 mid-trial (Optuna's heartbeat fails and retries it)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import optuna
import pytest
from optuna.storages import RetryHeartbeatStaleTrialCallback
from optuna.trial import TrialState

ROOT = Path(__file__).resolve().parents[2]
optuna.logging.set_verbosity(optuna.logging.WARNING)


def _tune(
    url: str, study: str, seed: int | None, trials: int, *extra: str, join: bool = True
) -> subprocess.Popen:
    """``auvoa tune`` on one machine: the first creates the study, the others join it
    (``--resume``)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "studies.cli",
            "tune",
            "--planner",
            "tapf",
            "--storage",
            url,
            "--study",
            study,
            "--trials",
            str(trials),
            *(["--resume"] if join else []),
            *(["--seed", str(seed)] if seed is not None else []),
            "--heartbeat",
            "1",
            "--grace",
            "5",  # well above the heartbeat: a loaded machine delays beats
            "--json",
            *extra,
        ],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _finish(proc: subprocess.Popen, timeout: float = 240) -> dict:
    out, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, err
    return json.loads(out)


def _load(url: str, study: str):
    return optuna.load_study(study_name=study, storage=url)


def _machines(
    url: str, study: str, trials: int, *extra: str, seeds: tuple = (1, 2, 3)
) -> list[subprocess.Popen]:
    """Three machines: the first creates the study, the two others join once it exists.
    ``seeds``: each machine's ``--seed`` (None: the default seed)."""
    first = _tune(url, study, seeds[0], trials, *extra, join=False)
    deadline = time.monotonic() + 120
    while study not in {s.study_name for s in optuna.get_all_study_summaries(url)}:
        assert first.poll() is None, first.communicate()
        assert time.monotonic() < deadline, "the first machine never created the study"
        time.sleep(0.1)
    return [first, *(_tune(url, study, seed, trials, *extra) for seed in seeds[1:])]


def _kill_mid_trial(url: str, study: str, victim: subprocess.Popen):
    """``kill -9`` the victim while it runs a trial whose parameters are stored; the trial.

    A candidate trial is looked for without disturbing the victim; once one is seen, the
    victim is stopped (SIGSTOP) and the trial read again: still RUNNING, the victim is killed
    while stopped, so the trial cannot finish between the read and the kill (the race that
    made this test fail under load); else it is continued and looked at again."""
    storage = optuna.storages.RDBStorage(url)
    deadline = time.monotonic() + 180

    def candidate():
        try:
            sid = storage.get_study_id_from_name(study)
        except KeyError:
            return None  # not created yet
        for t in storage.get_all_trials(sid, deepcopy=False, states=(TrialState.RUNNING,)):
            w = t.user_attrs.get("worker") or {}
            if w.get("pid") == victim.pid and w.get("trial") == t.number and t.params:
                return t
        return None

    while True:
        if victim.poll() is not None:
            raise AssertionError(
                f"the victim ended before it could be killed: {victim.communicate()}"
            )
        assert time.monotonic() < deadline, "the victim never ran a trial"
        if candidate() is None:
            time.sleep(0.05)
            continue
        os.kill(victim.pid, signal.SIGSTOP)
        try:
            t = candidate()  # read again, the victim stopped
            if t is not None:
                os.kill(victim.pid, signal.SIGKILL)  # mid-trial: its episodes are running
                return t
        finally:
            if victim.poll() is None:
                os.kill(victim.pid, signal.SIGCONT)


def _complete(study) -> list:
    return study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))


def _distinct_params(trials: list) -> bool:
    keys = [tuple(sorted(t.params.items())) for t in trials]
    return len(set(keys)) == len(keys)


SLOW_SUITE = """
planner = "tapf"
suite = { scenarios = ["paper-s4", "paper-s5"], seeds = [0, 1, 2, 3, 4, 5] }
"""


def test_three_processes_share_one_postgresql_study(postgres, tmp_path):
    url = postgres.new_database("three")
    # Trials of twelve paper-s4/s5 episodes, twelve of them: long enough that the two machines
    # joining once the study exists (after their own start-up) find work left; with shorter
    # trials the first machine sometimes finished them all before the others had imported
    # (seen with four-episode trials on a loaded machine, and trials got cheaper since).
    cfg = tmp_path / "tune.toml"
    cfg.write_text(SLOW_SUITE)
    procs = _machines(url, "s", 12, "--config", str(cfg))
    docs = [_finish(p) for p in procs]
    assert all(d["complete"] == 12 for d in docs)
    study = _load(url, "s")
    done = _complete(study)
    assert len(done) == 12
    assert _distinct_params(done)
    assert not study.get_trials(deepcopy=False, states=(TrialState.RUNNING, TrialState.WAITING))
    # They shared the work (each trial records the worker that ran it).
    assert len({t.user_attrs["worker"]["pid"] for t in done}) >= 2


def test_kill_9_of_one_process_is_failed_by_optunas_heartbeat_and_retried(postgres, tmp_path):
    url = postgres.new_database("kill")
    cfg = tmp_path / "tune.toml"
    cfg.write_text(SLOW_SUITE)
    trials = 6
    procs = _machines(url, "k", trials, "--config", str(cfg))
    # The victim is the machine that created the study: it starts running trials at once. A
    # joining machine could find every trial taken before it started (it then ends normally,
    # which made this test flaky under load).
    victim = procs[0]
    try:
        killed = _kill_mid_trial(url, "k", victim)
        victim.wait(timeout=30)
        docs = [_finish(p) for p in procs if p is not victim]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    assert victim.returncode == -signal.SIGKILL
    assert all(d["complete"] == trials for d in docs)
    study = _load(url, "k")
    by_number = {t.number: t for t in study.get_trials(deepcopy=False)}
    assert by_number[killed.number].state == TrialState.FAIL
    done = _complete(study)
    assert len(done) == trials
    assert _distinct_params(done)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        retries = [
            t
            for t in study.get_trials(deepcopy=False)
            if RetryHeartbeatStaleTrialCallback.retried_trial_number(t) == killed.number
        ]
    assert len(retries) == 1
    assert retries[0].state == TrialState.COMPLETE
    # The retry carries what the killed trial had sampled (the kill can land while the sampler
    # is still drawing the trial's parameters: the retry then samples the rest itself).
    failed = by_number[killed.number]
    assert failed.params and failed.params.items() <= retries[0].params.items()
    assert retries[0].user_attrs["worker"]["pid"] != victim.pid


@pytest.mark.slow
def test_three_processes_with_the_same_seed_and_a_kill_9_run_each_point_once(postgres, tmp_path):
    """Issue 27: three machines with the default ``--seed``, one killed with -9 mid-trial:
    exactly the asked COMPLETE count and no parameter set twice."""
    url = postgres.new_database("same")
    cfg = tmp_path / "tune.toml"
    cfg.write_text(SLOW_SUITE)
    trials = 8
    procs = _machines(url, "d", trials, "--config", str(cfg), seeds=(None, None, None))
    victim = procs[0]
    try:
        killed = _kill_mid_trial(url, "d", victim)
        victim.wait(timeout=30)
        docs = [_finish(p, timeout=600) for p in procs if p is not victim]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    assert victim.returncode == -signal.SIGKILL
    assert all(d["complete"] == trials for d in docs)
    study = _load(url, "d")
    done = _complete(study)
    assert len(done) == trials
    assert _distinct_params(done)
    # Only the killed trial's point was drawn twice (its retry); every fresh draw differs.
    fresh = [
        t
        for t in study.get_trials(deepcopy=False)
        if t.params and not t.user_attrs.get("surplus") and t.number != killed.number
    ]
    assert _distinct_params(fresh)
    assert not study.get_trials(deepcopy=False, states=(TrialState.RUNNING, TrialState.WAITING))


@pytest.mark.parametrize("flag", ["--heartbeat", "--grace"])
def test_liveness_flags_must_be_positive(flag):
    proc = subprocess.run(
        [sys.executable, "-m", "studies.cli", "tune", flag, "0"],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert flag in proc.stderr


# The two pieces of the RDB path that are ours (Optuna has no API for them), on SQLite.
def _sqlite_study(tmp_path: Path, name: str):
    from studies.tune.rdb import rdb_storage

    storage = rdb_storage(f"sqlite:///{tmp_path / 'o.db'}", heartbeat_s=1, grace_s=1)
    return optuna.create_study(storage=storage, study_name=name)


def test_a_trial_killed_before_its_first_heartbeat_is_failed_after_the_grace(tmp_path: Path):
    from studies.tune.rdb import fail_orphans

    study = _sqlite_study(tmp_path, "orphan")
    orphan = study.ask()  # its worker died at once: no heartbeat, no worker record
    live = study.ask()
    live.set_user_attr("worker", {"pid": os.getpid(), "trial": live.number})
    assert fail_orphans(study, 600.0) == 0  # younger than the grace period
    time.sleep(0.6)
    assert fail_orphans(study, 0.5) == 1
    states = {t.number: t.state for t in study.get_trials(deepcopy=False)}
    assert states == {orphan.number: TrialState.FAIL, live.number: TrialState.RUNNING}


def test_a_surplus_retry_is_given_back_with_its_history(tmp_path: Path):
    from studies.tune.rdb import _give_back

    study = _sqlite_study(tmp_path, "surplus")
    dead = study.ask()
    x = dead.suggest_float("x", 0.0, 1.0)
    study.tell(dead, state=TrialState.FAIL)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        RetryHeartbeatStaleTrialCallback()(study, study.get_trials()[dead.number])
        retry = study.ask()  # takes the WAITING copy
        assert (
            RetryHeartbeatStaleTrialCallback.retried_trial_number(study.get_trials()[retry.number])
            == dead.number
        )
        _give_back(study, retry.number)  # it was asked beyond the count
        study.tell(retry, state=TrialState.PRUNED)
        again = study.ask()
        assert again.suggest_float("x", 0.0, 1.0) == x
        assert (
            RetryHeartbeatStaleTrialCallback.retried_trial_number(study.get_trials()[again.number])
            == dead.number
        )


def test_a_stale_failed_trial_holds_its_slot_until_its_retry_is_added(tmp_path: Path):
    """Optuna fails a stale trial and adds its retry in two steps; in between, the trial still
    holds its slot, or a worker counting then starts a fresh trial in its place and the study
    reaches its count with the retry left WAITING (seen once in CI)."""
    from studies.tune.rdb import PENDING_RETRY_S, slots

    study = _sqlite_study(tmp_path, "pending")
    done = study.ask()
    done.suggest_float("x", 0.0, 1.0)
    study.tell(done, 0.5)
    dead = study.ask()
    dead.set_user_attr("counted", dead.number)  # it passed the count check, then died
    dead.suggest_float("x", 0.0, 1.0)
    uncounted = study.ask()  # died before the count check: holds nothing once failed
    bad = study.ask()  # its objective raised: not retried, holds nothing
    bad.set_user_attr("counted", bad.number)
    bad.set_user_attr("failed_reason", "ValueError: no")
    for t in (dead, uncounted, bad):
        study.tell(t, state=TrialState.FAIL)  # what fail_stale_trials does first
    complete, held = slots(study)
    assert complete == 1 and [t.number for t in held] == [dead.number]
    later = time.time() + PENDING_RETRY_S + 1  # the failing worker died before the callback
    assert slots(study, now=later) == (1, [])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        RetryHeartbeatStaleTrialCallback()(study, study.get_trials()[dead.number])
    complete, held = slots(study)
    assert [(t.state, t.params) for t in held] == [(TrialState.WAITING, dead.params)]

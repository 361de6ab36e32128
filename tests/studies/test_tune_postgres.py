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


def _tune(url: str, study: str, seed: int, trials: int, *extra: str) -> subprocess.Popen:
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
            "--resume",  # every machine runs the same command; the first one creates the study
            "--seed",
            str(seed),
            "--heartbeat",
            "1",
            "--grace",
            "3",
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


def _complete(study) -> list:
    return study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))


def _distinct_params(trials: list) -> bool:
    keys = [tuple(sorted(t.params.items())) for t in trials]
    return len(set(keys)) == len(keys)


def test_three_processes_share_one_postgresql_study(postgres):
    url = postgres.new_database("three")
    procs = [_tune(url, "s", seed, 8, "--suite", "smoke") for seed in (1, 2, 3)]
    docs = [_finish(p) for p in procs]
    assert all(d["complete"] == 8 for d in docs)
    study = _load(url, "s")
    done = _complete(study)
    assert len(done) == 8
    assert _distinct_params(done)
    assert not study.get_trials(deepcopy=False, states=(TrialState.RUNNING, TrialState.WAITING))
    # They shared the work (each trial records the worker that ran it).
    assert len({t.user_attrs["worker"]["pid"] for t in done}) >= 2


SLOW_SUITE = """
planner = "tapf"
suite = { scenarios = ["paper-s4"], seeds = [0, 1, 2, 3] }
"""


def test_kill_9_of_one_process_is_failed_by_optunas_heartbeat_and_retried(postgres, tmp_path):
    url = postgres.new_database("kill")
    cfg = tmp_path / "tune.toml"
    cfg.write_text(SLOW_SUITE)
    trials = 6
    procs = [_tune(url, "k", seed, trials, "--config", str(cfg)) for seed in (1, 2, 3)]
    victim = procs[0]
    killed = None
    try:
        deadline = time.monotonic() + 120
        while killed is None:
            assert victim.poll() is None, "the victim ended before it could be killed"
            assert time.monotonic() < deadline, "the victim never ran a trial"
            time.sleep(0.1)
            try:
                study = _load(url, "k")
            except KeyError:
                continue  # not created yet
            for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
                w = t.user_attrs.get("worker") or {}
                if w.get("pid") == victim.pid and w.get("trial") == t.number and t.params:
                    os.kill(victim.pid, signal.SIGKILL)  # mid-trial: its episodes are running
                    killed = t
                    break
        victim.wait(timeout=30)
        docs = [_finish(p) for p in procs[1:]]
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
    assert retries[0].params == killed.params
    assert retries[0].user_attrs["worker"]["pid"] != victim.pid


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

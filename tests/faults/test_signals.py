"""kill -9 and Ctrl-C at random points of ``compare`` and ``tune``.

``kill -9`` of the parent: no worker survives it by more than 10 s. Ctrl-C (SIGINT to the
whole process group, as a terminal sends it): exit status 130, one line on stderr, no worker
left, and a rerun finishes the work with nothing lost or duplicated. The random points come
from a seeded generator, so a failure can be replayed.
"""

from __future__ import annotations

import os
import re
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from ._cli import run, session_members, spawn

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses /proc")

COMPARE = (
    "compare",
    "--planners",
    "tapf",
    "--scenarios",
    "paper-s4,paper-s2",
    "--seeds",
    "100",  # 200 TAPF episodes (~5 s): still running when a Ctrl-C comes 2 s after the workers
    "--executor",
    "process",
    "--workers",
    "2",
    "--out",
    "r.parquet",
    "--quiet",
)
TUNE_CONFIG = """
study = "sig"
planner = "tapf"
trials = 12
storage = "t.log"
suite = { scenarios = ["paper-s4", "paper-s2"], seeds = [0, 1] }
"""


def _wait_for_workers(proc, n: int, timeout: float = 120.0) -> list[int]:
    """Wait until ``proc``'s session has ``n`` processes besides ``proc`` itself."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        others = [p for p in session_members(proc.pid) if p != proc.pid]
        if len(others) >= n:
            return others
        time.sleep(0.1)
    raise AssertionError(f"fewer than {n} workers after {timeout} s")


def _none_left(sid: int, within: float = 10.0) -> list[int]:
    deadline = time.monotonic() + within
    while (left := session_members(sid)) and time.monotonic() < deadline:
        time.sleep(0.2)
    return left


def _tune_dir(tmp_path: Path) -> Path:
    (tmp_path / "tune.toml").write_text(TUNE_CONFIG)
    return tmp_path


def _start(kind: str, tmp_path: Path):
    if kind == "compare":
        return spawn(COMPARE, tmp_path), 2  # two pool workers (and the forkserver)
    return spawn(("tune", "--config", "tune.toml", "--workers", "2"), _tune_dir(tmp_path)), 2


@pytest.mark.parametrize("kind", ["compare", "tune"])
def test_kill_9_of_the_parent_leaves_no_worker(tmp_path: Path, kind: str):
    proc, n = _start(kind, tmp_path)
    try:
        _wait_for_workers(proc, n)
        time.sleep(float(np.random.default_rng(9).uniform(0.0, 1.0)))
        proc.kill()  # SIGKILL of the parent alone
        proc.wait(timeout=30)
        left = _none_left(proc.pid)
        assert not left, f"processes of the killed run still alive after 10 s: {left}"
    finally:
        for pid in session_members(proc.pid):
            os.kill(pid, signal.SIGKILL)
        proc.communicate()


def _interrupt(kind: str, tmp_path: Path, delay: float) -> tuple[int, str]:
    proc, n = _start(kind, tmp_path)
    try:
        _wait_for_workers(proc, n)
        time.sleep(delay)
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
        _, err = proc.communicate(timeout=60)
        assert not _none_left(proc.pid), "workers left after Ctrl-C"
        return proc.returncode, err
    finally:
        for pid in session_members(proc.pid):
            os.kill(pid, signal.SIGKILL)


def _check_interrupted(rc: int, err: str, *, strict: bool = False) -> None:
    """``strict``: the signal came early enough that the run must have been interrupted (a
    run that finishes anyway has ignored the signal: an inherited SIG_IGN, issue 29)."""
    lines = [line for line in err.splitlines() if line.strip()]
    if rc == 0 and not strict:  # the run finished before the signal: nothing to say
        return
    assert rc == 130, (rc, err)
    # One line for the interrupt, after the run's own progress lines (a tune's line per
    # finished trial) and nothing else: no traceback, no worker's message.
    assert lines[-1:] == ["auvoa: interrupted"], err
    assert all(re.match(r"trial \d+ [A-Z]+\b", line) for line in lines[:-1]), err


def _check_compare_resumes(tmp_path: Path) -> None:
    r = run(COMPARE, tmp_path)
    assert r.rc == 0, r.err
    keys = pq.read_table(tmp_path / "r.parquet").column("task_key").to_pylist()
    assert len(keys) == 200 == len(set(keys))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.parquet"]


def _check_tune_resumes(tmp_path: Path) -> None:
    import optuna
    from optuna.trial import TrialState

    from studies.tune.run import open_storage

    r = run(("tune", "--config", "tune.toml", "--workers", "2", "--resume", "--json"), tmp_path)
    assert r.rc == 0, r.err
    study = optuna.load_study(study_name="sig", storage=open_storage(str(tmp_path / "t.log")))
    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    assert len(complete) == 12


def test_ctrl_c_of_compare_is_one_line_and_loses_nothing(tmp_path: Path):
    delay = float(np.random.default_rng(1).uniform(0.0, 2.0))
    _check_interrupted(*_interrupt("compare", tmp_path, delay), strict=True)
    _check_compare_resumes(tmp_path)


def test_ctrl_c_of_tune_is_one_line_and_loses_nothing(tmp_path: Path):
    delay = float(np.random.default_rng(2).uniform(0.0, 2.0))
    _check_interrupted(*_interrupt("tune", tmp_path, delay), strict=True)
    _check_tune_resumes(tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["compare", "tune"])
@pytest.mark.parametrize("point", range(4))
def test_ctrl_c_and_kill_9_at_random_points(tmp_path: Path, kind: str, point: int):
    rng = np.random.default_rng([13, point])
    if rng.random() < 0.5:
        _check_interrupted(*_interrupt(kind, tmp_path, float(rng.uniform(0.0, 6.0))))
    else:
        proc, n = _start(kind, tmp_path)
        _wait_for_workers(proc, n)
        time.sleep(float(rng.uniform(0.0, 6.0)))
        proc.kill()
        proc.wait(timeout=30)
        assert not _none_left(proc.pid)
        proc.communicate()
    (_check_compare_resumes if kind == "compare" else _check_tune_resumes)(tmp_path)


def test_an_interrupt_inside_exec_code_still_exits_130(tmp_path: Path):
    # CPython marks the interpreter as killed by SIGINT when a KeyboardInterrupt escapes code
    # run by exec() of a string, even if the program catches it afterwards; run with -m (as
    # `python -m studies.cli`), the process then ends by SIGINT (-2), not with the status it
    # exits with. scipy's first import runs such code, so auvoa imports it up front with
    # Ctrl-C held back (studies.lifeline.preload_scipy, the same sigint_deferred as here).
    import subprocess

    from ._cli import default_sigint, env

    (tmp_path / "exec_probe.py").write_text(
        "import os, signal, sys\n"
        "from studies.lifeline import sigint_deferred\n"
        "def interrupted_exec():\n"
        "    exec('import os, signal\\nos.kill(os.getpid(), signal.SIGINT)\\n'\n"
        "         'for _ in range(10**6): pass')\n"
        "try:\n"
        "    if sys.argv[1] == 'deferred':\n"
        "        with sigint_deferred():\n"
        "            interrupted_exec()\n"
        "    else:\n"
        "        interrupted_exec()\n"
        "except KeyboardInterrupt:\n"
        "    sys.exit(130)\n"
    )
    rcs = {
        how: subprocess.run(
            [sys.executable, "-m", "exec_probe", how],
            env=env(),
            cwd=tmp_path,
            check=False,
            preexec_fn=default_sigint,
        ).returncode
        for how in ("deferred", "plain")
    }
    assert rcs["deferred"] == 130, rcs
    if rcs["plain"] == 130:  # a CPython without the quirk: the guard is then not needed
        pytest.skip(f"this interpreter exits {rcs['plain']} after a caught interrupt in exec()")
    assert rcs["plain"] == -signal.SIGINT, rcs


def test_children_get_the_default_sigint_even_when_pytest_ignores_it(tmp_path: Path):
    # pytest started in the background by a shell (or under some nohup) inherits an ignored
    # SIGINT, and so would every child: the Ctrl-C tests would then pass without testing
    # anything (a run that ignores the signal finishes with status 0).
    import subprocess

    from ._cli import default_sigint, env

    probe = "import signal; print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)"
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        out = subprocess.run(
            [sys.executable, "-c", probe],
            env=env(),
            cwd=tmp_path,
            capture_output=True,
            text=True,
            check=True,
            preexec_fn=default_sigint,
        ).stdout
    finally:
        signal.signal(signal.SIGINT, old)
    assert out.strip() == "True"


@pytest.mark.parametrize("entry", ["auvoa", "module"])
def test_a_ctrl_c_in_the_teardown_after_the_work_is_silent(tmp_path: Path, entry: str):
    """A Ctrl-C after the work is done and said, while the interpreter tears down (exit
    handlers, modules), neither prints a traceback nor kills the program by SIGINT: the run's
    status stands. The SIGINT is sent by an exit handler, inside that window."""
    import subprocess

    from ._cli import default_sigint, env

    run_it = (
        "sys.argv = ['auvoa', 'scenarios']\nfrom studies.cli import script\nraise SystemExit(script())"
        if entry == "auvoa"
        else "from studies.entry import module_main\n"
        "raise SystemExit(module_main('probe', lambda argv: 0))"
    )
    code = (
        "import atexit, os, signal, sys\n"
        "atexit.register(lambda: os.kill(os.getpid(), signal.SIGINT))\n" + run_it
    )
    r = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env=env(),
        capture_output=True,
        text=True,
        timeout=120,
        preexec_fn=default_sigint,
    )
    assert r.returncode == 0, (r.returncode, r.stderr)
    assert r.stderr == "", r.stderr

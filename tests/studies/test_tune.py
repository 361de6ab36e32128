"""Tuning: storage URLs, config errors, exact COMPLETE counts, kill -9 and resume, export."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import optuna
import pytest
from optuna.trial import TrialState

import solvers as _solvers
from studies.factory import planner_names as _planner_names
from studies.spec import resolve
from studies.sweep.config import resolve_study
from studies.tune import (
    best_trial,
    export_best,
    load_tune,
    open_study,
    parse_storage,
    plot_study,
    run_tune,
)
from studies.tune.objective import episode_terms
from studies.tune.run import worker_identity
from toolkit.errors import ConfigError

optuna.logging.set_verbosity(optuna.logging.WARNING)


def _cfg(tmp_path: Path, **kw):
    over = {
        "planner": "tapf",
        "suite": "smoke",
        "trials": 3,
        "storage": str(tmp_path / "t.log"),
        "study": "t",
    }
    over.update(kw)
    return load_tune(None, overrides=over)


def _complete(study) -> list:
    return study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))


def test_storage_urls_and_schemes():
    assert parse_storage("tune.log") == ("journal", "tune.log")
    assert parse_storage("file:///tmp/tune.log") == ("journal", "/tmp/tune.log")
    assert parse_storage("sqlite:///x.db") == ("rdb", "sqlite:///x.db")
    pg = "postgresql://user:pw@db.example:5432/optuna"
    assert parse_storage(pg) == ("rdb", pg)  # handed to RDBStorage unchanged
    assert parse_storage("postgresql+psycopg2://h/db") == ("rdb", "postgresql+psycopg2://h/db")
    for bad in ("redis://localhost", "http://h/x", "mysql://h/db", "file://relative.log", ""):
        with pytest.raises(ConfigError):
            parse_storage(bad)


def test_storage_passwords_are_redacted_for_display():
    from studies.tune.config import redact_storage

    assert redact_storage("postgresql://user:s3cret@db:5432/optuna") == (
        "postgresql://user:***@db:5432/optuna"
    )
    assert redact_storage("postgresql+psycopg2://u:p%40ss@h/db?password=x&sslmode=require") == (
        "postgresql+psycopg2://u:***@h/db?password=***&sslmode=require"
    )
    for plain in ("tune.log", "sqlite:///x.db", "postgresql://user@db/optuna", "/tmp/a:b@c"):
        assert redact_storage(plain) == plain
    with pytest.raises(ConfigError) as err:
        parse_storage("mysql://root:s3cret@h/db")
    assert "s3cret" not in str(err.value) and "root:***@h" in str(err.value)


def test_tune_never_prints_the_storage_password(tmp_path: Path, capsys):
    # A PostgreSQL URL whose server is not there: the one-line error names the storage, with
    # its password replaced (port 1 of localhost refuses the connection at once).
    from studies.cli import main

    url = "postgresql://auvoa:s3cret@127.0.0.1:1/optuna?connect_timeout=2"
    argv = ["tune", "--planner", "tapf", "--suite", "smoke", "--trials", "1"]
    assert main([*argv, "--storage", url, "--study", "p"]) == 2
    err = capsys.readouterr().err
    assert "s3cret" not in err and "auvoa:***@127.0.0.1:1" in err, err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    ("over", "field", "value"),
    [
        ({"planner": "nope"}, "planner", "'nope'"),
        ({"suite": "nope"}, "suite", "'nope'"),
        ({"solver": "sa"}, "solver", "'sa'"),
        ({"storage": "redis://h"}, "storage", "'redis://h'"),
        ({"objective": "best"}, "objective", "'best'"),
        ({"colour": 1}, "colour", "1"),
        (
            {"space": [{"name": "tracker.fuzzy.innovation_scale", "low": -1.0, "high": 2.0}]},
            "tracker.fuzzy.innovation_scale",
            "-1.0",
        ),
        ({"space": [{"name": "k_rep", "low": 1.0, "high": 2.0}]}, "space.0.name", "'k_rep'"),
        ({"space": [{"name": "planner.k_rep", "low": 2.0, "high": 1.0}]}, "space.0.low", "2.0"),
        ({"space": [{"name": "planner.nope", "low": 1.0, "high": 2.0}]}, "planner.nope", "1"),
        (
            {"space": [{"name": "planner.k_rep", "low": -5.0, "high": 2.0}]},
            "planner.k_rep",
            "-5.0",
        ),
    ],
)
def test_bad_tuning_configs_are_one_line_errors(tmp_path: Path, over, field, value):
    with pytest.raises(ConfigError) as info:
        _cfg(tmp_path, **over)
    msg = str(info.value)
    assert f"field '{field}'" in msg and value in msg and "\n" not in msg


def test_objective_terms():
    t = episode_terms(
        {"success": True, "captured": True, "tracking_time_s": 30.0, "max_yaw_rate_radps": 1.0},
        "paper-s4",  # t_max 150 s, yaw limit 120 deg/s
    )
    assert t["failure"] == 0.0 and t["time"] == pytest.approx(0.2)
    assert t["yaw"] == pytest.approx(1.0 / (120 * 3.141592653589793 / 180))
    t = episode_terms(
        {"success": False, "captured": False, "tracking_time_s": None, "max_yaw_rate_radps": 0.0},
        "paper-s4",
    )
    assert t == {"failure": 1.0, "time": 1.0, "yaw": 0.0}


def test_run_reaches_exactly_n_complete_trials_and_resumes(tmp_path: Path):
    cfg = _cfg(tmp_path, trials=3)
    res = run_tune(cfg)
    assert res.complete == 3 == len(_complete(res.study)) == res.attempts
    with pytest.raises(ConfigError, match="use --resume"):
        run_tune(cfg)
    res = run_tune(_cfg(tmp_path, trials=5), resume=True)
    assert res.complete == 5 and res.attempts == 5
    params = [tuple(sorted(t.params.items())) for t in _complete(res.study)]
    assert len(set(params)) == 5  # the resumed sampler does not replay earlier points
    other = {"space": [{"name": "planner.k_rep", "low": 1.0, "high": 2.0}]}
    with pytest.raises(ConfigError, match="different configuration"):
        run_tune(_cfg(tmp_path, trials=6, **other), resume=True)


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_resume_fails_and_reenqueues_trials_of_dead_workers(tmp_path: Path):
    cfg = _cfg(tmp_path, trials=2)
    study = open_study(cfg, resume=False)
    from studies.tune.run import _distributions

    orphan = study.ask(fixed_distributions=_distributions(cfg))
    orphan.set_user_attr("worker", {**worker_identity(), "pid": _dead_pid(), "start": None})
    res = run_tune(cfg, resume=True)
    trials = res.study.get_trials(deepcopy=False)
    dead = trials[orphan.number]
    assert dead.state == TrialState.FAIL and dead.user_attrs["failed_reason"] == "worker died"
    retries = [t for t in trials if t.user_attrs.get("retry_of") == orphan.number]
    assert len(retries) == 1 and retries[0].state == TrialState.COMPLETE
    assert retries[0].params == dead.params
    assert res.complete == 2 and res.recovered == 1


KILL_SCRIPT = """
import sys
from studies.tune import load_tune, run_tune
cfg = load_tune(None, overrides={"planner": "tapf", "trials": 8, "study": "k",
    "storage": sys.argv[1], "suite": {"scenarios": ["paper-s4"], "seeds": [0, 1, 2]}})
run_tune(cfg, workers=2)
"""


def test_kill_9_mid_run_then_resume_gives_exactly_n_complete_trials(tmp_path: Path):
    storage = str(tmp_path / "k.log")
    proc = subprocess.Popen([sys.executable, "-c", KILL_SCRIPT, storage], start_new_session=True)
    cfg = load_tune(
        None,
        overrides={
            "planner": "tapf",
            "trials": 8,
            "study": "k",
            "storage": storage,
            "suite": {"scenarios": ["paper-s4"], "seeds": [0, 1, 2]},
        },
    )
    try:
        deadline = time.monotonic() + 90
        while True:
            assert proc.poll() is None, "the tuning run ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.05)
            if not Path(storage).exists():
                continue
            try:
                study = open_study(cfg, resume=True, create=False)
            except ConfigError:
                continue  # not created yet
            states = [t.state for t in study.get_trials(deepcopy=False)]
            if states.count(TrialState.COMPLETE) >= 2 and TrialState.RUNNING in states:
                break
        os.killpg(proc.pid, signal.SIGKILL)  # the run and both worker processes
    finally:
        proc.wait(timeout=30)
    before = open_study(cfg, resume=True, create=False).get_trials(deepcopy=False)
    stale = [t for t in before if t.state == TrialState.RUNNING]
    done_before = [t for t in before if t.state == TrialState.COMPLETE]
    assert stale and len(done_before) < 8
    res = run_tune(cfg, workers=2, resume=True)
    trials = res.study.get_trials(deepcopy=False)
    complete = [t for t in trials if t.state == TrialState.COMPLETE]
    assert len(complete) == 8 == res.complete
    # Nothing lost: every trial completed before the kill is still there, unchanged.
    by_number = {t.number: t for t in trials}
    for t in done_before:
        assert by_number[t.number].state == TrialState.COMPLETE
        assert by_number[t.number].values == t.values
    # Nothing duplicated: each dead worker's point was evaluated exactly once more.
    for t in stale:
        assert by_number[t.number].state == TrialState.FAIL
        retries = [c for c in complete if c.user_attrs.get("retry_of") == t.number]
        # A kill inside ask() can leave a trial with no parameters chosen: nothing to redo.
        assert len(retries) == (1 if t.params else 0)
        if t.params:
            assert {k: retries[0].params[k] for k in t.params} == t.params
    params = [tuple(sorted(c.params.items())) for c in complete]
    assert len(set(params)) == len(params)


def test_export_is_a_run_config_and_a_compare_variant(tmp_path: Path):
    cfg = _cfg(tmp_path, trials=3)
    res = run_tune(cfg)
    best = best_trial(res.study, cfg)
    path = export_best(res.study, cfg, tmp_path / "best.toml")
    spec = resolve("paper-s4", config_file=str(path)).settings
    assert spec.planner == "tapf"
    assert spec.planner_params["k_rep"] == pytest.approx(best.params["planner.k_rep"])
    # The export replays the trial: the same settings, reading and tracker included.
    assert spec == cfg.trial_settings(best.params)
    study = resolve_study(
        {
            "planners": ["tapf", str(path)],
            "scenarios": ["paper-s4"],
            "variants": [
                {"name": "tuned-k", "config": str(path), "planner_params": {"k_att": 1.5}}
            ],
        },
        source="test",
    )
    v = {x.name: x for x in study.variants}
    assert v["best"].planner == "tapf"
    assert v["best"].planner_params["rho_0"] == pytest.approx(best.params["planner.rho_0"])
    assert v["tuned-k"].planner_params["k_att"] == 1.5
    assert v["tuned-k"].planner_params["k_rep"] == pytest.approx(best.params["planner.k_rep"])


def test_multi_objective_uses_nsga2_and_plots_a_pareto_front(tmp_path: Path):
    cfg = _cfg(tmp_path, trials=4, objective="multi", study="m")
    res = run_tune(cfg)
    assert res.complete == 4
    assert isinstance(res.study.sampler.inner, optuna.samplers.NSGAIISampler)
    assert all(len(t.values) == 3 for t in _complete(res.study))
    best = best_trial(res.study, cfg)
    assert best.number in {t.number for t in res.study.best_trials}
    png = plot_study(res.study, cfg, tmp_path / "pareto.png")
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_list_elements_of_a_setting_can_be_searched(tmp_path: Path):
    space = [{"name": "tracker.fuzzy.output_levels.2", "low": 0.08, "high": 0.12}]
    cfg = _cfg(tmp_path, space=space, base={"tracker": {"model": "imm-igauss"}})
    s = cfg.settings({"tracker.fuzzy.output_levels.2": 0.11})
    assert s["tracker"]["model"] == "imm-igauss"
    assert s["tracker"]["fuzzy"]["output_levels"] == [0.04, 0.07, 0.11, 0.13, 0.16]
    # Every section is complete (the run spec's defaults filled in), as the export writes it.
    assert s["planner"] == cfg.base_settings.planner_params


def test_a_dead_workers_journal_lock_is_broken_without_a_word(tmp_path: Path, monkeypatch):
    # A worker killed while holding the journal lock leaves its lock file; the next writer
    # breaks it after the grace period, and Optuna's warning about that is not printed (a
    # Ctrl-C's contract is one line on stderr).
    import logging

    import studies.tune.run as tr

    monkeypatch.setattr(tr, "JOURNAL_LOCK_GRACE_S", 0.2)
    seen: list[str] = []

    class Seen(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            seen.append(record.getMessage())

    handler = Seen()
    logger = logging.getLogger("optuna.storages.journal._file")  # Optuna's lock messages
    logger.addHandler(handler)
    monkeypatch.setattr(logger, "propagate", False)
    path = tmp_path / "t.log"
    lock = Path(f"{path}.lock")
    lock.write_text("")  # the lock of a dead worker
    storage = tr.open_storage(str(path))
    study = optuna.create_study(storage=storage, study_name="s")
    study.tell(study.ask(), 1.0)
    assert not lock.exists()
    logger.removeHandler(handler)
    assert len(_complete(study)) == 1
    assert not [m for m in seen if "Forcibly" in m], seen


def _cli(argv: list[str]) -> dict:
    import io
    import json
    from contextlib import redirect_stdout

    from studies.cli import main

    buf = io.StringIO()
    with redirect_stdout(buf):
        assert main(argv) == 0
    return json.loads(buf.getvalue())


def test_the_export_replays_the_best_trials_episodes(tmp_path: Path):
    """``tune --export`` names tracker and reading and lists the best trial's episodes;
    ``run --config`` of the export gives the same numbers for each."""
    best = tmp_path / "best.toml"
    doc = _cli(
        [
            "tune", "--planner", "scd-sapf", "--suite", "smoke", "--trials", "3",
            "--export", str(best), "--storage", str(tmp_path / "t.log"), "--json",
        ]
    )  # fmt: skip
    assert doc["tracker"] == "imm-igauss" and doc["reading"] == "primary"
    episodes = doc["best"]["episodes"]
    assert [(e["scenario"], e["seed"]) for e in episodes] == [("paper-s4", 0)]
    for e in episodes:
        ran = _cli(
            ["run", "--config", str(best), e["scenario"], "--seed", str(e["seed"]), "--json"]
        )
        for k in ("success", "tracking_time_s", "max_yaw_rate_radps", "min_clearance_m"):
            assert ran[k] == e[k], k
        assert (ran["tracker"], ran["reading"]) == (doc["tracker"], doc["reading"])


@pytest.mark.parametrize("solver", _solvers.available())
def test_every_solver_has_its_own_default_space(tmp_path: Path, solver: str):
    import solvers

    cfg = _cfg(tmp_path, planner="scd-sapf", solver=solver, space=[])
    names = [p.name for p in cfg.space]
    own = [p["name"] for p in solvers.search_space(solver)]
    assert own and names[: len(own)] == own  # the solver's space, then the planner's
    assert "planner.cost.weights.risk" in names


@pytest.mark.parametrize("planner", _planner_names())
def test_every_planner_has_a_default_space(tmp_path: Path, planner: str):
    cfg = _cfg(tmp_path, planner=planner, space=[])
    assert cfg.space and cfg.reading == "primary" and cfg.tracker == "imm-igauss"


@pytest.mark.slow
@pytest.mark.parametrize(
    ("flag", "name"),
    [("--solver", s) for s in _solvers.available()]
    + [("--planner", p) for p in _planner_names() if p != "scd-sapf"],  # scd-sapf: by solver
)
def test_tune_runs_for_every_solver_and_planner(tmp_path: Path, flag: str, name: str):
    doc = _cli(
        ["tune", flag, name, "--trials", "2", "--suite", "smoke", "--json",
         "--storage", str(tmp_path / "t.log")]
    )  # fmt: skip
    assert doc["complete"] == 2 and doc["failed"] == 0


def test_relative_storage_resolves_against_the_file_or_the_working_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    """A relative journal path written in a config file lives beside the file; the same path
    given as ``--storage`` is the user's, relative to the working directory."""
    cfgdir = tmp_path / "configs"
    cfgdir.mkdir()
    (cfgdir / "t.toml").write_text(
        'planner = "tapf"\ntrials = 2\nstudy = "t"\nstorage = "in-file.log"\n'
        '[suite]\nscenarios = ["paper-s4"]\nseeds = [0]\n'
    )
    monkeypatch.chdir(tmp_path)
    from_file = load_tune(cfgdir / "t.toml")
    assert Path(from_file.storage) == cfgdir / "in-file.log"
    from_flag = load_tune(cfgdir / "t.toml", overrides={"storage": "from-flag.log"})
    assert from_flag.storage == "from-flag.log"
    assert (Path.cwd() / from_flag.storage).parent == tmp_path

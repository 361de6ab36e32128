"""Errors that name the right thing (issue 27): the config file, the nested scenario file, the
flag; and library entry points that check their arguments."""

from __future__ import annotations

import numpy as np
import pytest


def test_a_bad_planner_value_in_config_names_the_config_file(cli, tmp_path):
    (tmp_path / "c.toml").write_text('[planner]\nname = "tapf"\nk_att = "abc"\n')
    line = cli("run", "paper-s4", "--config", "c.toml", cwd=tmp_path).one_error(
        "c.toml", "planner.k_att", "abc"
    )
    assert "--set" not in line


def test_a_bad_planner_value_in_set_still_names_set(cli, tmp_path):
    (tmp_path / "c.toml").write_text('[planner]\nname = "tapf"\nk_att = 1.0\n')
    r = cli("run", "paper-s4", "--config", "c.toml", "--set", "planner.k_att=-1", cwd=tmp_path)
    r.one_error("--set", "planner.k_att")


def test_a_set_overriding_the_files_value_wins(cli, tmp_path):
    (tmp_path / "c.toml").write_text('[planner]\nname = "tapf"\nk_att = -1\n')
    argv = ("run", "paper-s4", "--config", "c.toml", "--set", "planner.k_att=2", "--json")
    assert cli(*argv, cwd=tmp_path).rc == 0


def test_a_tune_suite_without_seeds_is_refused_before_any_trial(cli, tmp_path):
    (tmp_path / "t.toml").write_text(
        'planner = "tapf"\nsuite = { scenarios = ["paper-s4"], seeds = [] }\n'
    )
    r = cli("tune", "--config", "t.toml", "--trials", "1", "--storage", "t.log", cwd=tmp_path)
    r.one_error("t.toml", "suite.seeds")
    assert not (tmp_path / "t.log").exists()


def test_a_bad_scenario_file_in_a_tune_suite_is_named(cli, tmp_path):
    (tmp_path / "bad.toml").write_text("dt = -1\n")
    (tmp_path / "t.toml").write_text(
        'planner = "tapf"\nsuite = { scenarios = ["bad.toml"], seeds = [0] }\n'
    )
    r = cli("tune", "--config", "t.toml", "--trials", "1", "--storage", "t.log", cwd=tmp_path)
    line = r.one_error("bad.toml", "t.toml", "dt")
    assert line.index("bad.toml") < line.index("t.toml")  # the nested file first


@pytest.mark.parametrize("only", ["", ",", " "])
def test_bench_only_empty_is_refused(cli, tmp_path, only):
    r = cli("bench", "--only", only, "--quick", cwd=tmp_path)
    r.one_error("--only", "names no benchmark")
    assert r.out == ""


def test_make_checks_its_arguments():
    from toolkit.scenarios import make

    with pytest.raises(TypeError, match="make: name"):
        make(None)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="make: overrides"):
        make("paper-s4", ["dt"])  # type: ignore[arg-type]


def test_run_episode_checks_its_arguments():
    from studies.factory import make_planner
    from toolkit.scenarios import make
    from toolkit.simulation import run_episode

    spec = make("paper-s5", {"t_max": 2})
    pl, _, _ = make_planner("tapf")
    with pytest.raises(TypeError, match="run_episode: planner"):
        run_episode(spec, None)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="run_episode: sim must be a SimConfig"):
        run_episode(spec, pl, sim={"substeps": 2})  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="run_episode: scenario"):
        run_episode("paper-s5", pl)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="run_episode: tracker_config"):
        run_episode(spec, pl, tracker_config={"model": "cv"})  # type: ignore[arg-type]


def test_a_trackers_horizon_is_bounded_in_the_library():
    from toolkit.limits import MAX_HORIZON
    from toolkit.tracking import TrackerConfig, make_tracker

    for model in ("cv", "igauss", "imm-igauss"):
        try:
            cfg = TrackerConfig(model=model)
        except ValueError:
            continue
        bank = make_tracker(cfg, n_objects=1, dt=0.5, noise_std=0.1)
        bank.step(np.zeros((1, 2)))
        bank.step(np.ones((1, 2)))
        assert bank.predict(MAX_HORIZON).position.shape[1] == MAX_HORIZON + 1
        with pytest.raises(ValueError, match=f"at most {MAX_HORIZON}"):
            bank.predict(10**7)

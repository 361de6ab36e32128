"""Extreme and contradictory values: refused at validation, naming the user's own words.

Also the "one set of rules" table: the same mistake given to ``run``, ``compare`` and ``tune``
is refused by all three.
"""

from __future__ import annotations

from pathlib import Path

import pytest

import studies.argtypes
import toolkit.limits

BIG_SEED = str(2**63)


@pytest.fixture
def files(tmp_path: Path) -> Path:
    (tmp_path / "long.toml").write_text(
        'id = "long"\ndt = 0.1\nt_max = 1e7\n[auv]\nposition = [0.0, 0.0]\n'
        "[target]\nposition = [50.0, 50.0]\n"
    )
    (tmp_path / "captured.toml").write_text(
        'id = "captured"\ndt = 0.1\nt_max = 10.0\ncapture_radius = 2.0\n'
        "[auv]\nposition = [0.0, 0.0]\n[target]\nposition = [1.0, 1.0]\n"
    )
    (tmp_path / "badplanner.toml").write_text('[planner]\nname = "bogus"\n')
    (tmp_path / "badseed.toml").write_text(f"seed = {BIG_SEED}\n")
    (tmp_path / "count0.toml").write_text(
        'planners = ["tapf"]\nscenarios = [{ family = "head-on", count = 0 }]\n'
    )
    (tmp_path / "many.toml").write_text(
        'planners = ["tapf"]\nscenarios = ["paper-s4"]\nseeds = "many"\n'
    )
    (tmp_path / "bigseeds.toml").write_text(
        f'planners = ["tapf"]\nscenarios = ["paper-s4"]\nseeds = [1, {BIG_SEED}]\n'
    )
    (tmp_path / "huge.toml").write_bytes(b"# " + b"x" * toolkit.limits.MAX_CONFIG_BYTES + b"\n")
    return tmp_path


RUN = ("run", "paper-s4")
CASES = [
    # bounds
    ((*RUN, "--set", "sensor.noise_std=1e200"), ("--set", "sensor.noise_std", "10000")),
    ((*RUN, "--set", "sim.substeps=100000"), ("--set", "sim.substeps", "1000")),
    ((*RUN, "--set", "dt=1e-300"), ("--set", "'dt'", "200000 steps")),
    (("run", "long.toml"), ("long.toml", "t_max", "200000 steps")),
    ((*RUN, "--set", "planner.n_steps=100000", "--planner", "scd-sapf"), ("planner.n_steps",)),
    ((*RUN, "--seed", BIG_SEED), ("--seed", "2**63 - 1")),
    ((*RUN, "--config", "badseed.toml"), ("badseed.toml", "'seed'")),
    ((*RUN, "--config", "/dev/zero"), ("/dev/zero", "byte limit")),
    ((*RUN, "--config", "huge.toml"), ("huge.toml", "byte limit")),
    (("track", "motion-1", "--horizon", "100000"), ("--horizon",)),
    (("track", "motion-1", "--horizon", "1000"), ("--horizon", "600 steps")),
    (("track", "motion-1", "--noise-std", "1e200"), ("--noise-std",)),
    (("scenarios", "--family", "head-on", "--count", "0", "--out", "D"), ("--count",)),
    (("compare", "--config", "bigseeds.toml"), ("bigseeds.toml", "seeds.1", str(2**63 - 1))),
    (("tune", "--planner", "tapf", "--seed", BIG_SEED), ("--seed",)),
    # the user's own words
    ((*RUN, "--config", "badplanner.toml"), ("badplanner.toml", "planner.name", "bogus")),
    (("compare", "--config", "count0.toml"), ("count0.toml", "scenarios.0.count")),
    (("compare", "--config", "many.toml"), ("many.toml", "'seeds'", "int or list[int]")),
    (
        ("compare", "--planners", "bogus", "--scenarios", "paper-s4"),
        ("--planners", "planners.0", "bogus"),
    ),
    (("tune", "--planner", "bogus"), ("--planner", "bogus")),
    # surprising successes
    (("run", "captured.toml"), ("captured.toml", "capture_radius", "inside")),
    (("run", "motion-1"), ("capture_radius",)),
]


@pytest.mark.parametrize(("argv", "words"), CASES, ids=[" ".join(c[0]) for c in CASES])
def test_bad_value_is_one_line_naming_it(cli, files: Path, argv, words):
    cli(*argv, cwd=files).one_error(*words)
    assert not (files / "D").exists()


SAME_RULES = [
    ("a solver for a planner that takes none", ["--planner", "tapf", "--solver", "mpc"]),
    ("an unknown solver", ["--planner", "scd-sapf", "--solver", "nope"]),
    ("an unknown planner", ["--planner", "nope"]),
]


def _front_ends(words: list[str]) -> dict[str, list[str]]:
    planner = words[words.index("--planner") + 1]
    solver = words[words.index("--solver") + 1] if "--solver" in words else None
    compare = ["compare", "--planners", planner, "--scenarios", "paper-s4"]
    if solver:
        compare += ["--solvers", solver]
    return {
        "run": ["run", "paper-s4", *words],
        "compare": compare,
        "tune": ["tune", "--suite", "smoke", "--trials", "1", *words],
    }


@pytest.mark.parametrize(("what", "words"), SAME_RULES, ids=[w for w, _ in SAME_RULES])
def test_run_compare_and_tune_refuse_the_same_input(cli, tmp_path: Path, what, words):
    del what
    for argv in _front_ends(words).values():
        cli(*argv, cwd=tmp_path).one_error()
    assert list(tmp_path.iterdir()) == []


def test_solver_options_rejected_by_run_as_by_the_others(cli, tmp_path: Path):
    # A planner without a solver (TAPF) refuses solver options by name; SCD-SAPF (the default)
    # refuses an option its solver does not have.
    cli("run", "paper-s4", "--planner", "tapf", "--set", "solver.x=3", cwd=tmp_path).one_error(
        "solver.x", "--set"
    )
    cli("run", "paper-s4", "--set", "solver.x=3", cwd=tmp_path).one_error("--set", "'x'")


def test_argparse_bounds_match_the_toolkit_limits():
    assert studies.argtypes.MAX_SEED == toolkit.limits.MAX_SEED
    pairs = [
        (studies.argtypes.family_count, toolkit.limits.MAX_FAMILY_COUNT),
        (studies.argtypes.horizon_steps, toolkit.limits.MAX_HORIZON),
        (studies.argtypes.seed_count, toolkit.limits.MAX_SEED_COUNT),
        (studies.argtypes.trial_count, toolkit.limits.MAX_TRIALS),
        (studies.argtypes.worker_count, toolkit.limits.MAX_WORKERS),
    ]
    for parse, limit in pairs:
        assert parse(str(limit)) == limit
        with pytest.raises(Exception, match=str(limit)):
            parse(str(limit + 1))

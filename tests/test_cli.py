"""The command-line contract: JSON fields, exit status 2 on bad input, nothing written, determinism."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

RUN_FIELDS = [
    "scenario",
    "planner",
    "solver",
    "seed",
    "success",
    "captured",
    "collision",
    "deadlock",
    "tracking_time_s",
    "min_clearance_m",
    "max_accel_mps2",
    "max_yaw_rate_radps",
    "path_length_m",
    "steps",
    "step_time_ms_median",
    "step_time_ms_max",
]


def auvoa(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "studies.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
    )


def test_help_and_scenarios():
    r = auvoa("--help")
    assert r.returncode == 0 and "run" in r.stdout
    r = auvoa("scenarios")
    assert r.returncode == 0
    assert "paper-s4" in r.stdout and "motion-3" in r.stdout


def test_run_json_prints_one_object_with_every_field():
    r = auvoa("run", "paper-s4", "--planner", "tapf", "--json")
    assert r.returncode == 0, r.stderr
    m = json.loads(r.stdout)
    for f in RUN_FIELDS:
        assert f in m
    assert m["scenario"] == "paper-s4" and m["planner"] == "tapf" and m["solver"] is None
    assert r.stdout.count("\n") == 1


def test_run_out_writes_files_and_config_reproduces(tmp_path: Path):
    out = tmp_path / "a"
    r = auvoa(
        "run",
        "paper-s5-noisy",
        "--planner",
        "tapf",
        "--seed",
        "4",
        "--set",
        "planner.k_rep=7",
        "--out",
        str(out),
        "--json",
    )
    assert r.returncode == 0, r.stderr
    for name in ("metrics.json", "trajectory.csv", "config.toml", "path.png"):
        assert (out / name).stat().st_size > 0
    assert (out / "path.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    for col in (
        "t",
        "auv_x",
        "auv_heading_deg",
        "cmd_speed",
        "target_meas_x",
        "obs0_x",
        "obs0_meas_y",
    ):
        assert col in header
    assert "k_rep = 7.0" in (out / "config.toml").read_text()
    out2 = tmp_path / "b"
    r2 = auvoa(
        "run",
        "paper-s5-noisy",
        "--seed",
        "4",
        "--config",
        str(out / "config.toml"),
        "--out",
        str(out2),
    )
    assert r2.returncode == 0, r2.stderr
    assert (out / "trajectory.csv").read_bytes() == (out2 / "trajectory.csv").read_bytes()


def _strip_timing(text: str) -> dict:
    m = json.loads(text)
    return {k: v for k, v in m.items() if not k.startswith("step_time_ms")}


def test_same_seed_gives_byte_identical_outputs(tmp_path: Path):
    runs = []
    for name in ("x", "y"):
        r = auvoa("run", "paper-s5-noisy", "--seed", "11", "--out", str(tmp_path / name))
        assert r.returncode == 0, r.stderr
        runs.append(tmp_path / name)
    a, b = runs
    assert (a / "trajectory.csv").read_bytes() == (b / "trajectory.csv").read_bytes()
    assert _strip_timing((a / "metrics.json").read_text()) == _strip_timing(
        (b / "metrics.json").read_text()
    )
    r = auvoa("run", "paper-s5-noisy", "--seed", "12", "--out", str(tmp_path / "z"))
    assert (tmp_path / "z" / "trajectory.csv").read_bytes() != (a / "trajectory.csv").read_bytes()


BAD_FILES = {
    "malformed": ("dt = = 1\n", "malformed TOML"),
    "negative-dt": (
        "dt = -1\nt_max = 10.0\n[auv]\nposition = [0.0, 0.0]\n[target]\nposition = [0.0, 9.0]\n",
        "'dt'",
    ),
    "nan": (
        "dt = nan\nt_max = 10.0\n[auv]\nposition = [0.0, 0.0]\n[target]\nposition = [0.0, 9.0]\n",
        "'dt'",
    ),
    "unknown-key": (
        "dt = 0.5\nt_max = 10.0\nwind = 3\n[auv]\nposition = [0.0, 0.0]\n[target]\nposition = [0.0, 9.0]\n",
        "'wind'",
    ),
    "missing-key": ("dt = 0.5\nt_max = 10.0\n[target]\nposition = [0.0, 9.0]\n", "'auv'"),
    "wrong-type": (
        'dt = 0.5\nt_max = 10.0\n[auv]\nposition = [0.0, 0.0]\ntau_v = "slow"\n[target]\nposition = [0.0, 9.0]\n',
        "'auv.tau_v'",
    ),
    "bad-radius": (
        "dt = 0.5\nt_max = 10.0\n[auv]\nposition = [0.0, 0.0]\n[target]\nposition = [0.0, 9.0]\n[[obstacles]]\nposition = [1.0, 1.0]\nradius = -1.0\n",
        "'obstacles.0.radius'",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_scenario_file_exits_2_with_one_line(tmp_path: Path, case: str):
    text, needle = BAD_FILES[case]
    f = tmp_path / f"{case}.toml"
    f.write_text(text)
    out = tmp_path / "out"
    r = auvoa("run", str(f), "--out", str(out))
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert needle in r.stderr and str(f) in r.stderr
    assert not out.exists()


@pytest.mark.parametrize(
    "args,needle",
    [
        (["run", "paper-s99"], "paper-s99"),
        (["run", "paper-s4", "--planner", "bug2"], "bug2"),
        (["run", "paper-s4", "--set", "planner.k_rep=-3"], "planner.k_rep"),
        (["run", "paper-s4", "--set", "planner.gain=3"], "planner.gain"),
        (["run", "paper-s4", "--set", "dt=0"], "'dt'"),
        (["run", "paper-s4", "--set", "sensor.noise_std=nan"], "sensor.noise_std"),
        (["run", "paper-s4", "--set", "tracker.model=kalman9"], "tracker.model"),
        (["run", "paper-s4", "--set", "novalue"], "novalue"),
        (["run", "paper-s4", "--seed", "-1"], "seed"),
        (["run", "paper-s4", "--config", "/nonexistent/cfg.toml"], "cfg.toml"),
    ],
)
def test_bad_arguments_exit_2(tmp_path: Path, args, needle):
    out = tmp_path / "out"
    r = auvoa(*args, "--out", str(out))
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert needle in r.stderr
    assert not out.exists()


TRACK_FIELDS = [
    "motion",
    "model",
    "seed",
    "rmse_x",
    "rmse_y",
    "me_x",
    "me_y",
    "nees_mean",
    "nis_mean",
]


def test_track_json_fields_and_bad_input():
    r = auvoa("track", "motion-1", "--model", "cv", "--seed", "2", "--json")
    assert r.returncode == 0, r.stderr
    m = json.loads(r.stdout)
    assert [f for f in TRACK_FIELDS if f not in m] == []
    assert m["motion"] == "motion-1" and m["model"] == "cv" and m["seed"] == 2
    for args, needle in [
        (["track", "motion-1", "--noise-std", "nan"], "noise_std"),
        (["track", "motion-1", "--model", "kf9"], "kf9"),
        (["track", "motion-1", "--horizon", "0"], "horizon"),
        (["track", "motion-1", "--set", "tracker.igauss_alpha=-1"], "igauss_alpha"),
    ]:
        r = auvoa(*args)
        assert r.returncode == 2, (args, r.stderr)
        assert "Traceback" not in r.stderr and needle in r.stderr

"""``auvoa run --animate``: the recorder leaves the episode unchanged, GIFs are reproducible,
and a format that cannot be written is refused before the episode runs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from studies.animate import PredictionRecorder, check_animation_path, write_animation
from toolkit.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]
SHORT = {"t_max": 6.0}


def _episode(planner_name: str, recorder: bool):
    import solvers
    from toolkit.planners.scd_sapf import ScdSapfPlanner
    from toolkit.planners.tapf import TapfPlanner
    from toolkit.scenarios import make
    from toolkit.simulation import run_episode

    spec = make("paper-s5-noisy", SHORT)
    pl = (
        ScdSapfPlanner(None, solvers.get_minimizer("sa"))
        if planner_name == "scd-sapf"
        else TapfPlanner(None)
    )
    rec = PredictionRecorder(pl) if recorder else None
    return run_episode(spec, rec or pl, seed=3), rec


def _outcome(ep):
    d = ep.metrics.to_dict()
    return {k: v for k, v in d.items() if not k.startswith("step_time_ms")}


@pytest.mark.parametrize("planner", ["scd-sapf", "tapf"])
def test_recorder_leaves_the_episode_unchanged(planner):
    plain, _ = _episode(planner, recorder=False)
    recorded, rec = _episode(planner, recorder=True)
    assert _outcome(recorded) == _outcome(plain)
    assert recorded.rows == plain.rows
    assert recorded.metrics.solver == plain.metrics.solver
    steps = len(recorded.infos)
    horizon = 5  # SCD-SAPF's default n_steps; TAPF gets the paper's N
    assert len(rec.obstacles) == len(rec.target) == steps
    assert rec.obstacles[0].shape == (1, horizon + 1, 2)
    assert rec.target[0].shape == (horizon + 1, 2)
    # Index 0 is the tracked estimate, near the measured position of that step.
    meas = np.array([recorded.rows["obs0_meas_x"][2], recorded.rows["obs0_meas_y"][2]])
    assert np.linalg.norm(rec.obstacles[2][0, 0] - meas) < 2.0


def test_gif_is_written_atomically_and_reproducibly(tmp_path: Path):
    from PIL import Image

    ep, rec = _episode("scd-sapf", recorder=True)
    a = write_animation(ep, rec, tmp_path / "a.gif")
    b = write_animation(ep, rec, tmp_path / "b.gif")
    assert a.read_bytes() == b.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif", "b.gif"]  # no temp file
    with Image.open(a) as im:
        assert im.format == "GIF" and im.n_frames >= len(ep.infos) // 2
        first = np.asarray(im.convert("RGB"))
        im.seek(im.n_frames - 1)
        last = np.asarray(im.convert("RGB"))
    assert not np.array_equal(first, last)  # it moves


def test_animation_needs_the_recorded_predictions():
    from studies.animate import episode_animation

    ep, _ = _episode("tapf", recorder=False)
    with pytest.raises(ValueError, match="recorded predictions"):
        episode_animation(ep, PredictionRecorder(_FakePlanner()))


class _FakePlanner:
    name = "fake"

    def reset(self, *, rng):
        del rng

    def plan(self, obs):
        raise AssertionError("not called")


def test_formats_are_checked(tmp_path: Path, monkeypatch):
    assert check_animation_path(tmp_path / "x.gif").suffix == ".gif"
    with pytest.raises(ConfigError, match="unknown animation format"):
        check_animation_path(tmp_path / "x.avi")
    with pytest.raises(ConfigError, match="directory does not exist"):
        check_animation_path(tmp_path / "nope" / "x.gif")
    monkeypatch.setenv("PATH", str(tmp_path))  # no ffmpeg here
    with pytest.raises(ConfigError, match="needs ffmpeg"):
        check_animation_path(tmp_path / "x.mp4")


@pytest.mark.parametrize("name", ["a.mp4", "a.webm"])
def test_cli_refuses_before_running(tmp_path: Path, name: str):
    r = subprocess.run(
        [sys.executable, "-m", "studies.cli", "run", "paper-s4", "--animate", name],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={"PATH": str(tmp_path), "PYTHONPATH": str(ROOT)},  # no ffmpeg on this PATH
        timeout=300,
    )
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "--animate" in r.stderr and name in r.stderr
    assert r.stdout == "" and list(tmp_path.iterdir()) == []


def test_cli_writes_a_gif(tmp_path: Path):
    from studies.cli import main

    gif = tmp_path / "s5.gif"
    argv = ["run", "paper-s5", "--set", "t_max=4", "--animate", str(gif), "--json"]
    assert main(argv) == 0
    assert gif.read_bytes()[:6] == b"GIF89a"

"""``--animate`` (issue 27, 29): exclusive temporary files, the path checked before the
episode, a failing ffmpeg and a full disk as one line naming the path, progress, and a GIF
sized for reading with its legend outside the data."""

from __future__ import annotations

import errno
import os
import stat
import sys

import pytest

from studies.animate import PredictionRecorder, episode_animation, write_animation

from ._cli import run as run_cli

SHORT = ("run", "paper-s5", "--set", "t_max=4")


@pytest.fixture(scope="module")
def short_episode():
    from studies.cli import run_one

    recs: list[PredictionRecorder] = []

    def wrap(p):
        recs.append(PredictionRecorder(p))
        return recs[-1]

    ep, _, _ = run_one(
        "paper-s5", planner=None, solver=None, config=None, sets=["t_max=4"], seed=0, wrap=wrap
    )
    return ep, recs[0]


def test_planted_symlinks_at_predictable_names_are_never_followed(tmp_path, short_episode):
    ep, rec = short_episode
    victim = tmp_path / "victim"
    victim.write_bytes(b"root-owned secret")
    # Every name a pid-based temporary file could have, pointing at the victim.
    for pid in {os.getpid(), *range(1, 64)}:
        os.symlink(victim, tmp_path / f".x.{pid}.tmp.gif")
    write_animation(ep, rec, tmp_path / "x.gif")
    assert victim.read_bytes() == b"root-owned secret"
    assert (tmp_path / "x.gif").read_bytes()[:6] == b"GIF89a"
    assert not (tmp_path / "x.gif").is_symlink()
    left = [p.name for p in tmp_path.iterdir() if not p.is_symlink()]
    assert sorted(left) == ["victim", "x.gif"]  # no temporary file left behind


def test_an_unwritable_animate_path_is_refused_before_the_episode(cli, tmp_path):
    # /proc refuses new files even to root: a directory that exists but cannot be written.
    r = cli(*SHORT, "--out", "D", "--animate", "/proc/auvoa-x.gif", cwd=tmp_path)
    r.one_error("--animate", "/proc/auvoa-x.gif")
    assert r.out == "" and not (tmp_path / "D").exists()  # --out not written first


@pytest.mark.skipif(sys.platform != "linux", reason="a fake ffmpeg script")
def test_a_failing_ffmpeg_is_one_line_naming_the_path(tmp_path):
    bindir = tmp_path / "bin"
    bindir.mkdir()
    fake = bindir / "ffmpeg"
    fake.write_text(
        "#!/bin/sh\ncat >/dev/null\necho 'ffmpeg version fake' >&2\n"
        "echo \"Unknown encoder 'libx264'\" >&2\nexit 1\n"
    )
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    work = tmp_path / "w"
    work.mkdir()
    env_path = f"{bindir}{os.pathsep}{os.environ.get('PATH', '')}"
    import subprocess

    from ._cli import env

    r = subprocess.run(
        [sys.executable, "-m", "studies.cli", *SHORT, "--animate", "a.mp4", "--json"],
        cwd=work,
        env={**env(), "PATH": env_path},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert "a.mp4" in lines[0] and "ffmpeg" in lines[0] and "libx264" in lines[0]
    assert list(work.iterdir()) == []  # no temporary file, no half-written a.mp4


def test_a_full_disk_names_the_animation_path(cli, tmp_path, monkeypatch):
    from PIL import Image

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Image.Image, "save", full)
    r = cli(*SHORT, "--animate", "a.gif", "--json", cwd=tmp_path)
    r.one_error("No space left on device", "a.gif")
    assert list(tmp_path.iterdir()) == []


def test_animate_reports_its_progress_on_stderr(tmp_path):
    r = run_cli([*SHORT, "--animate", "a.gif"], cwd=tmp_path)
    assert r.rc == 0, r.err
    assert "auvoa run: [1/2] episode" in r.err
    assert "auvoa run: [2/2] animation -> a.gif" in r.err
    assert "wrote              a.gif" in r.out


def test_the_gif_is_sized_for_reading_with_the_legend_outside_the_data(short_episode):
    ep, rec = short_episode
    anim = episode_animation(ep, rec)
    fig = anim._fig
    fig.canvas.draw()
    w, h = fig.get_size_inches() * 80
    assert w >= 640 and h >= 360
    axes = fig.axes
    assert len(axes) == 2  # the whole episode and the encounter, zoomed
    rend = fig.canvas.get_renderer()
    (legend,) = fig.legends
    lb = legend.get_window_extent(rend)
    for ax in axes:
        assert not lb.overlaps(ax.get_window_extent(rend))
        assert not lb.overlaps(ax.xaxis.label.get_window_extent(rend))
    # The encounter panel is zoomed: at most a third of the overview's width.
    wide = [ax.get_xlim()[1] - ax.get_xlim()[0] for ax in axes]
    assert wide[1] <= wide[0] / 3 or wide[1] <= 12.0 + 1e-9
    anim._func(0)  # a frame draws

"""Animations of an episode (``auvoa run SCENARIO --animate FILE.gif|.mp4``).

Each frame is one planner step: the AUV (a triangle along its heading) with its wake, the
target, each obstacle with its safety circle (radius ``r_i``) and, when the planner reports it,
its SCD risk circle (``R_i``, dashed; red while SCD flags the obstacle), and the tracked
obstacles' and target's predicted positions over the prediction horizon (what the planner
saw at that step, Eq. 16).

The predictions are not part of an :class:`~toolkit.simulation.Episode`; they are recorded
while the episode runs by :class:`PredictionRecorder`, a planner proxy that asks the trackers
for the same read-only, cached prediction the planner asks for, so the episode is unchanged.

GIFs are written with Pillow (always available with matplotlib), MP4s with ffmpeg, which must
be on ``PATH``. Frames are rendered by Agg, so the same episode gives the same bytes.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.errors import ConfigError
from toolkit.planners.base import Command, Observation, Planner
from toolkit.simulation import Episode

#: Animation formats by file suffix.
FORMATS = (".gif", ".mp4")
#: Prediction horizon (steps) shown for a planner that has none of its own (TAPF); the
#: paper's N.
DEFAULT_HORIZON = 5
#: At most this many frames; longer episodes show every k-th step.
MAX_FRAMES = 160


def check_animation_path(path: str | Path, source: str = "--animate") -> Path:
    """Validate an animation file name before any episode runs: a ``.gif`` or an ``.mp4``
    (which needs ffmpeg on ``PATH``), not a directory, in an existing directory this process
    can write in. Raises ConfigError."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in FORMATS:
        raise ConfigError(
            source, "animate", str(path), f"unknown animation format (known: {', '.join(FORMATS)})"
        )
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise ConfigError(
            source,
            "animate",
            str(path),
            "an .mp4 needs ffmpeg, which is not on PATH (install ffmpeg, or write a .gif)",
        )
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise ConfigError(source, "animate", str(path), "its directory does not exist")
    from studies.atomic import check_output_file

    check_output_file(p, source, "animate")  # a directory this process can write in
    return p


class AnimationProgress:
    """Progress of ``auvoa run --animate`` on stderr (:class:`studies.progress.Progress`): two
    sections, the episode and the rendering, the frame count on a terminal's bar.

    Use as a context manager; ``enabled=False`` says nothing (``--json``)."""

    def __init__(self, path: str | Path, *, enabled: bool = True, stream: Any = None) -> None:
        from studies.progress import Progress

        self.path = str(path)
        self._p = Progress(2, "auvoa run", stream=stream) if enabled else None

    def __enter__(self) -> AnimationProgress:
        if self._p is not None:
            self._p.__enter__()
            self._p.section("episode")
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._p is not None:
            self._p.__exit__(*exc)

    def rendering(self) -> None:
        if self._p is not None:
            self._p.section(f"animation -> {self.path}")

    def frame(self, i: int, total: int) -> None:
        if self._p is not None:
            self._p.note(f"frame {i}/{total}")


class PredictionRecorder:
    """A planner proxy that records the predicted tracks the planner sees at each step.

    Parameters
    ----------
    planner : Planner
        The planner that decides; every call is passed through unchanged.
    horizon : int, optional
        Steps ahead to record; default the planner's ``config.n_steps``, else
        :data:`DEFAULT_HORIZON`.

    Attributes
    ----------
    obstacles : list of ndarray, each shape (M, horizon + 1, 2)
        Predicted obstacle positions (m) at each planner step; index 0 is the estimate.
    target : list of ndarray, each shape (horizon + 1, 2)
        Predicted target positions (m) at each planner step.
    """

    def __init__(self, planner: Planner, horizon: int | None = None) -> None:
        self.inner = planner
        self.name = planner.name
        self.solver = getattr(planner, "solver", None)
        own = getattr(getattr(planner, "config", None), "n_steps", None)
        self.horizon = int(horizon or own or DEFAULT_HORIZON)
        self.obstacles: list[np.ndarray] = []
        self.target: list[np.ndarray] = []

    def reset(self, *, rng: np.random.Generator) -> None:
        self.obstacles.clear()
        self.target.clear()
        self.inner.reset(rng=rng)

    def plan(self, obs: Observation) -> Command:
        # The banks cache predict(n) per state: the planner's own call gets these arrays.
        self.obstacles.append(np.array(obs.obstacles.predict(self.horizon).position))
        self.target.append(np.array(obs.target.predict(self.horizon).position[0]))
        return self.inner.plan(obs)


def _frames(n: int, max_frames: int) -> np.ndarray:
    step = max(1, -(-n // max_frames))
    idx = np.arange(0, n, step)
    if idx[-1] != n - 1:
        idx = np.r_[idx, n - 1]
    return idx


def _auv_triangle(x: float, y: float, psi: float, size: float) -> np.ndarray:
    c, s = np.cos(psi), np.sin(psi)
    pts = np.array([[1.0, 0.0], [-0.6, 0.5], [-0.6, -0.5]]) * size
    return np.c_[x + pts[:, 0] * c - pts[:, 1] * s, y + pts[:, 0] * s + pts[:, 1] * c]


#: Half-width (m) of the encounter panel at least, and in multiples of the largest safety radius.
ZOOM_MIN_HALF_M = 6.0
ZOOM_RADII = 6.0


def _zoom_half(ep: Episode, radii: list[float], span_half: float) -> float:
    """Half-width of the encounter panel: room for the largest safety circle and SCD risk
    circle several times over, never wider than the overview."""
    risk = [
        float(np.max(np.atleast_1d(i["risk_radius"])))
        for i in ep.infos
        if isinstance(i, dict) and "risk_radius" in i and np.size(i["risk_radius"])
    ]
    need = max([ZOOM_MIN_HALF_M, ZOOM_RADII * max(radii, default=1.0), 1.5 * max(risk, default=0)])
    finite = need if np.isfinite(need) else ZOOM_MIN_HALF_M
    return float(min(finite, span_half))


def _encounter_centre(r: dict[str, np.ndarray], M: int) -> tuple[float, float]:
    """Midpoint of the AUV and the obstacle at their closest approach (the AUV's position at
    the end of the episode when there is no obstacle)."""
    best, at = np.inf, (float(r["auv_x"][-1]), float(r["auv_y"][-1]))
    for i in range(M):
        d = np.hypot(r["auv_x"] - r[f"obs{i}_x"], r["auv_y"] - r[f"obs{i}_y"])
        d = np.where(np.isfinite(d), d, np.inf)
        k = int(np.argmin(d))
        if d[k] < best:
            best = float(d[k])
            at = (
                float((r["auv_x"][k] + r[f"obs{i}_x"][k]) / 2),
                float((r["auv_y"][k] + r[f"obs{i}_y"][k]) / 2),
            )
    return at


def episode_animation(
    ep: Episode, recorder: PredictionRecorder, *, fps: int = 10, max_frames: int = MAX_FRAMES
) -> Any:
    """The episode as a :class:`matplotlib.animation.FuncAnimation` (not shown by pyplot).

    Two panels: the whole episode (every path, the AUV's wake so far) and the encounter, a
    window around the AUV's closest approach to an obstacle, zoomed so that the safety circles (radius ``r_i``), the SCD risk circles
    (``R_i``) and the predicted tracks (Eq. 16) can be read. The legend sits below the panels,
    outside the data.

    Parameters
    ----------
    ep : Episode
        The episode, simulated with ``recorder`` as its planner.
    recorder : PredictionRecorder
        The predictions recorded during that run (one per planner step).
    fps : int
        Frames per second (one frame per shown planner step).
    max_frames : int
        Longer episodes show every k-th step (the last step always).
    """
    from matplotlib.animation import FuncAnimation
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Polygon

    r = {k: np.asarray(v) for k, v in ep.rows.items()}
    n = len(r["t"])
    if len(recorder.obstacles) < min(n, len(ep.infos)):
        raise ValueError(
            f"episode_animation: {len(recorder.obstacles)} recorded predictions for {n} steps "
            "(run the episode with the recorder as its planner)"
        )
    n = min(n, len(recorder.obstacles))
    radii = [o.radius for o in ep.scenario.obstacles]
    M = len(radii)
    psi = np.radians(r["auv_heading_deg"])

    fig = Figure(figsize=(10.0, 5.6))
    FigureCanvasAgg(fig)
    ax_all = fig.add_subplot(1, 2, 1)
    ax_zoom = fig.add_subplot(1, 2, 2)
    xs = np.r_[r["auv_x"], r["target_x"]]
    ys = np.r_[r["auv_y"], r["target_y"]]
    span = max(np.ptp(xs), np.ptp(ys), 1.0)
    pad = max(5.0, 0.12 * span)
    cx, cy = (xs.min() + xs.max()) / 2, (ys.min() + ys.max()) / 2
    half = span / 2 + pad
    zhalf = _zoom_half(ep, radii, half)
    zx, zy = _encounter_centre(r, M)
    ax_all.set_xlim(cx - half, cx + half)
    ax_all.set_ylim(cy - half, cy + half)
    ax_all.set_title("whole episode", fontsize=10)
    ax_zoom.set_title(f"the encounter ({2 * zhalf:.0f} m wide)", fontsize=10)
    ax_zoom.set_xlim(zx - zhalf, zx + zhalf)
    ax_zoom.set_ylim(zy - zhalf, zy + zhalf)
    for ax in (ax_all, ax_zoom):
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x (m)", fontsize=9)
        ax.set_ylabel("y (m)", fontsize=9)
        ax.tick_params(labelsize=8)
        ax.grid(alpha=0.3)
        # Faint full paths: where everyone goes.
        ax.plot(r["auv_x"], r["auv_y"], "-", color="tab:blue", lw=0.6, alpha=0.25)
        ax.plot(r["target_x"], r["target_y"], "-", color="tab:green", lw=0.6, alpha=0.25)
        for i in range(M):
            ax.plot(r[f"obs{i}_x"], r[f"obs{i}_y"], "-", color="tab:red", lw=0.6, alpha=0.2)

    artists: list[dict[str, Any]] = []
    for ax, sz in ((ax_all, 0.025 * 2 * half), (ax_zoom, 0.05 * 2 * zhalf)):
        a: dict[str, Any] = {"ax": ax, "size": sz}
        (a["wake"],) = ax.plot([], [], "-", color="tab:blue", lw=1.6)
        a["auv"] = Polygon(_auv_triangle(0, 0, 0, 1.0), closed=True, color="tab:blue", zorder=5)
        ax.add_patch(a["auv"])
        (a["tgt"],) = ax.plot([], [], "o", color="tab:green", ms=7, zorder=4)
        (a["tgt_pred"],) = ax.plot([], [], ".--", color="tab:green", ms=4, lw=0.9, alpha=0.8)
        a["obs"], a["safe"], a["risk"], a["pred"] = [], [], [], []
        for i in range(M):
            (pt,) = ax.plot([], [], "o", color="tab:red", ms=5, zorder=4)
            c_safe = Circle((0, 0), radii[i], fill=False, color="tab:red", lw=1.2)
            c_risk = Circle((0, 0), radii[i], fill=False, color="grey", lw=1.0, ls="--")
            ax.add_patch(c_safe)
            ax.add_patch(c_risk)
            (pr,) = ax.plot([], [], ".-", color="tab:purple", ms=4, lw=1.0)
            a["obs"].append(pt)
            a["safe"].append(c_safe)
            a["risk"].append(c_risk)
            a["pred"].append(pr)
        artists.append(a)

    handles = [
        Line2D([], [], color="tab:blue", lw=1.6, label="AUV and its wake"),
        Line2D([], [], color="tab:green", marker="o", ls="", ms=7, label="target"),
        Line2D([], [], color="tab:red", marker="o", ls="", ms=5, label="obstacle"),
        Line2D([], [], color="tab:red", lw=1.2, label="safety radius r_i"),
        Line2D([], [], color="grey", ls="--", lw=1.0, label="SCD risk radius R_i (red: at risk)"),
        Line2D(
            [],
            [],
            color="tab:purple",
            marker=".",
            lw=1.0,
            label=f"predicted, {recorder.horizon} steps (Eq. 16)",
        ),
    ]
    fig.legend(
        handles=handles,
        loc="lower center",
        bbox_to_anchor=(0.5, 0.0),
        ncol=3,
        fontsize=9,
        frameon=False,
    )
    # A full-length placeholder, so that the layout leaves room for the title.
    title = fig.suptitle(f"{ep.scenario.id} / {ep.planner}: t = 0.0 s", fontsize=11)
    m = ep.metrics
    outcome = "success" if m.success else ("collision" if m.collision else "not captured")

    def draw(k: int) -> list[Any]:
        info = ep.infos[k] if k < len(ep.infos) else {}
        rr = np.atleast_1d(info["risk_radius"]) if "risk_radius" in info else None
        flags = np.atleast_1d(info["risk"]) if "risk" in info else np.zeros(M)
        x, y = float(r["auv_x"][k]), float(r["auv_y"][k])
        out: list[Any] = [title]
        for a in artists:
            a["wake"].set_data(r["auv_x"][: k + 1], r["auv_y"][: k + 1])
            a["auv"].set_xy(_auv_triangle(x, y, psi[k], a["size"]))
            a["tgt"].set_data([r["target_x"][k]], [r["target_y"][k]])
            tp = recorder.target[k]
            a["tgt_pred"].set_data(tp[:, 0], tp[:, 1])
            for i in range(M):
                ox, oy = r[f"obs{i}_x"][k], r[f"obs{i}_y"][k]
                a["obs"][i].set_data([ox], [oy])
                a["safe"][i].center = (ox, oy)
                a["risk"][i].center = (ox, oy)
                a["risk"][i].set_visible(rr is not None)
                if rr is not None:
                    a["risk"][i].set_radius(float(rr[i]))
                    a["risk"][i].set_edgecolor("tab:red" if flags[i] > 0 else "grey")
                pp = recorder.obstacles[k][i]
                a["pred"][i].set_data(pp[:, 0], pp[:, 1])
            out += [a["wake"], a["auv"], a["tgt"], a["tgt_pred"]]
            out += [*a["obs"], *a["safe"], *a["risk"], *a["pred"]]
        end = f"  {outcome}" if k == n - 1 else ""
        title.set_text(f"{ep.scenario.id} / {ep.planner}: t = {r['t'][k]:.1f} s{end}")
        return out

    frames = _frames(n, max_frames)
    # Hold the last frame for a second so the outcome can be read.
    frames = np.r_[frames, np.full(fps, frames[-1])]
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.2, top=0.88, wspace=0.22)
    return FuncAnimation(fig, draw, frames=[int(k) for k in frames], blit=False, repeat=False)


def _ffmpeg_reason(exc: BaseException) -> str:
    """The last informative line ffmpeg printed (matplotlib raises CalledProcessError with
    ffmpeg's stderr as ``stderr``/``output``), else the exception's own first line."""
    for attr in ("stderr", "output"):
        text = getattr(exc, attr, None)
        if isinstance(text, bytes):
            text = text.decode("utf-8", "replace")
        if text:
            lines = [ln.strip() for ln in str(text).splitlines() if ln.strip()]
            if lines:
                return lines[-1]
    first = str(exc).strip().splitlines()
    return first[0] if first else type(exc).__name__


def write_animation(
    ep: Episode,
    recorder: PredictionRecorder,
    path: str | Path,
    *,
    fps: int = 10,
    dpi: int = 80,
    progress: Any = None,
) -> Path:
    """Render :func:`episode_animation` to ``path`` (``.gif`` or ``.mp4``), atomically.

    The frames go to a temporary file created exclusively (``mkstemp``: ``O_EXCL``, a name no
    other user can predict, no symlink followed) in ``path``'s directory, which replaces
    ``path`` when complete and is removed on every other exit. A failing ffmpeg is an
    ``OSError`` naming ``path`` and ffmpeg's last line; a full disk names ``path``.

    ``progress``: an :class:`AnimationProgress` (told the frame count, then each frame), or
    None.
    """
    import logging
    import subprocess
    import tempfile

    from matplotlib.animation import FFMpegWriter, PillowWriter

    from toolkit.fileio import with_path

    p = check_animation_path(path)
    anim = episode_animation(ep, recorder, fps=fps)
    writer: Any = (
        PillowWriter(fps=fps)
        if p.suffix.lower() == ".gif"
        else FFMpegWriter(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])
    )
    parent = p.parent if str(p.parent) else Path(".")
    fd, name = tempfile.mkstemp(prefix=f".{p.stem}.", suffix=f".tmp{p.suffix}", dir=parent)
    tmp = Path(name)
    try:
        os.close(fd)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        cb = None
        if progress is not None:
            progress.rendering()
            cb = lambda i, total: progress.frame(i + 1, total)  # noqa: E731
        # matplotlib logs ffmpeg's whole stderr as a warning; its last line is in the error.
        log = logging.getLogger("matplotlib.animation")
        level = log.level
        log.setLevel(logging.ERROR)
        try:
            anim.save(str(tmp), writer=writer, dpi=dpi, progress_callback=cb)
        except (subprocess.CalledProcessError, BrokenPipeError) as exc:
            raise OSError(5, f"ffmpeg failed: {_ffmpeg_reason(exc)}", str(p)) from None
        except OSError as exc:
            raise with_path(exc, p) from None
        finally:
            log.setLevel(level)
        try:
            with open(tmp, "rb") as fh:
                os.fsync(fh.fileno())
            os.replace(tmp, p)
        except OSError as exc:
            raise with_path(exc, p) from None
    finally:
        tmp.unlink(missing_ok=True)
    return p

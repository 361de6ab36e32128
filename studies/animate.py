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
    (which needs ffmpeg on ``PATH``), in an existing directory. Raises ConfigError."""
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
    return p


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


def episode_animation(
    ep: Episode, recorder: PredictionRecorder, *, fps: int = 10, max_frames: int = MAX_FRAMES
) -> Any:
    """The episode as a :class:`matplotlib.animation.FuncAnimation` (not shown by pyplot).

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

    fig = Figure(figsize=(4.8, 4.8))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    xs = np.r_[r["auv_x"], r["target_x"]]
    ys = np.r_[r["auv_y"], r["target_y"]]
    span = max(np.ptp(xs), np.ptp(ys), 1.0)
    pad = max(5.0, 0.12 * span)
    cx, cy = (xs.min() + xs.max()) / 2, (ys.min() + ys.max()) / 2
    half = span / 2 + pad
    ax.set_xlim(cx - half, cx + half)
    ax.set_ylim(cy - half, cy + half)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m)", fontsize=8)
    ax.set_ylabel("y (m)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.3)

    # Faint full paths: where everyone goes.
    ax.plot(r["auv_x"], r["auv_y"], "-", color="tab:blue", lw=0.6, alpha=0.25)
    ax.plot(r["target_x"], r["target_y"], "-", color="tab:green", lw=0.6, alpha=0.25)
    for i in range(M):
        ax.plot(r[f"obs{i}_x"], r[f"obs{i}_y"], "-", color="tab:red", lw=0.6, alpha=0.2)

    (wake,) = ax.plot([], [], "-", color="tab:blue", lw=1.4, label="AUV")
    auv = Polygon(_auv_triangle(0, 0, 0, 1.0), closed=True, color="tab:blue", zorder=5)
    ax.add_patch(auv)
    (tgt,) = ax.plot([], [], "o", color="tab:green", ms=6, label="target", zorder=4)
    (tgt_pred,) = ax.plot([], [], ".--", color="tab:green", ms=3, lw=0.8, alpha=0.8)
    obs_pts, safety, risk, preds = [], [], [], []
    for i in range(M):
        (pt,) = ax.plot(
            [], [], "o", color="tab:red", ms=4, label="obstacle" if i == 0 else None, zorder=4
        )
        c_safe = Circle((0, 0), radii[i], fill=False, color="tab:red", lw=1.0)
        c_risk = Circle((0, 0), radii[i], fill=False, color="grey", lw=0.9, ls="--")
        ax.add_patch(c_safe)
        ax.add_patch(c_risk)
        (pr,) = ax.plot(
            [],
            [],
            ".-",
            color="tab:purple",
            ms=3,
            lw=0.9,
            label=f"predicted, {recorder.horizon} steps" if i == 0 else None,
        )
        obs_pts.append(pt)
        safety.append(c_safe)
        risk.append(c_risk)
        preds.append(pr)
    ax.plot([], [], "--", color="grey", lw=0.9, label="risk radius (SCD)")
    ax.legend(fontsize=6, loc="upper left", framealpha=0.8)
    # A full-length placeholder, so that tight_layout leaves room for the title.
    title = ax.set_title(f"{ep.scenario.id} / {ep.planner}: t = 0.0 s", fontsize=8)
    size = 0.025 * 2 * half
    m = ep.metrics
    outcome = "success" if m.success else ("collision" if m.collision else "not captured")

    def draw(k: int) -> list[Any]:
        wake.set_data(r["auv_x"][: k + 1], r["auv_y"][: k + 1])
        auv.set_xy(_auv_triangle(r["auv_x"][k], r["auv_y"][k], psi[k], size))
        tgt.set_data([r["target_x"][k]], [r["target_y"][k]])
        tp = recorder.target[k]
        tgt_pred.set_data(tp[:, 0], tp[:, 1])
        info = ep.infos[k] if k < len(ep.infos) else {}
        rr = np.atleast_1d(info["risk_radius"]) if "risk_radius" in info else None
        flags = np.atleast_1d(info["risk"]) if "risk" in info else np.zeros(M)
        for i in range(M):
            ox, oy = r[f"obs{i}_x"][k], r[f"obs{i}_y"][k]
            obs_pts[i].set_data([ox], [oy])
            safety[i].center = (ox, oy)
            risk[i].center = (ox, oy)
            risk[i].set_visible(rr is not None)
            if rr is not None:
                risk[i].set_radius(float(rr[i]))
                risk[i].set_edgecolor("tab:red" if flags[i] > 0 else "grey")
            pp = recorder.obstacles[k][i]
            preds[i].set_data(pp[:, 0], pp[:, 1])
        end = f"  {outcome}" if k == n - 1 else ""
        title.set_text(f"{ep.scenario.id} / {ep.planner}: t = {r['t'][k]:.1f} s{end}")
        return [wake, auv, tgt, tgt_pred, *obs_pts, *safety, *risk, *preds, title]

    frames = _frames(n, max_frames)
    # Hold the last frame for a second so the outcome can be read.
    frames = np.r_[frames, np.full(fps, frames[-1])]
    fig.tight_layout()
    return FuncAnimation(fig, draw, frames=[int(k) for k in frames], blit=False, repeat=False)


def write_animation(
    ep: Episode, recorder: PredictionRecorder, path: str | Path, *, fps: int = 10, dpi: int = 72
) -> Path:
    """Render :func:`episode_animation` to ``path`` (``.gif`` or ``.mp4``), atomically."""
    from matplotlib.animation import FFMpegWriter, PillowWriter

    p = check_animation_path(path)
    anim = episode_animation(ep, recorder, fps=fps)
    writer: Any = (
        PillowWriter(fps=fps)
        if p.suffix.lower() == ".gif"
        else FFMpegWriter(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])
    )
    tmp = p.with_name(f".{p.stem}.{os.getpid()}.tmp{p.suffix}")
    try:
        anim.save(str(tmp), writer=writer, dpi=dpi)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, p)
    finally:
        tmp.unlink(missing_ok=True)
    return p

"""Figures of episodes, in the style of the paper's Figs. 10 and 13-15.

:func:`episode_figure` (one episode, Figs. 10 and 13):

* the whole run: AUV, target and obstacle paths with direction arrows, the start, and the
  outcome where it happens: a gold star at the capture point of a success, a red cross at the
  collision point of a collision (and no star), a hollow marker at the end of a run that did
  not capture;
* the encounter, zoomed: the AUV and the nearest obstacle around their closest approach, the
  obstacle's safety circle and the AUV's position at the same few times, each circle labelled
  with its time; for a potential-field planner that reached Section 4.1's local minimum
  (metric ``local_minimum_s``), a black diamond where the AUV was then (and a dashed line at
  that time in the time series);
* time series over the whole run: speed and course (Fig. 14), and, when the planner recorded
  them, the repulsion gains (Fig. 13d, with the steps SCD flagged shaded) and the risk radii
  (Fig. 15c).

:func:`comparison_figure` puts several episodes side by side (Fig. 14: TAPF and SCD-SAPF in
scenario 4; Fig. 15: scenario 5 without and with noise): one zoomed encounter per episode and
their speed, course and risk radius over time on shared axes.

Rendering is deterministic: the same episode gives the same PNG bytes.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from toolkit.simulation import Episode

#: Planner-info keys that get a time-series panel: key -> axis label.
PANELS = {
    "gains": "repulsion gain $k_i$",
    "risk_radius": "risk radius $R_i$ (m)",
}
#: Sub-points per step used to place a collision between two recorded samples.
_COLLISION_SUBPOINTS = 20
#: Colours of the episodes of a comparison figure.
_EPISODE_COLOURS = ("tab:blue", "tab:orange", "tab:purple", "tab:brown")


def _arrows(ax: Any, x: np.ndarray, y: np.ndarray, color: str, every: int) -> None:
    if len(x) < 2:
        return
    idx = np.arange(0, len(x) - 1, max(every, 1))
    dx, dy = x[idx + 1] - x[idx], y[idx + 1] - y[idx]
    ax.quiver(
        x[idx],
        y[idx],
        dx,
        dy,
        color=color,
        angles="xy",
        scale_units="xy",
        scale=1,
        width=0.004,
        headwidth=5,
        alpha=0.9,
    )


def _series(ep: Episode, key: str) -> np.ndarray | None:
    """Per-step values of an info key, shape (steps, n), NaN where absent."""
    vals = [np.atleast_1d(np.asarray(i[key], dtype=float)) if key in i else None for i in ep.infos]
    width = max((v.size for v in vals if v is not None), default=0)
    if width == 0:
        return None
    out = np.full((len(vals), width), np.nan)
    for s, v in enumerate(vals):
        if v is not None:
            out[s, : v.size] = v
    return out


@dataclass(frozen=True)
class _Encounter:
    """Where an episode's story happens.

    ``step``: the recorded step of the closest approach (or of the collision); ``obstacle``:
    its index; ``window``: the recorded steps of the zoomed panel; ``collision``: the collision
    point ``(t, x, y)`` or ``None``.
    """

    step: int
    obstacle: int
    window: np.ndarray
    collision: tuple[float, float, float] | None


def _rows(ep: Episode) -> dict[str, np.ndarray]:
    return {k: np.asarray(v, dtype=float) for k, v in ep.rows.items()}


def _clearances(ep: Episode, r: dict[str, np.ndarray]) -> np.ndarray:
    """Centre distance minus safety radius per recorded step and obstacle, shape (n, M)."""
    cols = [
        np.hypot(r[f"obs{i}_x"] - r["auv_x"], r[f"obs{i}_y"] - r["auv_y"]) - o.radius
        for i, o in enumerate(ep.scenario.obstacles)
    ]
    return np.stack(cols, axis=1) if cols else np.zeros((len(r["t"]), 0))


def _collision_point(ep: Episode, r: dict[str, np.ndarray]) -> tuple[float, float, float] | None:
    """First point, on the recorded paths linearly interpolated, inside a safety circle.

    The simulator checks collisions on its own sub-samples; between two recorded steps the
    interpolation can miss a graze that the simulator saw, so a collided episode whose
    interpolated paths never enter a circle is marked at its point of least clearance.
    """
    if not ep.metrics.collision:
        return None
    n = len(r["t"])
    u = np.linspace(0.0, 1.0, _COLLISION_SUBPOINTS, endpoint=False)
    best: tuple[float, float, float, float] | None = None  # clearance, t, x, y
    for s in range(max(n - 1, 1)):
        e = min(s + 1, n - 1)

        def lerp(key: str, s: int = s, e: int = e) -> np.ndarray:
            return r[key][s] + u * (r[key][e] - r[key][s])

        ax_, ay_, t_ = lerp("auv_x"), lerp("auv_y"), lerp("t")
        for i, o in enumerate(ep.scenario.obstacles):
            c = np.hypot(lerp(f"obs{i}_x") - ax_, lerp(f"obs{i}_y") - ay_) - o.radius
            k = int(np.argmin(c))
            inside = np.flatnonzero(c < 0.0)
            if inside.size:
                k = int(inside[0])
                return float(t_[k]), float(ax_[k]), float(ay_[k])
            if best is None or c[k] < best[0]:
                best = (float(c[k]), float(t_[k]), float(ax_[k]), float(ay_[k]))
    return None if best is None else best[1:]


def _encounter(ep: Episode, r: dict[str, np.ndarray]) -> _Encounter | None:
    clear = _clearances(ep, r)
    if clear.shape[1] == 0:
        return None
    n = clear.shape[0]
    collision = _collision_point(ep, r)
    if collision is not None:
        step = int(np.clip(np.searchsorted(r["t"], collision[0]), 0, n - 1))
        obstacle = int(np.argmin(clear[step]))
    else:
        step, obstacle = (int(v) for v in np.unravel_index(np.argmin(clear), clear.shape))
    # The window: the steps around the closest approach while that obstacle is within
    # 6 m of the AUV's safety circle, at least 4 s before and 2 s after.
    dt = float(ep.scenario.dt)
    near = clear[:, obstacle] < 6.0
    lo = step
    while lo > 0 and near[lo - 1]:
        lo -= 1
    hi = step
    while hi < n - 1 and near[hi + 1]:
        hi += 1
    lo = min(lo, max(step - round(4.0 / dt), 0))
    hi = max(hi, min(step + round(2.0 / dt), n - 1))
    # Keep the zoom an encounter: at most 12 s before and 8 s after.
    lo = max(lo, step - round(12.0 / dt))
    hi = min(hi, step + round(8.0 / dt))
    return _Encounter(step, obstacle, np.arange(lo, hi + 1), collision)


def _local_minimum_point(
    ep: Episode, r: dict[str, np.ndarray]
) -> tuple[float, float, float] | None:
    """``(t, x, y)`` of the AUV at the force balance (``local_minimum_s``, located between two
    recorded steps): its recorded positions interpolated linearly; ``None`` if never reached."""
    t_lm = ep.metrics.local_minimum_s
    if t_lm is None or len(r["t"]) == 0:
        return None
    t = r["t"]
    return (
        float(t_lm),
        float(np.interp(t_lm, t, r["auv_x"])),
        float(np.interp(t_lm, t, r["auv_y"])),
    )


def _outcome(ep: Episode, enc: _Encounter | None = None) -> str:
    m = ep.metrics
    tt = m.tracking_time_s
    if m.collision:
        at = f" at {enc.collision[0]:.1f} s" if enc is not None and enc.collision else ""
        lm = m.local_minimum_s
        bal = f", after the force balance at {lm:.1f} s" if lm is not None else ""
        return f"collision{at}{bal}" + (f" (captured at {tt:.1f} s)" if tt is not None else "")
    if m.success:
        return f"success, tracking time {tt:.1f} s"
    return f"not captured in {m.final_time_s:.0f} s"


def _mark_outcome(ax: Any, ep: Episode, r: dict[str, np.ndarray], enc: _Encounter | None) -> None:
    m = ep.metrics
    if enc is not None and enc.collision is not None:
        _, cx, cy = enc.collision
        ax.plot(cx, cy, "X", color="red", mec="k", ms=12, zorder=6, label="collision")
    elif m.success:
        ax.plot(
            r["auv_x"][-1], r["auv_y"][-1], "*", color="gold", mec="k", ms=14, zorder=6,
            label="capture",
        )  # fmt: skip
    else:
        ax.plot(
            r["auv_x"][-1], r["auv_y"][-1], "o", mfc="none", mec="k", ms=9, zorder=6,
            label="end (not captured)",
        )  # fmt: skip


def _frame(ax: Any, xs: np.ndarray, ys: np.ndarray, pad: float, min_span: float) -> None:
    """Axis limits around the points, at least ``min_span`` wide and tall, equal aspect."""
    cx, cy = (xs.min() + xs.max()) / 2, (ys.min() + ys.max()) / 2
    hx = max(np.ptp(xs) / 2 + pad, min_span / 2)
    hy = max(np.ptp(ys) / 2 + pad, min_span / 2)
    ax.set_xlim(cx - hx, cx + hx)
    ax.set_ylim(cy - hy, cy + hy)
    ax.set_aspect("equal", adjustable="box")


def _overview(ax: Any, ep: Episode, r: dict[str, np.ndarray], enc: _Encounter | None) -> None:
    from matplotlib.patches import Circle

    n = len(r["t"])
    every = max(n // 12, 1)
    ax.plot(r["auv_x"], r["auv_y"], "-", color="tab:blue", lw=1.6, label="AUV")
    _arrows(ax, r["auv_x"], r["auv_y"], "tab:blue", every)
    ax.plot(r["target_x"], r["target_y"], "-", color="tab:green", lw=1.2, label="target")
    _arrows(ax, r["target_x"], r["target_y"], "tab:green", every)
    for i, o in enumerate(ep.scenario.obstacles):
        ox, oy = r[f"obs{i}_x"], r[f"obs{i}_y"]
        ax.plot(ox, oy, "-", color="tab:red", lw=1.0, label="obstacle" if i == 0 else None)
        _arrows(ax, ox, oy, "tab:red", every)
        if enc is not None and i == enc.obstacle:
            s = enc.step
            ax.add_patch(Circle((ox[s], oy[s]), o.radius, fill=False, color="tab:red", lw=0.9))
            ax.plot([r["auv_x"][s]], [r["auv_y"][s]], ".", color="tab:blue", ms=5)
            ax.annotate(
                f"{r['t'][s]:.1f} s", (ox[s], oy[s]), xytext=(4, 4),
                textcoords="offset points", fontsize=7, color="tab:red",
            )  # fmt: skip
    ax.plot(r["auv_x"][0], r["auv_y"][0], "s", color="k", ms=6, label="start")
    _mark_outcome(ax, ep, r, enc)
    # Frame the AUV and target paths; obstacles that leave the area are clipped.
    xs = np.r_[r["auv_x"], r["target_x"]]
    ys = np.r_[r["auv_y"], r["target_y"]]
    _frame(ax, xs, ys, pad=max(3.0, 0.08 * max(np.ptp(xs), np.ptp(ys))), min_span=10.0)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("whole run", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")


def _zoom(
    ax: Any,
    ep: Episode,
    r: dict[str, np.ndarray],
    enc: _Encounter,
    *,
    colour: str = "tab:blue",
    title: str = "encounter",
    legend: bool = True,
) -> None:
    """The encounter: paths in the window, circles and AUV positions at labelled times."""
    import matplotlib as mpl
    from matplotlib.patches import Circle

    w = enc.window
    i = enc.obstacle
    rad = ep.scenario.obstacles[i].radius
    ax.plot(r["auv_x"][w], r["auv_y"][w], "-", color=colour, lw=1.6, label="AUV")
    for j, _ in enumerate(ep.scenario.obstacles):
        ax.plot(
            r[f"obs{j}_x"][w], r[f"obs{j}_y"][w], "-", color="tab:red", lw=1.0,
            label="obstacle" if j == 0 else None,
        )  # fmt: skip
        if f"obs{j}_est_x" in r and ep.scenario.sensor.noise_std > 0:
            ax.plot(
                r[f"obs{j}_meas_x"][w], r[f"obs{j}_meas_y"][w], ".", color="tab:red", ms=2,
                alpha=0.4, label="measured" if j == 0 else None,
            )  # fmt: skip
    ax.plot(r["target_x"][w], r["target_y"][w], "-", color="tab:green", lw=1.0, label="target")
    # Five times across the window, the closest approach (or collision) among them.
    snaps = np.unique(np.r_[np.linspace(w[0], w[-1], 5).round().astype(int), enc.step])
    cmap = mpl.colormaps["viridis"]
    # Time labels beside the circles, alternating sides across the obstacle's motion so that
    # labels of overlapping circles do not overlap.
    ox_w, oy_w = r[f"obs{i}_x"][w], r[f"obs{i}_y"][w]
    mx, my = ox_w[-1] - ox_w[0], oy_w[-1] - oy_w[0]
    norm = math.hypot(mx, my)
    nx, ny = (-my / norm, mx / norm) if norm > 1e-9 else (0.0, 1.0)
    for k, s in enumerate(snaps):
        c = cmap(k / max(len(snaps) - 1, 1) * 0.85)
        ox, oy = r[f"obs{i}_x"][s], r[f"obs{i}_y"][s]
        lw = 1.6 if s == enc.step else 0.9
        ax.add_patch(Circle((ox, oy), rad, fill=False, color=c, lw=lw))
        ax.plot([r["auv_x"][s]], [r["auv_y"][s]], "o", color=c, ms=5, mec="k", mew=0.4)
        side = 1.0 if k % 2 == 0 else -1.0
        lx, ly = ox + side * nx * rad * 1.05, oy + side * ny * rad * 1.05
        ax.annotate(
            f"{r['t'][s]:.1f} s", (lx, ly), fontsize=7, color=c,
            ha="left" if side * nx > 0.3 else ("right" if side * nx < -0.3 else "center"),
            va="bottom" if side * ny > 0.3 else ("top" if side * ny < -0.3 else "center"),
        )  # fmt: skip
    if enc.collision is not None:
        _mark_outcome(ax, ep, r, enc)
    lm = _local_minimum_point(ep, r)
    if lm is not None and r["t"][w[0]] <= lm[0] <= r["t"][w[-1]]:
        ax.plot(
            lm[1], lm[2], "D", color="k", mfc="none", mew=1.4, ms=9, zorder=7,
            label=f"force balance ({lm[0]:.2f} s)",
        )  # fmt: skip
    xs = np.r_[r["auv_x"][w], r[f"obs{i}_x"][w]]
    ys = np.r_[r["auv_y"][w], r[f"obs{i}_y"][w]]
    _frame(ax, xs, ys, pad=rad + 1.0, min_span=8.0)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    t0, t1 = r["t"][w[0]], r["t"][w[-1]]
    ax.set_title(f"{title}, {t0:.1f}-{t1:.1f} s (circles: obstacle {i + 1})", fontsize=9)
    ax.grid(alpha=0.3)
    if legend:
        ax.legend(fontsize=7, loc="best")


def _course_deg(r: dict[str, np.ndarray]) -> np.ndarray:
    """Heading in degrees, unwrapped so that a turn through +-180 deg is not a jump."""
    return np.rad2deg(np.unwrap(np.deg2rad(r["auv_heading_deg"])))


def _time_panels(ep: Episode) -> list[tuple[str, str, np.ndarray]]:
    """``(key, label, values (steps, n))`` of the info panels this episode has."""
    out = []
    risk = _series(ep, "risk")
    for key, label in PANELS.items():
        s = _series(ep, key)
        if s is None or not np.isfinite(s).any():
            continue
        if key == "gains" and risk is not None:
            # A gain acts only on an obstacle SCD flags: inert values are drawn as 0.
            s = np.where(risk[:, : s.shape[1]] > 0, s, 0.0)
        out.append((key, label, s))
    return out


def _shade_risk(ax: Any, ep: Episode, t: np.ndarray) -> None:
    """Shade the steps at which SCD flagged any obstacle."""
    risk = _series(ep, "risk")
    if risk is None:
        return
    flagged = np.nan_to_num(risk).max(axis=1) > 0
    dt = float(ep.scenario.dt)
    edges = np.diff(np.r_[0, flagged.astype(int), 0])
    for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
        ax.axvspan(t[a], t[b - 1] + dt, color="tab:orange", alpha=0.15, lw=0)


def png_bytes(fig: Any, *, dpi: int = 110) -> bytes:
    """A figure as PNG bytes (no software or time stamp in the file: reruns give equal bytes)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    return buf.getvalue()


def _new_figure(figsize: tuple[float, float]) -> Any:
    # A bare Figure, never registered with pyplot: no global state, nothing to close.
    from matplotlib.figure import Figure

    return Figure(figsize=figsize)


def episode_png(ep: Episode, *, label: str | None = None, dpi: int = 110) -> bytes:
    """:func:`episode_figure` rendered to PNG bytes."""
    return png_bytes(episode_figure(ep, label=label), dpi=dpi)


def comparison_png(episodes: Sequence[tuple[str, Episode]], *, title: str, dpi: int = 110) -> bytes:
    """:func:`comparison_figure` rendered to PNG bytes."""
    return png_bytes(comparison_figure(episodes, title=title), dpi=dpi)


def episode_figure(ep: Episode, *, label: str | None = None) -> Any:
    """One episode (module docstring) as a :class:`matplotlib.figure.Figure`.

    Parameters
    ----------
    ep : Episode
        The episode.
    label : str, optional
        What ran, for the title (e.g. ``"TAPF, k_rep = 10"``); default the planner name.
    """
    r = _rows(ep)
    enc = _encounter(ep, r)
    panels = _time_panels(ep)
    n_right = 2 + len(panels)
    fig = _new_figure((13.0, max(6.0, 1.75 * n_right)))
    gs = fig.add_gridspec(n_right, 3, width_ratios=[1.0, 1.15, 1.25])
    _overview(fig.add_subplot(gs[:, 0]), ep, r, enc)
    if enc is not None:
        _zoom(fig.add_subplot(gs[:, 1]), ep, r, enc)
    t = r["t"]
    axes = []
    ax = fig.add_subplot(gs[0, 2])
    ax.plot(t, r["auv_speed"], color="tab:blue", lw=1.2, label="speed")
    ax.plot(t, r["cmd_speed"], color="tab:blue", lw=0.8, ls="--", alpha=0.7, label="commanded")
    ax.set_ylabel("speed (m/s)", fontsize=8)
    ax.legend(fontsize=7, loc="best")
    axes.append(ax)
    ax = fig.add_subplot(gs[1, 2], sharex=axes[0])
    ax.plot(t, _course_deg(r), color="tab:blue", lw=1.2)
    ax.set_ylabel("course (deg)", fontsize=8)
    axes.append(ax)
    for p, (_key, plabel, s) in enumerate(panels):
        ax = fig.add_subplot(gs[2 + p, 2], sharex=axes[0])
        for j in range(s.shape[1]):
            ax.plot(t[: len(s)], s[:, j], lw=1.2, label=f"obstacle {j + 1}")
        ax.set_ylabel(plabel, fontsize=8)
        if s.shape[1] > 1:
            ax.legend(fontsize=7, loc="best")
        axes.append(ax)
    for ax in axes:
        _shade_risk(ax, ep, t)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
        ax.set_xlim(t[0], t[-1] if t[-1] > t[0] else t[0] + 1.0)
        if enc is not None and enc.collision is not None:
            ax.axvline(enc.collision[0], color="red", lw=0.8, ls=":")
        if ep.metrics.local_minimum_s is not None:
            ax.axvline(ep.metrics.local_minimum_s, color="k", lw=0.8, ls="--")
    axes[-1].set_xlabel("t (s)")
    has_risk = _series(ep, "risk") is not None
    axes[0].set_title(
        "over the whole run" + (" (shaded: SCD flags a risk)" if has_risk else ""), fontsize=9
    )
    who = label or ep.planner
    fig.suptitle(f"{ep.scenario.id} / {who}: {_outcome(ep, enc)}", fontsize=11)
    fig.tight_layout()
    return fig


def comparison_figure(episodes: Sequence[tuple[str, Episode]], *, title: str) -> Any:
    """Several episodes side by side (Fig. 14, Fig. 15) as a :class:`matplotlib.figure.Figure`.

    Parameters
    ----------
    episodes : sequence of (label, Episode)
        One to four episodes; each label names its run (e.g. ``"SCD-SAPF, noisy (seed 0)"``).
    title : str
        Figure title.
    """
    if not 1 <= len(episodes) <= len(_EPISODE_COLOURS):
        raise ValueError(
            f"comparison_figure: episodes must hold 1-{len(_EPISODE_COLOURS)} episodes, "
            f"got {len(episodes)}"
        )
    data = []
    for label, ep in episodes:
        r = _rows(ep)
        data.append((label, ep, r, _encounter(ep, r)))
    series: list[tuple[str, Any]] = [
        ("speed (m/s)", lambda ep, r: r["auv_speed"]),
        ("course (deg)", lambda ep, r: _course_deg(r)),
    ]
    if any(_series(ep, "risk_radius") is not None for _, ep, _, _ in data):
        series.append(("risk radius $R_1$ (m)", lambda ep, r: _first_column(ep, "risk_radius")))
    k = len(data)
    fig = _new_figure((max(4.6 * k, 9.0), 8.0))
    gs = fig.add_gridspec(2, max(k, len(series)), height_ratios=[1.6, 1.0])
    top = gs[0, :].subgridspec(1, k)
    for c, (label, ep, r, enc) in enumerate(data):
        ax = fig.add_subplot(top[0, c])
        colour = _EPISODE_COLOURS[c]
        if enc is None:
            _overview(ax, ep, r, enc)
        else:
            _zoom(ax, ep, r, enc, colour=colour, title=label, legend=c == 0)
        ax.set_title(f"{label}: {_outcome(ep, enc)}", fontsize=9, color=colour)
    bottom = gs[1, :].subgridspec(1, len(series))
    for c, (ylabel, fn) in enumerate(series):
        ax = fig.add_subplot(bottom[0, c])
        for e, (label, ep, r, enc) in enumerate(data):
            y = fn(ep, r)
            if y is None:
                continue
            t = r["t"][: len(y)]
            ax.plot(t, y, color=_EPISODE_COLOURS[e], lw=1.2, label=label)
            if enc is not None and enc.collision is not None:
                ax.axvline(enc.collision[0], color=_EPISODE_COLOURS[e], lw=0.8, ls=":")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(ylabel, fontsize=8)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
        if c == 0:
            ax.legend(fontsize=7, loc="best")
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return fig


def _first_column(ep: Episode, key: str) -> np.ndarray | None:
    s = _series(ep, key)
    if s is None or not np.isfinite(s[:, 0]).any():
        return None
    return s[:, 0]


def encounter_window(ep: Episode) -> tuple[float, float] | None:
    """``(t0, t1)`` of the zoomed encounter panel, s (``None`` without obstacles)."""
    r = _rows(ep)
    enc = _encounter(ep, r)
    if enc is None:
        return None
    return float(r["t"][enc.window[0]]), float(r["t"][enc.window[-1]])


def collision_point(ep: Episode) -> tuple[float, float, float] | None:
    """``(t, x, y)`` where the collision marker goes (s, m, m); ``None`` without a collision."""
    p = _collision_point(ep, _rows(ep))
    return None if p is None or any(math.isnan(v) for v in p) else p

"""Figures of an episode, in the style of the paper's Figs. 10 and 13-15.

The path panel shows the AUV, target and obstacle paths with direction arrows, the obstacles'
safety circles at a few times, the start and the capture point. Extra panels appear when the
planner recorded them: repulsion gains over time (Fig. 13d) and risk radii over time
(Fig. 15c).
"""

from __future__ import annotations

import io
from typing import TYPE_CHECKING, Any

import numpy as np

from toolkit.simulation import Episode

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: Planner-info keys that get a time-series panel: key -> axis label.
PANELS = {
    "gains": "repulsion gain $k_i$ (flagged)",
    "risk_radius": "risk radius $R_i$ (m)",
}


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


def episode_figure(ep: Episode) -> Figure:
    """The episode figure: the path panel, plus gain and risk-radius panels when recorded.

    Returns a :class:`matplotlib.figure.Figure` that is not registered with ``pyplot`` (so
    it is never shown by ``plt.show()`` by accident nor kept alive by it): save it with
    ``fig.savefig("path.png")``, or let Jupyter display it. :func:`episode_png` renders it
    to PNG bytes.

    Parameters
    ----------
    ep : toolkit.simulation.Episode
        A simulated episode (``run_episode``).
    """
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    r = {k: np.asarray(v) for k, v in ep.rows.items()}
    panels = [(k, lbl, s) for k, lbl in PANELS.items() if (s := _series(ep, k)) is not None]
    risk = _series(ep, "risk")
    if risk is not None:
        # A gain only acts on an obstacle SCD flags; do not draw the others' (inert) values.
        panels = [
            (k, lbl, np.where(risk[:, : s.shape[1]] > 0, s, np.nan) if k == "gains" else s)
            for k, lbl, s in panels
        ]
    fig = Figure(figsize=(6.4 + 3.6 * bool(panels), 6.0))
    if panels:
        gs = fig.add_gridspec(len(panels), 2, width_ratios=[1.5, 1])
        ax = fig.add_subplot(gs[:, 0])
    else:
        ax = fig.add_subplot(1, 1, 1)
    n = len(r["t"])
    every = max(n // 12, 1)
    ax.plot(r["auv_x"], r["auv_y"], "-", color="tab:blue", lw=1.6, label="AUV")
    _arrows(ax, r["auv_x"], r["auv_y"], "tab:blue", every)
    ax.plot(r["target_x"], r["target_y"], "-", color="tab:green", lw=1.2, label="target")
    _arrows(ax, r["target_x"], r["target_y"], "tab:green", every)
    M = len(ep.scenario.obstacles)
    for i in range(M):
        ox, oy = r[f"obs{i}_x"], r[f"obs{i}_y"]
        # Safety circles at a few times, including the closest approach.
        closest = int(np.argmin(np.hypot(ox - r["auv_x"], oy - r["auv_y"])))
        snaps = np.unique(np.r_[np.linspace(0, n - 1, 3).astype(int), closest])
        ax.plot(ox, oy, "-", color="tab:red", lw=1.0, label="obstacle" if i == 0 else None)
        _arrows(ax, ox, oy, "tab:red", every)
        rad = ep.scenario.obstacles[i].radius
        for s in snaps:
            ax.add_patch(
                Circle((ox[s], oy[s]), rad, fill=False, color="tab:red", lw=0.8, alpha=0.6)
            )
            ax.plot([r["auv_x"][s]], [r["auv_y"][s]], ".", color="tab:blue", ms=4)
        if f"obs{i}_est_x" in r and ep.scenario.sensor.noise_std > 0:
            ax.plot(
                r[f"obs{i}_meas_x"],
                r[f"obs{i}_meas_y"],
                ".",
                color="tab:red",
                ms=2,
                alpha=0.4,
                label="measured" if i == 0 else None,
            )
    ax.plot(r["auv_x"][0], r["auv_y"][0], "s", color="k", ms=6, label="start")
    m = ep.metrics
    if m.captured:
        ax.plot(r["auv_x"][-1], r["auv_y"][-1], "*", color="gold", mec="k", ms=14, label="capture")
    # Frame the AUV and target paths; obstacles that leave the area are clipped.
    xs = np.r_[r["auv_x"], r["target_x"]]
    ys = np.r_[r["auv_y"], r["target_y"]]
    pad = max(5.0, 0.12 * max(np.ptp(xs), np.ptp(ys)))
    ax.set_xlim(xs.min() - pad, xs.max() + pad)
    ax.set_ylim(ys.min() - pad, ys.max() + pad)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    outcome = "success" if m.success else ("collision" if m.collision else "not captured")
    tt = f"{m.tracking_time_s:.1f} s" if m.tracking_time_s is not None else "-"
    ax.set_title(f"{ep.scenario.id} / {ep.planner}: {outcome}, tracking time {tt}", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    for p, (_key, label, s) in enumerate(panels):
        axp = fig.add_subplot(gs[p, 1])
        for j in range(s.shape[1]):
            axp.plot(r["t"][: len(s)], s[:, j], lw=1.2, label=f"obstacle {j + 1}")
        axp.set_ylabel(label, fontsize=9)
        axp.grid(alpha=0.3)
        axp.legend(fontsize=7)
        if p == len(panels) - 1:
            axp.set_xlabel("t (s)")
    fig.tight_layout()
    return fig


def episode_png(ep: Episode, *, dpi: int = 110) -> bytes:
    """:func:`episode_figure` rendered to PNG bytes (what ``auvoa run --out`` writes)."""
    buf = io.BytesIO()
    episode_figure(ep).savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()

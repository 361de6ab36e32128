"""Figures of the Section 4.2 study: Fig. 11 and Fig. 12 analogues, as PNG bytes."""

from __future__ import annotations

from typing import Any

import numpy as np

from studies.section42.study import (
    COLOURS,
    HORIZON,
    LABELS,
    ME_BAND,
    MODELS,
    MOTIONS,
    PROPOSED,
    RMSE_BAND,
    WARMUP_S,
    ErrorSeries,
)
from studies.stats import mean_ci

Cells = dict[tuple[str, str], dict[str, np.ndarray]]


def _png(fig: Any) -> bytes:
    """PNG bytes, quantised to a 128-colour palette: the noisy error traces would otherwise
    make ~0.6 MB files for the docs."""
    import io

    import matplotlib.pyplot as plt
    from PIL import Image  # matplotlib's own dependency

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    buf.seek(0)
    out = io.BytesIO()
    with Image.open(buf) as im:
        im.convert("RGB").quantize(colors=128, method=Image.Quantize.MEDIANCUT).save(
            out, format="PNG", optimize=True
        )
    return out.getvalue()


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figure_errors(study: dict[tuple[str, str], ErrorSeries], *, seed_index: int) -> bytes:
    """Fig. 11 analogue: one seed's 1-step prediction error over time, per motion and axis."""
    plt = _pyplot()
    lim = 2.0
    fig, axes = plt.subplots(len(MOTIONS), 2, figsize=(11, 2.6 * len(MOTIONS)), squeeze=False)
    for i, mid in enumerate(MOTIONS):
        for a, ax in enumerate(axes[i]):
            for model in MODELS:
                s = study[(mid, model)]
                ax.plot(
                    s.t,
                    s.errors[HORIZON][:, seed_index, a],
                    lw=0.6,
                    color=COLOURS[model],
                    label=LABELS[model],
                    alpha=0.9 if model in PROPOSED else 0.6,
                    zorder=3 if model in PROPOSED else 2,
                )
            ax.axvspan(0, WARMUP_S, color="0.85", zorder=0)
            ax.set_ylim(-lim, lim)
            ax.set_xlim(0, s.t[-1])
            ax.set_title(f"{mid}, {'xy'[a]}  (seed {s.seeds[seed_index]})", fontsize=9)
            ax.set_ylabel("error (m)", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
    return _finish_time_grid(
        fig, axes, f"{HORIZON}-step prediction error (clipped to ±{lim:g} m; grey: warm-up)"
    )


def figure_rms_time(study: dict[tuple[str, str], ErrorSeries]) -> bytes:
    """RMS over seeds of the 1-step error at each time, smoothed over 5 s."""
    plt = _pyplot()
    fig, axes = plt.subplots(len(MOTIONS), 2, figsize=(11, 2.6 * len(MOTIONS)), squeeze=False)
    for i, mid in enumerate(MOTIONS):
        for a, ax in enumerate(axes[i]):
            for model in MODELS:
                s = study[(mid, model)]
                ms = np.mean(s.errors[HORIZON][HORIZON:, :, a] ** 2, axis=1)
                w = max(round(5.0 / s.dt), 1)
                smooth = np.convolve(ms, np.ones(w) / w, mode="same")
                ax.semilogy(
                    s.t[HORIZON:],
                    np.sqrt(smooth),
                    lw=0.9,
                    color=COLOURS[model],
                    label=LABELS[model],
                    zorder=3 if model in PROPOSED else 2,
                )
            ax.axvspan(0, WARMUP_S, color="0.85", zorder=0)
            ax.set_xlim(0, s.t[-1])
            ax.set_ylim(0.1, 20)
            ax.set_title(f"{mid}, {'xy'[a]}  ({len(s.seeds)} seeds)", fontsize=9)
            ax.set_ylabel("RMS error (m)", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3, which="both")
    return _finish_time_grid(
        fig, axes, f"RMS over seeds of the {HORIZON}-step prediction error (5 s moving mean)"
    )


def figure_bars(cells: Cells) -> bytes:
    """Fig. 12 analogue: RMSE and ME per axis, model and motion, with 95 % intervals."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(11, 7))
    width = 0.8 / len(MODELS)
    x0 = np.arange(len(MOTIONS))
    for r, (key, band, lim) in enumerate(
        (("rmse", RMSE_BAND, (0, 2.0)), ("me", ME_BAND, (-0.4, 0.4)))
    ):
        for a in (0, 1):
            ax = axes[r, a]
            ax.axhspan(*band, color="tab:green", alpha=0.12, label="paper's band")
            for j, model in enumerate(MODELS):
                stats = [mean_ci(list(cells[(mid, model)][key][:, a])) for mid in MOTIONS]
                m = np.array([s[0] for s in stats])
                err = np.array([[s[0] - s[1] for s in stats], [s[2] - s[0] for s in stats]])
                xs = x0 + (j - (len(MODELS) - 1) / 2) * width
                ax.bar(xs, np.clip(m, *lim), width, color=COLOURS[model], label=LABELS[model])
                ax.errorbar(xs, np.clip(m, *lim), yerr=err, fmt="none", ecolor="k", lw=0.8)
                for xi, mi in zip(xs, m, strict=True):
                    if not lim[0] <= mi <= lim[1]:
                        ax.text(
                            xi,
                            np.clip(mi, *lim),
                            f"{mi:.2g}",
                            rotation=90,
                            fontsize=7,
                            ha="center",
                            va="top" if mi > 0 else "bottom",
                            bbox={"fc": "white", "ec": "none", "pad": 0.5},
                        )
            ax.set_ylim(*lim)
            ax.set_xticks(x0, MOTIONS)
            ax.set_title(f"{key.upper()} {'xy'[a]} (m)", fontsize=9)
            ax.grid(alpha=0.3, axis="y")
    axes[0, 0].legend(ncol=2, fontsize=7, loc="upper left")
    fig.suptitle(
        f"{HORIZON}-step prediction: mean over seeds, 95 % intervals (bars clipped, value shown)",
        fontsize=10,
    )
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.06, top=0.91, hspace=0.3, wspace=0.15)
    return _png(fig)


def _finish_time_grid(fig: Any, axes: Any, title: str) -> bytes:
    """Common finish of the per-motion time-series grids: axis labels, legend, title, PNG."""
    axes[-1, 0].set_xlabel("t (s)")
    axes[-1, 1].set_xlabel("t (s)")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(
        handles,
        labels,
        ncol=len(MODELS),
        fontsize=8,
        loc="upper center",
        bbox_to_anchor=(0.5, 0.965),
        frameon=False,
    )
    fig.suptitle(title, fontsize=10)
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.05, top=0.92, hspace=0.35, wspace=0.15)
    return _png(fig)

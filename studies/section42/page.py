"""The Section 4.2 reproduction page: verdicts, assumptions, parameter set, tables, figures."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from studies.atomic import write_bytes_atomic
from studies.section42.figures import figure_bars, figure_errors, figure_rms_time
from studies.section42.study import (
    COMPARED,
    CONTINUITY,
    HORIZON,
    HORIZON_N,
    LABELS,
    ME_BAND,
    MODELS,
    MOTIONS,
    PROPOSED,
    RMSE_BAND,
    SECTION42_TRACKER,
    WARMUP_S,
    Envelope,
    ErrorSeries,
    motion_setup,
    run_study,
    scores,
)
from studies.stats import fmt_ci, markdown_table, mean_ci
from toolkit.motion import Piecewise
from toolkit.tracking import TrackerConfig

__all__ = ["reproduce_page"]

#: Measurement noise stds (m) of the sensitivity table, beside the scenarios' own.
NOISES = (0.1, 1.0)
#: The piecewise motion states (Tables 6-7), the only ones the two readings differ in.
RESTART_MOTIONS = ("motion-2", "motion-3")

#: The rule of the fuzzy fields: chosen once on held-out motions (studies/section42/tune_fuzzy.py).
_HELDOUT = "tuned on held-out motions, not Tables 5-8 (Tracking)"
_PARAM_NOTES: dict[str, tuple[str, str]] = {
    "cv_sigma2": ("a_max² T (m²/s³)", "(A2) Q of CV; no value"),
    "ca_sigma2": ("(a_max/τ_m)² T (m²/s⁵)", "(A12); no value"),
    "singer_alpha": ("1/τ_m (1/s)", "α, 'the target maneuvering frequency'; no value"),
    "singer_sigma2": ("a_max²/3 (m²/s⁴)", "σ_a², 'the acceleration variance'; no value"),
    "agauss_alpha": ("1/τ_m", "Eq. 11 α; no value"),
    "agauss_b": (
        "the reading's `agauss_b` (readings page)",
        "Eq. 13: b 'takes a constant value'; no value",
    ),
    "igauss_alpha": ("1/τ_m", "Eq. 11 α; no value"),
    "sigma2_init": ("a_max²/3", "–"),
    "sigma2_floor": ("((a_max/τ_m) T)²", "– (Eq. 14/15 can reach 0)"),
    "init_velocity_std": ("v0_max (m/s)", "–"),
    "init_acceleration_std": ("a_max/√3 (m/s²)", "–"),
    "min_measurement_std": ("default (inactive: noise 0.5 m)", "–"),
    "mean_acceleration": ("default", "Eq. 12: ā 'taken as the optimal estimate'"),
    "imm_alphas": (
        "(0.1, 1, 4)/τ_m: the defaults' ratios about the single models' α = 1/τ_m",
        "'three … improved models with different α'; no values",
    ),
    "imm_transition": ("default", "ref. [23]; no values"),
    "imm_initial_probabilities": ("default", "–"),
}
_FUZZY_NOTES: dict[str, tuple[str, str]] = {
    "acceleration_scale": (_HELDOUT, "'normalized … within [0, 1]'"),
    "innovation_scale": (_HELDOUT, "'the innovation from the KF'"),
    "output_levels": (_HELDOUT, "Figure 5 (missing)"),
    "acceleration_terms": (_HELDOUT, "Figure 5 (missing)"),
    "innovation_terms": (_HELDOUT, "Figure 5 (missing)"),
    "defuzzification": ("default", "'the weighted average method'"),
    "rules": ("Table 2 as read in docs/tracking.md", "Table 2 (garbled)"),
}


Cells = dict[tuple[str, str], dict[str, np.ndarray]]


def _cells(study: dict[tuple[str, str], ErrorSeries], horizon: int, warmup_s: float) -> Cells:
    return {key: scores(s, horizon=horizon, warmup_s=warmup_s) for key, s in study.items()}


def _ci(x: np.ndarray, digits: int = 3) -> str:
    return fmt_ci(*mean_ci(list(x)), digits=digits)


def _results_table(cells: Cells, motions: tuple[str, ...], models: tuple[str, ...]) -> str:
    rows = []
    for mid in motions:
        for model in models:
            c = cells[(mid, model)]
            rows.append(
                [mid, LABELS[model]] + [_ci(c[k][:, a]) for k in ("rmse", "me") for a in (0, 1)]
            )
    head = ["motion", "model", "RMSE x (m)", "RMSE y (m)", "ME x (m)", "ME y (m)"]
    return markdown_table(head, rows)


def band_cells(
    cells: Cells, model: str, key: str, band: tuple[float, float]
) -> tuple[list[str], str]:
    """R-numeric (``studies.reproduce.rules``) per motion-axis cell of one model's band claim.

    Returns the per-cell verdicts (the cell's 95 % Student-t interval of the mean over seeds
    against ``band``) and the widest cell as text. The reproduction's claims
    (:func:`studies.reproduce.claims.section42_claims`) and this page's verdict table both call
    this, so the two cannot judge a band differently; ``rules.cells`` combines the cells.
    """
    from studies.reproduce import rules

    per_cell, worst, where = [], -math.inf, ""
    for mid in MOTIONS:
        for a, axn in enumerate("xy"):
            mean, lo, hi = rules.t_interval(list(cells[(mid, model)][key][:, a]))
            per_cell.append(rules.numeric(mean, lo, hi, band, 0.0))
            dev = max(abs(lo), abs(hi)) if key == "me" else hi
            if dev > worst:
                worst, where = dev, f"{mean:.3f} [{lo:.3f}, {hi:.3f}] m in {mid} {axn}"
    return per_cell, where


def _mean_inside(cells: Cells, model: str, key: str, band: tuple[float, float]) -> int:
    """Motion-axis cells whose mean over seeds lies inside ``band`` (a description, not a rule)."""
    return sum(
        band[0] <= float(np.mean(cells[(mid, model)][key][:, a])) <= band[1]
        for mid in MOTIONS
        for a in (0, 1)
    )


def _paired(cells: Cells, a: str, b: str, mid: str, axis: int) -> tuple[float, float, float]:
    return mean_ci(list(cells[(mid, a)]["rmse"][:, axis] - cells[(mid, b)]["rmse"][:, axis]))


def _better_counts(cells: Cells, model: str, other: str) -> tuple[int, int, int]:
    """(better, worse, tied) over motions x axes: the paired 95 % interval of RMSE difference."""
    better = worse = 0
    for mid in MOTIONS:
        for a in (0, 1):
            _, lo, hi = _paired(cells, model, other, mid, a)
            better += hi < 0
            worse += lo > 0
    n = 2 * len(MOTIONS)
    return better, worse, n - better - worse


def _claim_verdicts(cells: Cells, model: str) -> tuple[str, str, str]:
    """Verdicts of the three claims (RMSE band, ME band, better than CV/CA/adaptive Gauss) by
    the reproduction's rules (R-numeric over cells, R-order-seeds)."""
    from studies.reproduce import rules

    wins = sum(_better_counts(cells, model, o)[0] for o in COMPARED)
    losses = sum(_better_counts(cells, model, o)[1] for o in COMPARED)
    return (
        rules.cells(band_cells(cells, model, "rmse", RMSE_BAND)[0]),
        rules.cells(band_cells(cells, model, "me", ME_BAND)[0]),
        rules.order_seeds(wins, losses, 2 * len(MOTIONS) * len(COMPARED)),
    )


def _readings_table(readings: dict[str, Cells]) -> str:
    rows = []
    for name, cells in readings.items():
        row = [name]
        for model in PROPOSED:
            row += list(_claim_verdicts(cells, model))
        rows.append(row)
    head = ["reading"] + [
        f"{LABELS[m]}: {c}" for m in PROPOSED for c in ("RMSE in [0, 1]", "ME in ±0.1", "better")
    ]
    return markdown_table(head, rows)


def _verdicts(cells: Cells) -> str:
    """The verdict table: the reproduction's rules (R-numeric over cells, R-order-seeds), the
    same calls as :func:`studies.reproduce.claims.section42_claims`."""
    from studies.reproduce import rules

    rows = []
    for model in PROPOSED:
        for key, band, claim in (
            ("rmse", RMSE_BAND, "RMSE in x and y within [0, 1]"),
            ("me", ME_BAND, "ME in x and y within [-0.1, 0.1]"),
        ):
            per_cell, widest = band_cells(cells, model, key, band)
            k, n = sum(v == "reproduced" for v in per_cell), len(per_cell)
            rows.append(
                [
                    LABELS[model],
                    claim,
                    f"95 % interval of the mean over seeds inside in {k}/{n} motion-axis cells "
                    f"(widest {widest}); mean inside in "
                    f"{_mean_inside(cells, model, key, band)}/{n}",
                    f"**{rules.cells(per_cell)}**",
                ]
            )
        parts, hits, total, short, losses = [], 0, 0, [], 0
        for other in COMPARED:
            b, w, t = _better_counts(cells, model, other)
            parts.append(f"vs {LABELS[other]}: better {b}, worse {w}, tied {t}")
            hits, total, losses = hits + b, total + b + w + t, losses + w
            if b < b + w + t:
                short.append(LABELS[other])
        reason = (
            f"; not better than {' or '.join(short)} everywhere"
            + (" (see the variance floor below)" if LABELS["agauss"] in short else "")
            if short
            else ""
        )
        rows.append(
            [
                LABELS[model],
                "lower RMSE than CV, CA and adaptive Gauss",
                "; ".join(parts) + f" (of {2 * len(MOTIONS)} motion-axis cells each)" + reason,
                f"**{rules.order_seeds(hits, losses, total)}**",
            ]
        )
    return markdown_table(
        ["model", "paper's claim (Section 4.2, Fig. 12)", "ours", "verdict"], rows
    )


def _paired_table(cells: Cells) -> str:
    rows = []
    for model in PROPOSED:
        for other in (m for m in MODELS if m != model):
            row = [f"{LABELS[model]} − {LABELS[other]}"]
            for mid in MOTIONS:
                for a in (0, 1):
                    m, lo, hi = _paired(cells, model, other, mid, a)
                    mark = " ✓" if hi < 0 else (" ✗" if lo > 0 else "")
                    row.append(fmt_ci(m, lo, hi, digits=3) + mark)
            rows.append(row)
    head = ["RMSE difference (m)"] + [f"{mid} {ax}" for mid in MOTIONS for ax in "xy"]
    return markdown_table(head, rows)


def _compact_table(cells: Cells, motions: tuple[str, ...]) -> str:
    rows = [
        [LABELS[model]]
        + [f"{np.mean(cells[(mid, model)]['rmse'][:, a]):.3f}" for mid in motions for a in (0, 1)]
        for model in MODELS
    ]
    head = ["mean RMSE (m)"] + [f"{mid} {ax}" for mid in motions for ax in "xy"]
    return markdown_table(head, rows)


def _fmt_value(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, tuple):
        return "(" + ", ".join(_fmt_value(x) for x in v) + ")"
    return str(v)


def _tracker_table(overrides: dict[str, Any] | None = None) -> str:
    resolved = TrackerConfig.model_validate(overrides or SECTION42_TRACKER)
    default = TrackerConfig()
    rows = []
    for name, (rule, paper) in _PARAM_NOTES.items():
        rows.append([f"`{name}`", getattr(resolved, name), rule, getattr(default, name), paper])
    for name, (rule, paper) in _FUZZY_NOTES.items():
        val, dflt = getattr(resolved.fuzzy, name), getattr(default.fuzzy, name)
        if name in ("acceleration_terms", "innovation_terms", "rules"):
            val = dflt = "(see Tracking)" if val == dflt else val
        rows.append([f"`fuzzy.{name}`", val, rule, dflt, paper])
    fmt = [[_fmt_value(c) for c in r] for r in rows]
    return markdown_table(["field", "Section 4.2 value", "rule", "planner default", "paper"], fmt)


def _jump_axes() -> list[tuple[str, int]]:
    """(motion, axis) pairs in which Tables 6-7 as printed make the position jump."""
    out = []
    for mid in RESTART_MOTIONS:
        restart = motion_setup(mid, continuity="restart").motion
        cont = motion_setup(mid, continuity="continuous").motion
        assert isinstance(restart, Piecewise) and isinstance(cont, Piecewise)
        jump = np.abs(restart.start_states()[0] - cont.start_states()[0]) > 1e-9
        out += [(mid, a) for a in (0, 1) if jump[:, a].any()]
    return out


def _jumps() -> str:
    """Where Tables 6-7 as printed are not continuous: the stated vs the carried-on state."""
    rows = []
    for mid in RESTART_MOTIONS:
        restart = motion_setup(mid, continuity="restart").motion
        cont = motion_setup(mid, continuity="continuous").motion
        assert isinstance(restart, Piecewise) and isinstance(cont, Piecewise)
        (p_r, v_r), (p_c, v_c) = restart.start_states(), cont.start_states()
        for i, seg in enumerate(restart.segments):
            if not (np.allclose(p_r[i], p_c[i]) and np.allclose(v_r[i], v_c[i])):
                rows.append(
                    [
                        mid,
                        f"{seg.t_start:g}",
                        f"({p_r[i][0]:g}, {p_r[i][1]:g}) / ({v_r[i][0]:g}, {v_r[i][1]:g})",
                        f"({p_c[i][0]:g}, {p_c[i][1]:g}) / ({v_c[i][0]:g}, {v_c[i][1]:g})",
                        f"{np.hypot(*(p_r[i] - p_c[i])):.0f} m",
                    ]
                )
    head = [
        "motion",
        "t (s)",
        "table: position (m) / velocity (m/s)",
        "previous row carried on",
        "jump",
    ]
    return markdown_table(head, rows)


def _noise_table(by_noise: dict[float, Cells]) -> str:
    rows = []
    for sd in sorted(by_noise):
        c = by_noise[sd]
        row = [f"{sd:g} m"]
        for model in MODELS:
            worst = max(
                float(np.mean(c[(mid, model)]["rmse"][:, a])) for mid in MOTIONS for a in (0, 1)
            )
            row.append(f"{worst:.3f}")
        for model in PROPOSED:
            hits = sum(_better_counts(c, model, o)[0] for o in COMPARED)
            row.append(f"{hits}/{len(COMPARED) * 2 * len(MOTIONS)}")
        rows.append(row)
    head = ["noise std"] + [LABELS[m] for m in MODELS] + [f"{LABELS[m]} wins" for m in PROPOSED]
    return (
        "Largest mean RMSE over the motion-axis cells, and how many of the "
        f"{len(COMPARED) * 2 * len(MOTIONS)} comparisons (vs CV, CA, adaptive Gauss × "
        f"{len(MOTIONS)} motions × 2 axes) each I-Gauss tracker wins:\n\n"
        + markdown_table(head, rows)
        + "\nThe RMSE band is a statement about the sensor as much as the model: a one-step "
        "prediction cannot be much better than the measurement noise.\n"
    )


def reading_inputs(reading: Any = None) -> dict[str, Any]:
    """``run_study`` keywords for a reading set (``studies.reproduce.readings``): its tracker
    ``agauss_b`` / ``sigma2_floor`` and its Tables 6-7 corrections; ``{}`` for none."""
    if reading is None:
        return {}
    return {
        "tracker_overrides": reading.section42_tracker(SECTION42_TRACKER),
        "scenario_overrides": {m: reading.scenario_overrides(m) for m in MOTIONS},
    }


def reproduce_page(out_dir: Path, *, quick: bool, reading: Any = None) -> tuple[str, Cells]:
    """Run the study, write its figures under ``out_dir / "img"``; return the page body and
    the scored cells (the claims of ``studies.reproduce.claims`` are judged on them)."""
    seeds = 3 if quick else 20
    kw = reading_inputs(reading)
    study = run_study(seeds=seeds, horizons=(HORIZON, HORIZON_N), **kw)
    cells = _cells(study, HORIZON, WARMUP_S)
    img = Path(out_dir) / "img"
    write_bytes_atomic(img / "section42-errors.png", figure_errors(study, seed_index=0))
    write_bytes_atomic(img / "section42-rms-time.png", figure_rms_time(study))
    write_bytes_atomic(img / "section42-rmse-me.png", figure_bars(cells))

    restart = _cells(
        run_study(seeds=seeds, continuity="restart", motions=RESTART_MOTIONS, **kw),
        HORIZON,
        WARMUP_S,
    )
    jump_min = min(
        float(np.mean(restart[(mid, m)]["rmse"][:, a])) for mid, a in _jump_axes() for m in MODELS
    )
    n5 = _cells(study, HORIZON_N, WARMUP_S)
    nowarm = _cells(study, HORIZON, 0.0)
    # The noise sensitivity reruns the whole study twice: full runs only.
    noise_cells = (
        {}
        if quick
        else {
            s: _cells(run_study(seeds=seeds, noise_std=s, **kw), HORIZON, WARMUP_S) for s in NOISES
        }
    )

    setup1 = motion_setup("motion-1")
    m2 = motion_setup("motion-2", overrides=kw.get("scenario_overrides", {}).get("motion-2"))
    env = Envelope()
    # The speeds of the motions as this run reads them (the reading's Table 6-7 corrections).
    over = kw.get("scenario_overrides", {})
    vmax = max(
        float(
            np.max(
                np.abs(motion_setup(m, overrides=over.get(m)).motion.state(study[(m, "cv")].t)[1])
            )
        )
        for m in MOTIONS
    )
    p = []
    p.append(
        "Every model tracks the four motion states of Tables 5-8 "
        f"under {seeds} measurement-noise seeds{' (`--quick`; the full run uses 20)' if quick else ''}, "
        "with one tracker parameter set for the whole study "
        "([`SECTION42_TRACKER`](#the-tracker-parameter-set)). The paper's proposal is "
        "**I-Gauss + IMM** (Eq. 15 with the fuzzy λ of Table 2, and three I-Gauss models of "
        "different α in an IMM, Section 3.2.1); **I-Gauss (single)** is the same without the "
        "IMM. Definitions of the models: [Tracking](../tracking.md).\n"
    )
    p.append("## Verdicts\n")
    p.append(
        f"Scored: the {HORIZON}-step prediction (the Kalman filter's own prediction, A27) after "
        f"a {WARMUP_S:g} s warm-up, Tables 6-7 read as continuous motion. The verdicts follow the reproduction's pre-registered "
        "rules ([Verdict rules](rules.md), the same calls as the claims page): a band claim "
        "(R-numeric over cells) is **reproduced** when the 95 % Student-t interval of the mean "
        "over seeds lies inside the band in every motion-axis cell, **partly** when it does in "
        "some, **not reproduced** in none. One model is better than another in a cell when the "
        "paired 95 % interval of the RMSE difference over the same seeds lies below 0; the "
        "comparison claim (R-order-seeds) is not reproduced when any cell is significantly "
        "reversed, reproduced when I-Gauss is better in every cell against each of CV, CA and "
        "adaptive Gauss, else partly.\n"
    )
    p.append(_verdicts(cells))
    readings = {
        "this page's reading (above)": cells,
        "Tables 6-7 as printed (restart)": {**cells, **restart},
        f"horizon N = {HORIZON_N}": n5,
        "no warm-up": nowarm,
        **{f"noise {sd:g} m": c for sd, c in noise_cells.items()},
    }
    p.append("\nThe same three verdicts under the other readings (numbers further below):\n")
    p.append(_readings_table(readings))
    p.append("## What was run, and the assumptions\n")
    rows = [
        ["motion states", "`motion-1` … `motion-4` (scenario files)", "Tables 5-8", "transcribed"],
        [
            "Tables 6-7 rows",
            f'`continuity = "{CONTINUITY}"`: the first row\'s position and velocity, then each '
            "row's acceleration from the previous row's end state",
            "each row states its own initial position and velocity, and they do not join "
            "(table below)",
            "a teleporting target is not a tracking problem: under the jumps every model's "
            "error measures re-acquisition, and on the axes that jump the smallest mean RMSE "
            f"of any model is {jump_min:.1f} m, far from the paper's [0, 1] m (`restart` "
            "below)",
        ],
        [
            "Table 8",
            "circle of radius 50 m about (0, 0), −0.1 rad/s, 0-62 s",
            "x = 50 sin(t/10), y = 50 cos(t/10)",
            "the same motion",
        ],
        [
            "sample time T",
            f"{setup1.dt:g} s",
            "'T represents the tracking step size'; no value",
            "scenario files",
        ],
        [
            "measurement noise",
            f"N(0, {setup1.noise_std:g}² m²) per axis, white; the filter knows it",
            "not given",
            "scenario files; 0.1 m and 1 m below",
        ],
        [
            "duration",
            "300 s (Tables 5-7), 62 s (Table 8)",
            "the tables' time columns",
            "–",
        ],
        [
            "predicted position",
            f"the {HORIZON}-step prediction p̂(k ∣ k−{HORIZON})",
            "'the predicted positions'; horizon not given",
            "the KF prediction of Appendix A (A27), what the filter predicts every cycle; "
            f"N = {HORIZON_N} (the planner's, Section 4.1) below",
        ],
        [
            "warm-up",
            f"predictions made before t = {WARMUP_S:g} s (τ_m) are not scored",
            "not stated",
            "the one-point initialisation (v = a = 0) transient is common to all models and "
            "says nothing about the model; no warm-up below",
        ],
        [
            "RMSE, ME",
            "per seed and axis over time, then mean and 95 % interval over seeds",
            "'RMSE and ME for the predicted positions'",
            "–",
        ],
        ["seeds", f"0 … {seeds - 1}, `numpy.random.default_rng(seed)`", "one run (figures)", "–"],
        [
            "models",
            ", ".join(LABELS[m] for m in MODELS),
            "CV, CA, adaptive Gauss, I-Gauss",
            "Singer is in Appendix A; shown for reference",
        ],
    ]
    p.append(markdown_table(["item", "ours", "paper's text", "why"], rows))
    p.append(
        "\nTables 6-7 as printed do not join up (the table's own row against the previous row carried on):\n"
    )
    p.append(_jumps())
    p.append(
        "\nAll other rows of Table 7 are exactly the previous row carried on, and Table 6's second "
        f"row would be too if its first row's y acceleration were {2 * 20000.0 / 200.0**2:g} m/s² "
        "instead of 10 (both the stated position 20000 m and velocity 200 m/s imply it). This "
        f"run uses a_y = {m2.motion.segments[0].acceleration[1]:g} m/s² (reading axis "  # type: ignore[union-attr]
        "`table6_ay`, [readings](readings.md)) and lets the motion run on (motion-2 then "
        f"reaches about {abs(m2.motion.state(np.array([200.0]))[1][0, 1]):.0f} m/s).\n"
    )
    p.append("## The tracker parameter set\n")
    p.append(
        f"`SECTION42_TRACKER` in `studies/section42/study.py`, for every model and every motion "
        f"state. The planner's tracker defaults are set for slow obstacles (< 2 m/s, maneuvers "
        f"of ~0.1 m/s²); these motions reach {env.a_max:g} m/s² and {vmax:.0f} m/s, so the study "
        "derives its set from the motion class's maneuver envelope, read off Tables 5-8 "
        f"before any run: a_max = {env.a_max:g} m/s² (Table 6), τ_m = {env.tau_m:g} s "
        "(Table 7's shortest segment; 1/ω of Table 8), v0_max = "
        f"{env.v0_max:g} m/s (Table 7), T = {env.dt:g} s. The rule is the same for every "
        "model: each fixed-noise model's driving noise allows the changes the envelope allows "
        "in one sample (Bar-Shalom, Li and Kirubarajan 2001, Sec. 6.2; Singer 1970), and the "
        "adaptive models start from Singer's variance and may fall to the variance of one "
        "sample's acceleration change at the envelope's jerk. The one exception is I-Gauss's "
        "fuzzy λ (memberships, output levels, input scales; Figure 5 is missing): it was chosen "
        "once by Optuna on held-out manoeuvring motions of the same envelope, never on Tables "
        "5-8 (`python -m studies.section42.tune_fuzzy`, [Tracking](../tracking.md)); on them the "
        "best λ is small enough that σ² stays at its floor. Nothing was tuned on the results; "
        "the noise levels below show how the verdicts move with the sensor.\n"
    )
    p.append(_tracker_table(kw.get("tracker_overrides")))
    p.append(
        f"\n## Prediction errors (Tables 5-8 motions, Fig. 12): {HORIZON}-step, {seeds} seeds\n"
    )
    p.append(_results_table(cells, MOTIONS, MODELS))
    p.append(
        "\nPaired RMSE differences of the two I-Gauss trackers against every other model "
        "(mean over seeds [95 % interval]; ✓ better, ✗ worse, blank: no significant difference):\n"
    )
    p.append(_paired_table(cells))
    p.append("\n## Figures\n")
    p.append(
        "Fig. 11 analogue, one seed per motion state:\n\n"
        "![1-step prediction error over time, one seed](img/section42-errors.png)\n\n"
        "The same errors as an RMS over all seeds, where the response to the maneuvers (e.g. "
        "motion-2's acceleration step at 200 s) shows above the noise:\n\n"
        "![RMS prediction error over time](img/section42-rms-time.png)\n\n"
        "Fig. 12 analogue:\n\n"
        "![RMSE and ME per model and motion](img/section42-rmse-me.png)\n"
    )
    p.append("## Other readings\n")
    p.append('### Tables 6-7 as printed (`continuity = "restart"`)\n')
    p.append(_compact_table(restart, RESTART_MOTIONS))
    p.append(
        "\nThe jumps (table above) dominate every model's error: the errors measure how long "
        "each filter needs to re-acquire a teleported target, not prediction. Motions 1 and 4 "
        "have one row each and are unaffected.\n"
    )
    p.append(f"### Prediction horizon N = {HORIZON_N} steps ({HORIZON_N * setup1.dt:g} s)\n")
    p.append(_compact_table(n5, MOTIONS))
    k5 = sum(_mean_inside(n5, m, "rmse", RMSE_BAND) for m in PROPOSED)
    wins5 = {(m, o): _better_counts(n5, m, o)[0] for m in PROPOSED for o in COMPARED}
    p.append(
        f"\nI-Gauss cells with the mean RMSE inside [0, 1]: {k5} of {2 * 2 * len(MOTIONS)} "
        "(both I-Gauss trackers). Cells (of 8) in which each is better: "
        + "; ".join(f"{LABELS[m]} vs {LABELS[o]} {w}" for (m, o), w in wins5.items())
        + ".\n"
    )
    p.append("### No warm-up (what `auvoa track` reports)\n")
    p.append(_compact_table(nowarm, MOTIONS))
    p.append("\n### Measurement noise\n")
    if quick:
        p.append(
            f"Not run with `--quick` (it repeats the study at noise stds {NOISES} m); see the "
            "full run.\n"
        )
    else:
        p.append(_noise_table({**noise_cells, setup1.noise_std: cells}))
    p.append("### Why adaptive Gauss and I-Gauss are close: the variance floor\n")
    rows = [
        [LABELS[m]] + [f"{study[(mid, m)].floor_fraction(WARMUP_S):.2f}" for mid in MOTIONS]
        for m in ("agauss", "igauss", "imm-igauss")
    ]
    p.append(
        "Fraction of steps (after the warm-up; per axis, and per mode for the IMM) at which "
        "Eq. 14 or Eq. 15 gives a variance at or below the floor "
        f"{study[(MOTIONS[0], 'agauss')].floor:g} m²/s⁴:\n\n"
    )
    p.append(markdown_table(["model", *MOTIONS], rows))
    p.append(
        "\nAt the floor, adaptive Gauss and I-Gauss are the same current-statistical filter "
        "(same α, same mean prediction); they differ only where a law lifts the variance above "
        "it. Eq. 14 does so only when the estimated acceleration changes; Eq. 15 also reacts to "
        "the second difference of the estimated velocity, which measurement noise alone "
        "excites, and the IMM adds modes with faster α. So on straight segments I-Gauss pays "
        "for noise-driven variance, and at maneuvers it may gain; the paired table shows "
        "which effect wins where. The balance depends on the floor, which the paper does not "
        "give.\n"
    )
    p.append(
        f"\n## Run\n\nSeeds 0 … {seeds - 1}; main study ({len(MODELS)} models × "
        f"{len(MOTIONS)} motions, horizons 1 and {HORIZON_N}, all seeds of a cell in one "
        "batched tracker bank). Wall times are left out so that a rerun on the same code "
        "changes no byte of this page.\n"
    )
    return "\n".join(p), cells

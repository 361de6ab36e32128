"""Eq. (1) identified from the Eq. (2) REMUS 100 plant: the table and figure of docs/vehicle.md.

    python -m studies.identify

writes ``docs/generated/identification.md`` (the hull's coefficients, the controller, the
fitted Eq. (1) parameters and the fit's residuals; the fit per speed and hull, the speeds
SCD-SAPF holds under the Eq. (2) plant and how far the single cruise-speed fit mispredicts
the plant over the planner's horizon at those speeds against the speed-scheduled fit),
``docs/img/identification.png`` (the plant's step responses beside the fitted Eq. (1)
responses) and ``docs/img/identification-speed.png`` (the fit against speed per hull, and the
speed histogram). ``--quick`` (tests) measures the speeds on one short episode per hull.

The speed measurement runs SCD-SAPF (solver ``sa``, the primary reading, as the commands do)
under the Eq. (2) plant with each hull on the paper's five scenarios and three draws of each of
six families under family seed 3 (the robustness study's encounters without Imazu's), about a
CPU-minute; the horizon errors are :func:`toolkit.identification.horizon_error` at every
step's speed (rounded to 0.1 m/s).
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from studies.atomic import write_bytes_atomic, write_text_atomic
from studies.plots import png_bytes
from studies.stats import markdown_table
from toolkit.identification import (
    HORIZON_TURNS_DEG,
    Eq1Fit,
    horizon_error,
    identify_eq1,
    planner_params,
    planner_schedule,
)
from toolkit.plant import HULLS, VehicleModelSpec
from toolkit.vehicle import VehicleParams

COMMAND = "python -m studies.identify"

_UNITS = {
    "m": "kg", "Iz": "kg m²", "X_ud": "kg", "Y_vd": "kg", "Y_rd": "kg m/rad", "N_vd": "kg m",
    "N_rd": "kg m²/rad", "X_uu": "kg/m", "X_vr": "kg/rad", "X_rr": "kg m/rad", "Y_vv": "kg/m",
    "Y_rr": "kg m/rad²", "Y_ur": "kg/rad", "Y_uv": "kg/m", "Y_uudr": "kg/(m rad)", "N_vv": "kg",
    "N_rr": "kg m²/rad²", "N_ur": "kg m/rad", "N_uv": "kg", "N_uudr": "kg/rad",
    "max_rudder": "deg", "max_thrust_n": "N",
    "X_u": "kg/s", "Y_v": "kg/s", "lowspeed_decay": "s/m", "N_r": "kg m²/(s rad)",
    "X_uudd": "kg/(m rad²)", "strip_length": "m", "strip_draft": "m", "strip_cd": "-",
}  # fmt: skip

#: The vehicle of the per-speed tables: cruise 1 m/s and a ``max_speed`` (paper scenario 3's
#: 2.6 m/s) above every hull's reachable speed, so the schedule's grid spans the hull's range.
GRID_PARAMS = VehicleParams(cruise_speed=1.0, max_speed=2.6)

#: Encounters of the speed measurement (module docstring) and of ``--quick``.
FAMILIES = (
    "head-on", "crossing-port", "crossing-starboard", "overtaking", "multi",
    "accelerating-crossing",
)  # fmt: skip
QUICK_SCENARIOS = ("paper-s4",)

#: Bins (m/s) of the speed histogram.
SPEED_BINS = (0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.25, 2.5)

#: A step's speed is where one fit cannot serve when the single fit's heading RMS over the
#: horizon exceeds the scheduled fit's by more than this (deg) and by a factor of 1.5.
CANNOT_SERVE_DEG = 2.0


def _spec(hull: str, model: str = "scheduled") -> VehicleModelSpec:
    return VehicleModelSpec(plant="eq2", hull=hull, planner_model=model)  # type: ignore[arg-type]


def measurement_scenarios(quick: bool = False) -> tuple[str, ...]:
    """The scenario ids of the speed measurement."""
    if quick:
        return QUICK_SCENARIOS
    from toolkit.scenarios.families import expand

    fam = [c for f in FAMILIES for c in expand(f, seed=3, count=3)]
    return (*(f"paper-s{i}" for i in range(1, 6)), *fam)


@dataclass(frozen=True)
class SpeedSample:
    """One planner step of a measured episode: the scenario vehicle and its speed (m/s)."""

    params: VehicleParams
    speed: float


def measure_speeds(hull: str, scenarios: tuple[str, ...], quick: bool = False) -> list[SpeedSample]:
    """Every step's speed through the water of SCD-SAPF under the Eq. (2) plant with ``hull``
    (the default ``identified`` model) on ``scenarios``."""
    from studies.episodes import simulate

    over: dict[str, object] = {"vehicle.plant": "eq2", "vehicle.hull": hull}
    if quick:
        over["t_max"] = 10.0
    out = []
    for sc in scenarios:
        ep, _ = simulate(sc, planner="scd-sapf", solver="sa", reading="primary",
                         scenario_overrides=over)  # fmt: skip
        p = ep.scenario.auv.params
        out += [SpeedSample(p, float(u)) for u in ep.rows["auv_speed"]]
    return out


def _errors(hull: str, params: VehicleParams, speed: float) -> tuple[float, float, float, float]:
    """(heading RMS deg, end position m) of the single fit, then of the scheduled fit, at
    ``speed`` for the vehicle ``params`` (cached by the caller per rounded speed)."""
    single = planner_params(_spec(hull, "identified"), params)
    sched = planner_schedule(_spec(hull), params)
    assert sched is not None
    e1 = horizon_error(_spec(hull), params, single, speed)
    e2 = horizon_error(_spec(hull), params, sched.at(speed), speed)
    return (
        math.degrees(e1.heading_rms), e1.position_end, math.degrees(e2.heading_rms),
        e2.position_end,
    )  # fmt: skip


def per_speed_rows() -> list[list[str]]:
    """The Eq. (1) fit of every coefficient set at every node of its speed schedule
    (:data:`GRID_PARAMS`), with the horizon errors of the single 1 m/s fit and of the node's."""
    rows = []
    for name in HULLS:
        spec = _spec(name)
        sched = planner_schedule(spec, GRID_PARAMS)
        assert sched is not None
        for u, p in zip(sched.speeds, sched.params):
            fit = identify_eq1(spec, dataclasses.replace(GRID_PARAMS, cruise_speed=u))
            h1, p1, h2, p2 = _errors(name, GRID_PARAMS, u)
            rows.append([
                f"`{name}`", f"{u:.3g}", f"{p.tau_v:.3f}", f"{p.tau_psi:.3f}",
                f"{math.degrees(p.max_yaw_rate):.2f}",
                f"{max(fit.rms[:2]):.3f}", f"{math.degrees(max(fit.rms[2:])):.2f}",
                f"{h1:.2f}", f"{h2:.2f}", f"{p1:.2f}", f"{p2:.2f}",
            ])  # fmt: skip
    return rows


@dataclass(frozen=True)
class HullUse:
    """The measured speeds of one hull and the errors at them."""

    hull: str
    speeds: np.ndarray  # (n,) m/s
    errors: np.ndarray  # (n, 4): single heading deg, single position m, scheduled ...


def hull_use(hull: str, samples: list[SpeedSample]) -> HullUse:
    cache: dict[tuple[VehicleParams, float], tuple[float, float, float, float]] = {}
    errs = []
    for smp in samples:
        u = max(0.1, round(smp.speed, 1))
        key = (smp.params, u)
        if key not in cache:
            cache[key] = _errors(hull, smp.params, u)
        errs.append(cache[key])
    return HullUse(hull, np.array([s.speed for s in samples]), np.array(errs).reshape(-1, 4))


def use_rows(uses: list[HullUse]) -> tuple[list[list[str]], list[list[str]]]:
    """The speed histogram per hull, and the time-weighted horizon errors per hull."""
    hist_rows, err_rows = [], []
    for hu in uses:
        n = max(len(hu.speeds), 1)
        counts, _ = np.histogram(hu.speeds, bins=SPEED_BINS)
        q = np.percentile(hu.speeds, [5, 50, 95]) if len(hu.speeds) else np.zeros(3)
        hist_rows.append(
            [f"`{hu.hull}`", str(len(hu.speeds))]
            + [f"{100 * c / n:.1f}" for c in counts]
            + [f"{v:.2f}" for v in q]
        )
        e = hu.errors
        bad = (e[:, 0] > e[:, 2] + CANNOT_SERVE_DEG) & (e[:, 0] > 1.5 * e[:, 2])
        err_rows.append([
            f"`{hu.hull}`",
            f"{e[:, 0].mean():.2f} / {e[:, 2].mean():.2f}",
            f"{np.percentile(e[:, 0], 95):.2f} / {np.percentile(e[:, 2], 95):.2f}",
            f"{e[:, 1].mean():.3f} / {e[:, 3].mean():.3f}",
            f"{np.percentile(e[:, 1], 95):.3f} / {np.percentile(e[:, 3], 95):.3f}",
            f"{100 * bad.mean():.1f}",
        ])  # fmt: skip
    return hist_rows, err_rows


def render(
    fit: Eq1Fit, spec: VehicleModelSpec, params: VehicleParams, uses: list[HullUse], scenarios: int
) -> str:
    hull = HULLS[spec.hull]
    coef_rows = []
    for f in dataclasses.fields(hull):
        if f.name in ("name", "source"):
            continue
        v = getattr(hull, f.name)
        if f.name == "max_rudder":
            v = math.degrees(v)
        coef_rows.append([f"`{f.name}`", f"{v:.4g}", _UNITS[f.name]])
    ctl = spec.controller.model_dump()
    ctl_rows = [[f"`{k}`", "the hull's" if v is None else f"{v:g}"] for k, v in ctl.items()]
    exp_rows = []
    for r, rms in zip(fit.responses, fit.rms):
        if r.kind == "speed":
            exp_rows.append([f"speed {r.initial:.2f} → {r.command:.2f} m/s", f"{rms:.4f} m/s"])
        else:
            exp_rows.append(
                [f"heading step {math.degrees(r.command - r.initial):+.0f}°",
                 f"{math.degrees(rms):.3f}°"]
            )  # fmt: skip
    fit_rows = [
        ["`tau_v`", f"{fit.tau_v:.3f} s", f"{params.tau_v:g} s"],
        ["`tau_psi`", f"{fit.tau_psi:.3f} s", f"{params.tau_psi:g} s"],
        [
            "`max_yaw_rate`",
            f"{math.degrees(fit.max_yaw_rate):.2f} deg/s",
            f"{math.degrees(params.max_yaw_rate):g} deg/s",
        ],
    ]
    return (
        f"<!-- generated by `{COMMAND}`; do not edit -->\n\n"
        f"Hull `{hull.name}`: {hull.source}.\n\n"
        + markdown_table(["coefficient", "value", "unit"], coef_rows)
        + "\n\nController (`[vehicle.controller]`, defaults):\n\n"
        + markdown_table(["field", "value"], ctl_rows)
        + f"\n\nEq. (1) fitted to the plant's step responses from a straight run at "
        f"{params.cruise_speed:g} m/s (`toolkit.identification.identify_eq1`):\n\n"
        + markdown_table(["parameter", "fitted", "Eq. (1) default"], fit_rows)
        + "\n\nResidual (RMS of plant minus fitted Eq. (1)) per experiment:\n\n"
        + markdown_table(["experiment", "RMS residual"], exp_rows)
        + "\n\n"
        + speed_section(uses, scenarios)
    )


_GRID_HEAD = [
    "hull", "speed (m/s)", "tau_v (s)", "tau_psi (s)", "r_max (deg/s)", "worst speed RMS (m/s)",
    "worst heading RMS (deg)", "horizon heading RMS, single fit (deg)", "... node fit (deg)",
    "horizon end position, single fit (m)", "... node fit (m)",
]  # fmt: skip
_USE_HEAD = [
    "hull", "heading RMS mean (deg)", "heading RMS p95 (deg)", "end position mean (m)",
    "end position p95 (m)", "cannot serve (%)",
]  # fmt: skip


def speed_section(uses: list[HullUse], scenarios: int) -> str:
    """The fit per speed and hull, the measured speeds and the single fit's horizon errors."""
    turns = ", ".join(f"{d:g}" for d in HORIZON_TURNS_DEG)
    hist_rows, err_rows = use_rows(uses)
    bins = [f"{a:g}-{b:g}" for a, b in itertools.pairwise(SPEED_BINS)]
    return (
        "### The fit per speed\n\n"
        "Each coefficient set's Eq. (1) fit from straight runs at the nodes of its speed "
        "schedule (`toolkit.identification.speed_grid`: 0.25-2 m/s, 95 % of the reachable "
        f"speed, the cruise speed; vehicle `max_speed` {GRID_PARAMS.max_speed:g} m/s), and "
        "how far Eq. (1) mispredicts the plant over SCD-SAPF's horizon (N = 5 steps of 0.5 s) "
        f"from a straight run at that speed, turning {turns} degrees to port at constant "
        "speed (`toolkit.identification.horizon_error`, the worst turn): with the single fit "
        'at the 1 m/s cruise speed (`planner_model = "identified"`) and with the node\'s own '
        'fit (`"scheduled"`). The fastest speed step is capped at 95 % of the speed the '
        "thrust limit can hold.\n\n"
        + markdown_table(_GRID_HEAD, per_speed_rows())
        + "\n\n![Eq. 1 fit against speed per hull](img/identification-speed.png)\n\n"
        "*The fit against speed per coefficient set (`remus100` and `remus100-strip` share "
        "their surge coefficients, so their `tau_v` curves coincide), and the speeds SCD-SAPF "
        f"holds under the Eq. (2) plant. Regenerated by `{COMMAND}`.*\n\n"
        "### The speeds the planners use\n\n"
        f"SCD-SAPF (solver `sa`, the primary reading) under the Eq. (2) plant with each hull, "
        f"{scenarios} encounters (the paper's five scenarios and three draws of each of six "
        "families under family seed 3), every planner step's speed through the water; share "
        "of the steps per speed bin (m/s, %), and the 5th, 50th and 95th percentiles (m/s):\n\n"
        + markdown_table(["hull", "steps", *bins, "p5", "p50", "p95"], hist_rows)
        + "\n\nAt those steps, the horizon errors (as in the table above, at each step's "
        "speed rounded to 0.1 m/s and the episode's own vehicle) of the single fit at the "
        "scenario's cruise speed / of the scheduled fit (the node nearest the speed), their "
        "mean and 95th percentile over the steps; *cannot serve*: share of the steps where the "
        f"single fit's heading RMS exceeds the scheduled fit's by more than {CANNOT_SERVE_DEG:g}"
        " degrees and by half again:\n\n" + markdown_table(_USE_HEAD, err_rows) + "\n"
    )


def speed_figure(uses: list[HullUse], *, dpi: int = 90) -> bytes:
    """tau_v, tau_psi and r_max against speed per hull, and the measured speed histogram."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(14, 3.4))
    for name in HULLS:
        sched = planner_schedule(_spec(name), GRID_PARAMS)
        assert sched is not None
        u = np.array(sched.speeds)
        axes[0].plot(u, [p.tau_v for p in sched.params], "o-", label=name)
        axes[1].plot(u, [p.tau_psi for p in sched.params], "o-", label=name)
        axes[2].plot(u, [math.degrees(p.max_yaw_rate) for p in sched.params], "o-", label=name)
    for hu in uses:
        axes[3].hist(hu.speeds, bins=SPEED_BINS, histtype="step", lw=1.5, label=hu.hull)
    for ax, lab in zip(axes, ("tau_v (s)", "tau_psi (s)", "r_max (deg/s)", "planner steps")):
        ax.set_xlabel("speed through the water (m/s)")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[3].set_title("SCD-SAPF under Eq. (2)", fontsize=9)
    fig.tight_layout()
    data = png_bytes(fig, dpi=dpi)
    plt.close(fig)
    return data


def figure(fit: Eq1Fit, *, dpi: int = 90) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    speed = [r for r in fit.responses if r.kind == "speed"]
    head = [r for r in fit.responses if r.kind == "heading"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for r in speed:
        axes[0].plot(r.t, r.y, "-", lw=1.6, label=f"plant, to {r.command:.2f} m/s")
        axes[0].plot(r.t, fit.predict(r), "--", color="k", lw=1.0)
    axes[0].set_xlabel("t (s)")
    axes[0].set_ylabel("surge speed u (m/s)")
    axes[0].set_title(f"speed steps; dashed: Eq. (1), tau_v = {fit.tau_v:.2f} s", fontsize=10)
    for r in head:
        axes[1].plot(
            r.t, np.degrees(r.y), "-", lw=1.6, label=f"plant, {np.degrees(r.command):.0f} deg"
        )
        axes[1].plot(r.t, np.degrees(fit.predict(r)), "--", color="k", lw=1.0)
    axes[1].set_xlabel("t (s)")
    axes[1].set_ylabel("heading (deg)")
    axes[1].set_title(
        f"heading steps; dashed: Eq. (1), tau_psi = {fit.tau_psi:.2f} s, "
        f"r_max = {np.degrees(fit.max_yaw_rate):.1f} deg/s",
        fontsize=10,
    )
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    data = png_bytes(fig, dpi=dpi)
    plt.close(fig)
    return data


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/generated/identification.md")
    ap.add_argument("--figure", default="docs/img/identification.png")
    ap.add_argument("--speed-figure", default="docs/img/identification-speed.png")
    ap.add_argument(
        "--quick", action="store_true", help="one short episode per hull (tests; not the page)"
    )
    args = ap.parse_args(argv)
    outs = [Path(args.out), Path(args.figure), Path(args.speed_figure)]
    for path in outs:
        if not path.parent.is_dir():
            ap.exit(2, f"identify: error: output directory {str(path.parent)!r} does not exist\n")
    spec, params = VehicleModelSpec(plant="eq2"), VehicleParams()
    fit = identify_eq1(spec, params)
    scenarios = measurement_scenarios(args.quick)
    uses = [hull_use(h, measure_speeds(h, scenarios, args.quick)) for h in HULLS]
    text = render(fit, spec, params, uses, len(scenarios))
    write_text_atomic(outs[0], text)
    write_bytes_atomic(outs[1], figure(fit))
    write_bytes_atomic(outs[2], speed_figure(uses))
    print(text)
    return 0


if __name__ == "__main__":
    from studies.entry import module_main

    raise SystemExit(module_main("studies.identify", main))

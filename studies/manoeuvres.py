"""Standard manoeuvres of the Eq. (2) plant for each hull coefficient set: turning circles and
the 10/10 zig-zag, the tests a naval architect reads first.

    python -m studies.manoeuvres

writes ``docs/generated/manoeuvres.md`` (the table) and ``docs/img/manoeuvres.png`` (the turning
circles at full and zero rudder, and the zig-zag time histories). Every run is open loop (no
heading controller): the propeller thrust is trimmed for the approach speed
(``-X_uu u0^2``) and held, the rudder is held (turning circle) or switched (zig-zag), and the
hull (:data:`toolkit.plant.HULLS`) is integrated by the plant's own RK4 at 20 ms.

* **Turning circle**: from a straight run at ``u0``, the rudder at its limit (and at zero, with
  a yaw-rate seed of 1e-4 rad/s: a hull that is yaw-unstable open loop turns anyway); the
  steady yaw rate and radius ``U / |r|`` after 120 s.
* **Zig-zag 10/10** (ITTC / IMO): rudder to 10 deg; when the heading has changed by 10 deg,
  rudder to -10 deg; when it is -10 deg, back; the first and second overshoot angles (the
  heading's excursion past +-10 deg) and the time to the first rudder switch.
"""

from __future__ import annotations

import argparse
import math
from functools import cache
from pathlib import Path

import numpy as np

from studies.atomic import write_bytes_atomic, write_text_atomic
from studies.plots import png_bytes
from studies.stats import markdown_table

H = 0.02  #: integration step, s
SPEEDS = (1.0, 1.5)  #: approach speeds of the table, m/s
ZIGZAG_DEG = 10.0


def _plant(hull: str):
    from toolkit.plant import Eq2Plant, VehicleModelSpec
    from toolkit.vehicle import VehicleParams

    return Eq2Plant(VehicleParams(max_speed=3.0), VehicleModelSpec(plant="eq2", hull=hull))  # type: ignore[arg-type]


def turn_path(hull: str, u0: float, rudder: float, t_end: float = 120.0) -> np.ndarray:
    """States ``(t, x, y, psi, u, v, r)`` of an open-loop turn, shape ``(n, 7)``."""
    p = _plant(hull)
    thrust = -p.hull.X_uu * u0 * u0
    s = (0.0, 0.0, 0.0, u0, 0.0, 1e-4)
    n = round(t_end / H)
    out = np.empty((n + 1, 7))
    out[0] = (0.0, *s)
    for k in range(n):
        s = p.rk4(s, thrust, rudder, k * H, H)
        out[k + 1] = ((k + 1) * H, *s)
    return out


@cache
def steady_turn(hull: str, u0: float, rudder: float) -> tuple[float, float]:
    """``(|r| deg/s, radius m)`` of the steady open-loop turn (radius ``inf``: no turn)."""
    tr = turn_path(hull, u0, rudder)
    u, v, r = tr[-1, 4], tr[-1, 5], tr[-1, 6]
    rate = abs(math.degrees(r))
    # Below 0.05 deg/s (the 1e-4 rad/s seed is 0.006 deg/s): no turn develops.
    return rate, (math.hypot(u, v) / abs(r) if rate > 0.05 else math.inf)


def zigzag(hull: str, u0: float, deg: float = ZIGZAG_DEG, t_end: float = 80.0) -> dict:
    """The ``deg/deg`` zig-zag from a straight run at ``u0``: time history and overshoots."""
    p = _plant(hull)
    thrust = -p.hull.X_uu * u0 * u0
    lim = math.radians(deg)
    rudder = min(lim, p.hull.max_rudder)
    s = (0.0, 0.0, 0.0, u0, 0.0, 0.0)
    n = round(t_end / H)
    t, psi, dr = np.empty(n + 1), np.empty(n + 1), np.empty(n + 1)
    t[0], psi[0], dr[0] = 0.0, 0.0, rudder
    sign = 1.0
    switches: list[float] = []
    for k in range(n):
        s = p.rk4(s, thrust, sign * rudder, k * H, H)
        t[k + 1], psi[k + 1] = (k + 1) * H, s[2]
        # Positive rudder turns to port (psi increases): switch when the heading passes +-deg.
        if (sign > 0 and s[2] >= lim) or (sign < 0 and s[2] <= -lim):
            sign = -sign
            switches.append((k + 1) * H)
        dr[k + 1] = sign * rudder
    d = np.degrees(psi)
    over = []
    for i, ts in enumerate(switches[:2]):
        seg = d[(t >= ts) & (t <= (switches[i + 1] if i + 1 < len(switches) else t_end))]
        over.append(float(np.max(np.abs(seg)) - deg) if seg.size else math.nan)
    return {"t": t, "psi_deg": d, "rudder_deg": np.degrees(dr), "switches": switches,
            "overshoot_deg": over}  # fmt: skip


def table() -> list[list[str]]:
    from toolkit.plant import HULLS

    rows = []
    for name, h in HULLS.items():
        for u0 in SPEEDS:
            full = steady_turn(name, u0, h.max_rudder)
            zero = steady_turn(name, u0, 0.0)
            z = zigzag(name, u0)
            ov = z["overshoot_deg"] + [math.nan] * (2 - len(z["overshoot_deg"]))
            t1 = f"{z['switches'][0]:.1f}" if z["switches"] else "never"
            rows.append([
                f"`{name}`", f"{u0:.1f}", f"{math.degrees(h.max_rudder):.1f}",
                f"{full[0]:.2f}", f"{full[1]:.1f}",
                "straight" if not math.isfinite(zero[1]) else f"{zero[1]:.1f} ({zero[0]:.2f} deg/s)",
                t1, f"{ov[0]:.1f}", f"{ov[1]:.1f}",
            ])  # fmt: skip
    return rows


def figure(dpi: int = 90) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from toolkit.plant import HULLS

    fig, axes = plt.subplots(1, 3, figsize=(14.0, 5.2), gridspec_kw={"width_ratios": [1.2, 1, 1]})
    colors = dict(zip(HULLS, ("tab:blue", "tab:orange", "tab:green")))
    for name, h in HULLS.items():
        c = colors[name]
        full = turn_path(name, 1.0, h.max_rudder, 90.0)
        zero = turn_path(name, 1.0, 0.0, 90.0)
        zero = zero[zero[:, 1] <= 30.0]  # a straight run is cut at x = 30 m
        axes[0].plot(full[:, 1], full[:, 2], color=c, label=f"{name}, full rudder")
        axes[0].plot(zero[:, 1], zero[:, 2], color=c, ls="--", label=f"{name}, zero rudder")
        z = zigzag(name, 1.0)
        axes[1].plot(z["t"], z["psi_deg"], color=c, label=name)
        axes[2].plot(z["t"], z["rudder_deg"], color=c, label=name)
    axes[0].set_aspect("equal")
    axes[0].set_xlabel("x (m)")
    axes[0].set_ylabel("y (m)")
    axes[0].set_title("turning circles from 1 m/s (open loop)", fontsize=10)
    axes[0].set_xlim(-20.0, 32.0)
    axes[0].legend(fontsize=6.5, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2)
    axes[1].axhline(ZIGZAG_DEG, color="grey", lw=0.6)
    axes[1].axhline(-ZIGZAG_DEG, color="grey", lw=0.6)
    axes[1].set_xlabel("t (s)")
    axes[1].set_ylabel("heading (deg)")
    axes[1].set_title("10/10 zig-zag at 1 m/s: heading", fontsize=10)
    axes[1].legend(fontsize=7)
    axes[2].set_xlabel("t (s)")
    axes[2].set_ylabel("rudder (deg)")
    axes[2].set_title("10/10 zig-zag: rudder", fontsize=10)
    fig.tight_layout()
    data = png_bytes(fig, dpi=dpi)
    plt.close(fig)
    return data


def render() -> str:
    from toolkit.plant import HULLS

    src = [[f"`{n}`", h.source] for n, h in HULLS.items()]
    return "\n".join(
        [
            "<!-- generated by `python -m studies.manoeuvres`; do not edit -->\n",
            "Coefficient sets (`[vehicle] hull`):\n",
            markdown_table(["hull", "source"], src),
            "Open-loop manoeuvres (thrust trimmed for the approach speed and held; radius "
            "`U / |r|` of the steady turn after 120 s; zero rudder with a 1e-4 rad/s yaw-rate "
            "seed; 10/10 zig-zag: time to the first rudder switch and the first and second "
            "overshoot angles):\n",
            markdown_table(
                [
                    "hull",
                    "u0 (m/s)",
                    "rudder limit (deg)",
                    "full-rudder r (deg/s)",
                    "full-rudder radius (m)",
                    "zero-rudder radius (m)",
                    "zig-zag 1st switch (s)",
                    "1st overshoot (deg)",
                    "2nd overshoot (deg)",
                ],
                table(),
            ),
        ]
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/generated/manoeuvres.md")
    ap.add_argument("--figure", default="docs/img/manoeuvres.png")
    args = ap.parse_args(argv)
    from studies.atomic import check_output_file

    check_output_file(args.out, "--out")
    check_output_file(args.figure, "--figure")
    text = render()
    write_text_atomic(Path(args.out), text)
    write_bytes_atomic(Path(args.figure), figure())
    print(text)
    return 0


if __name__ == "__main__":
    from studies.entry import module_main

    raise SystemExit(module_main("studies.manoeuvres", main))

"""Standard manoeuvres of the Eq. (2) plant for each hull coefficient set: turning circles and
the 10/10 zig-zag, the tests a naval architect reads first.

    python -m studies.manoeuvres

writes ``docs/generated/manoeuvres.md`` (the table) and ``docs/img/manoeuvres.png`` (the turning
circles at full and zero rudder, and the zig-zag time histories). Every run is open loop (no
heading controller): the propeller thrust is trimmed for the approach speed
(:func:`toolkit.plant.straight_drag`) and held, the rudder is held (turning circle) or switched (zig-zag), and the
hull (:data:`toolkit.plant.HULLS`) is integrated by the plant's own RK4 at 20 ms. The turn of
``remus100-fossen`` is shown beside Fossen's own 6-DOF simulator at the same inputs
(:data:`FOSSEN_6DOF`, reference numbers as data: his code is not a dependency).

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
from toolkit.plant import straight_drag

H = 0.02  #: integration step, s
SPEEDS = (1.0, 1.5)  #: approach speeds of the table, m/s
ZIGZAG_DEG = 10.0

#: Fossen's own REMUS 100 in his full 6-DOF simulator, steady turn at full rudder (15 deg,
#: stern planes 0), per approach speed (m/s): ``(rpm, r deg/s, radius m, roll deg)``.
#: Source: PythonVehicleSimulator ``vehicles/remus100.py`` at
#: :data:`toolkit.plant.FOSSEN_REMUS100_VERSION`, run by a scratch script (not in this
#: repository): his ``remus100()`` class, ``dynamics`` and ``gnc.attitudeEuler`` as his
#: ``mainLoop.simulate`` calls them (forward Euler, 0.02 s); the propeller rpm bisected so that
#: the straight run settles at the speed after 150 s, then the rudder at its limit for 400 s (600 s at 0.5 m/s);
#: radius ``|(u, v)| / |r|`` at the end. His propeller is held at that rpm (its thrust rises as
#: the turn slows the vehicle); ours holds the thrust.
FOSSEN_6DOF = {
    0.5: (308.0, 0.856, 33.01, 0.09),
    1.0: (599.3, 2.359, 23.90, 0.40),
    1.5: (896.2, 4.040, 20.91, 0.96),
    2.0: (1194.5, 5.790, 19.44, 1.79),
}
#: The same run of the 2022 version of his ``remus100.py`` (commit 3d9e9b7, 2022-05-09: one
#: rudder fin of 0.005 m^2 with a 30 deg limit, yaw damping decayed as exp(-3 U)), the
#: version the former ``remus100-fossen`` set reduced, at 1.5 m/s (same scratch script).
FOSSEN_6DOF_2022 = (896.2, 4.530, 18.40, 4.33)


def former_fossen_set() -> object:
    """The ``remus100-fossen`` set as it was before the strip integral was used (his 2022
    rudder, the added-mass Coriolis ``X_vr = -Y_vd``, ``Y_ur = X_ud``, the cross-flow drag as
    ``Y_vv v|v|`` and ``N_rr r|r|``, no linear yaw damping, no rudder drag)."""
    import dataclasses

    from toolkit.plant import REMUS100_FOSSEN as F
    from toolkit.plant import RHO_FOSSEN

    y_d = 0.5 * RHO_FOSSEN * 0.10 * 0.05 * 0.5
    return dataclasses.replace(
        F, name="remus100-fossen-former", strip_length=0.0, X_vr=-F.Y_vd, Y_ur=F.X_ud,
        Y_uudr=y_d, N_uudr=-0.8 * y_d, max_rudder=math.radians(30.0), N_r=0.0, X_uudd=0.0,
        X_u=0.0, Y_v=0.0,
    )  # fmt: skip


def hull_turn(hull: object, u0: float, t_end: float = 120.0) -> tuple[float, float]:
    """``(|r| deg/s, radius m)`` of the open-loop full-rudder turn of a hull object."""
    from toolkit.plant import Eq2Plant, HullCoefficients, VehicleModelSpec
    from toolkit.vehicle import VehicleParams

    assert isinstance(hull, HullCoefficients)
    p = Eq2Plant(VehicleParams(max_speed=3.0), VehicleModelSpec(plant="eq2"), hull=hull)
    thrust = straight_drag(hull, u0)
    s = (0.0, 0.0, 0.0, u0, 0.0, 1e-4)
    for k in range(round(t_end / H)):
        s = p.rk4(s, thrust, hull.max_rudder, k * H, H)
    return abs(math.degrees(s[5])), math.hypot(s[3], s[4]) / abs(s[5])


def decomposition_rows(u0: float = 1.5) -> list[list[str]]:
    """From the former reduction to the present one, one term at a time, at ``u0``."""
    import dataclasses

    from toolkit.plant import REMUS100_FOSSEN as F

    h = former_fossen_set()
    former = "former: cross-flow as `Y_vv`, `N_rr` (pure sway, pure yaw); 2022 rudder 0.005 m², 30°"
    steps = [(former, h, None)]
    h = dataclasses.replace(h, strip_length=F.strip_length)
    steps.append(("+ the strip integral itself", h, FOSSEN_6DOF_2022))
    h = dataclasses.replace(h, X_vr=0.0, Y_ur=0.0)
    steps.append(("− added-mass Coriolis `X_vr`, `Y_ur` (his C_A(1,6), C_A(2,6) = 0)", h, None))
    h = dataclasses.replace(h, Y_uudr=F.Y_uudr, N_uudr=F.N_uudr, max_rudder=F.max_rudder)
    steps.append(("+ his present rudder: two fins, 0.0133 m², 15°", h, None))
    h = dataclasses.replace(h, N_r=F.N_r)
    steps.append(("+ linear yaw damping `N_r = −M66 / T_yaw` (1 s)", h, None))
    h = dataclasses.replace(h, X_uudd=F.X_uudd)
    steps.append(("+ rudder drag `X_uudd`", h, None))
    h = dataclasses.replace(h, X_u=F.X_u, Y_v=F.Y_v, name=F.name)
    steps.append(("+ low-speed `X_u`, `Y_v` = `remus100-fossen`", h, FOSSEN_6DOF[u0]))
    assert h == F, "the decomposition must end at the set"
    rows = []
    for label, hull, ref in steps:
        rate, radius = hull_turn(hull, u0)
        his = "" if ref is None else f"{ref[1]:.2f} deg/s, {ref[2]:.1f} m"
        rows.append([label, f"{rate:.2f}", f"{radius:.1f}", his])
    return rows


def _plant(hull: str):
    from toolkit.plant import Eq2Plant, VehicleModelSpec
    from toolkit.vehicle import VehicleParams

    return Eq2Plant(VehicleParams(max_speed=3.0), VehicleModelSpec(plant="eq2", hull=hull))  # type: ignore[arg-type]


def turn_path(hull: str, u0: float, rudder: float, t_end: float = 120.0) -> np.ndarray:
    """States ``(t, x, y, psi, u, v, r)`` of an open-loop turn, shape ``(n, 7)``."""
    p = _plant(hull)
    thrust = straight_drag(p.hull, u0)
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
    thrust = straight_drag(p.hull, u0)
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


def fossen_rows() -> list[list[str]]:
    """Our ``remus100-fossen`` reduction beside Fossen's 6-DOF simulator (:data:`FOSSEN_6DOF`)."""
    from toolkit.plant import HULLS

    h = HULLS["remus100-fossen"]
    rows = []
    for u0, (rpm, r_ref, radius_ref, roll) in FOSSEN_6DOF.items():
        rate, radius = steady_turn("remus100-fossen", u0, h.max_rudder)
        rows.append([
            f"{u0:.1f}", f"{math.degrees(h.max_rudder):.0f}", f"{rate:.2f}", f"{radius:.1f}",
            f"{r_ref:.2f}", f"{radius_ref:.1f}", f"{rpm:.0f}", f"{roll:.2f}",
            f"{rate / r_ref - 1:+.1%}", f"{radius / radius_ref - 1:+.1%}",
        ])  # fmt: skip
    return rows


def figure(dpi: int = 90) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from toolkit.plant import HULLS

    fig, axes = plt.subplots(1, 3, figsize=(14.0, 6.0), gridspec_kw={"width_ratios": [1.2, 1, 1]})
    colors = dict(zip(HULLS, ("tab:blue", "tab:orange", "tab:green")))
    for name, h in HULLS.items():
        c = colors[name]
        full = turn_path(name, 1.0, h.max_rudder, 180.0)
        zero = turn_path(name, 1.0, 0.0, 180.0)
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
    axes[0].set_xlim(-30.0, 32.0)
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
            "`remus100-fossen` beside Fossen's own simulator at the same inputs (full rudder "
            "from a straight run at `u0`; his: the full 6-DOF `remus100.py` of "
            "PythonVehicleSimulator, propeller at the rpm that holds `u0`, numbers recorded as "
            "data in `studies/manoeuvres.py` `FOSSEN_6DOF`; ours: the planar reduction, thrust "
            "held):\n",
            markdown_table(
                [
                    "u0 (m/s)",
                    "rudder (deg)",
                    "ours r (deg/s)",
                    "ours radius (m)",
                    "Fossen 6-DOF r (deg/s)",
                    "Fossen radius (m)",
                    "his rpm",
                    "his roll (deg)",
                    "r, ours vs his",
                    "radius, ours vs his",
                ],
                fossen_rows(),
            ),
            "Where the former factor of 2.6 went: from the former reduction to this one, one "
            "term at a time (full rudder from 1.5 m/s, thrust held; the right column is "
            "Fossen's 6-DOF simulator of the version that term set matches):\n",
            markdown_table(
                ["reduction", "r (deg/s)", "radius (m)", "Fossen 6-DOF at the same inputs"],
                decomposition_rows(),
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

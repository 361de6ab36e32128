"""The simulated vehicle ("plant"): the paper's Eq. (1) lags, or its Eq. (2) 3-DOF dynamics.

The paper states two vehicle models (Section 2): the first-order lags of Eq. (1), which its
simulations and every planner here use for prediction, and the surge/sway/yaw dynamics of
Eq. (2),

.. math::

    \\dot u - r v = X / m, \\qquad \\dot v + r u = Y / m, \\qquad \\dot r = N / I_z,

with the forces ``X, Y, N`` "unknown parameters". :class:`Eq2Plant` gives them the published
hydrodynamic model of a real vehicle, the REMUS 100 of Prestero (2001), *Verification of a
six-degree of freedom simulation model for the REMUS autonomous underwater vehicle* (MIT/WHOI
thesis), reduced to the horizontal plane (``w = p = q = 0``, ``z`` fixed): rigid body plus added
mass, Coriolis and centripetal terms, linear (body and fin lift) and quadratic (cross-flow)
damping, and rudder forces. In the body frame, with ``x_g = y_g = 0``,

.. math::

    (m - X_{\\dot u}) \\dot u &= X_{u|u|} u|u| + (X_{vr} + m) v r + X_{rr} r^2 + X_{prop} \\\\
    (m - Y_{\\dot v}) \\dot v - Y_{\\dot r} \\dot r &= Y_{v|v|} v|v| + Y_{r|r|} r|r|
        + (Y_{ur} - m) u r + Y_{uv} u v + Y_\\delta \\\\
    -N_{\\dot v} \\dot v + (I_z - N_{\\dot r}) \\dot r &= N_{v|v|} v|v| + N_{r|r|} r|r|
        + N_{ur} u r + N_{uv} u v + N_\\delta

(Prestero's Eq. 3.x with his "combined" coefficients, which already hold the added-mass
Coriolis and Munk-moment terms), plus, for a hull that has them (Fossen's REMUS 100,
``remus100-fossen``), a linear yaw damping ``N_r r``, low-speed linear damping ``X_u u``, ``Y_v
v`` decayed as ``exp(-c |(u, v)|)``, the rudder's drag ``X_{uu\\delta\\delta} u^2 \\delta^2``
and, in place of ``Y_{v|v|}``, ``Y_{r|r|}``, ``N_{v|v|}``, ``N_{r|r|}``, the cross-flow drag
integral of strip theory itself (:func:`strip_crossflow_forces`; :func:`hull_forces` is the
right-hand side), and the kinematics
``dx/dt = u cos psi - v sin psi + c_x``, ``dy/dt = u sin psi + v cos psi + c_y``,
``dpsi/dt = r``.

Frames. Prestero writes the model in NED axes (``y`` to starboard, ``psi`` clockwise); this
project's frame has ``psi`` counter-clockwise from +x and the body ``y`` axis to port. For a
port-starboard symmetric hull the planar equations are unchanged by the reflection
``y -> -y`` (``v, r, Y, N`` all change sign), so the coefficients apply as published; only the
rudder terms change sign, and here a positive rudder angle ``delta`` turns the vehicle to port
(counter-clockwise): ``Y_delta = -Y_{uu delta} u^2 delta``, ``N_delta = -N_{uu delta} u^2 delta``.

Current. ``u, v`` are velocities *relative to the water*; the current ``c(x, y, t)`` (earth
frame) enters only the kinematics. This is exact for a uniform, constant current (Fossen 2011,
Section 10.3) and the usual approximation for one that varies slowly in space and time.

Control. A digital controller, updated at every simulator sub-step (``dt / substeps``) and held
in between, follows the planner's commanded speed and heading: a PI loop with drag feed-forward
on the propeller thrust, and a PID loop with yaw-rate damping on the rudder, both saturated at
stated actuator limits (integrators frozen while saturated: anti-windup by clamping). The ODE is
integrated with the classical RK4 scheme, ``rk4_steps`` steps per sub-step;
``tests/test_plant.py`` checks it against ``scipy.integrate.solve_ivp`` (DOP853, tight
tolerances) over 60 s and against the model's steady turn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from functools import cache
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from toolkit.ops import NUMPY, wrap_angle
from toolkit.vehicle import VehicleParams, VehicleState, initial_rates, rollout

__all__ = [
    "REMUS100",
    "ControllerSpec",
    "CurrentSpec",
    "Eq1Plant",
    "Eq2Plant",
    "HullCoefficients",
    "PlantDiverged",
    "PlantStep",
    "VehicleModelSpec",
    "make_plant",
]


@dataclass(frozen=True, kw_only=True)
class HullCoefficients:
    """Planar hydrodynamic coefficients of an AUV (SI units; NED sign convention as published).

    Names follow Prestero (2001): ``X_uu`` is :math:`X_{u|u|}`, ``Y_uudr`` is
    :math:`Y_{uu\\delta_r}`, ``X_ud`` is the added mass :math:`X_{\\dot u}`, and so on.
    """

    name: str
    source: str
    m: float  # kg, mass (W = 299 N)
    Iz: float  # kg m^2, yaw moment of inertia
    X_ud: float  # kg, added mass in surge
    Y_vd: float  # kg, added mass in sway
    Y_rd: float  # kg m / rad, added mass cross term
    N_vd: float  # kg m, added mass cross term
    N_rd: float  # kg m^2 / rad, added mass in yaw
    X_uu: float  # kg / m, axial drag
    X_vr: float  # kg / rad, added-mass cross term
    X_rr: float  # kg m / rad, added-mass cross term
    Y_vv: float  # kg / m, cross-flow drag
    Y_rr: float  # kg m / rad^2, cross-flow drag
    Y_ur: float  # kg / rad, added mass cross term and fin lift
    Y_uv: float  # kg / m, body lift and fin lift
    Y_uudr: float  # kg / (m rad), rudder lift
    N_vv: float  # kg, cross-flow drag
    N_rr: float  # kg m^2 / rad^2, cross-flow drag
    N_ur: float  # kg m / rad, added mass cross term and fin lift
    N_uv: float  # kg, body and fin lift and Munk moment
    N_uudr: float  # kg / rad, rudder lift moment
    max_rudder: float  # rad, rudder deflection limit
    max_thrust_n: float = 10.0  # N, propeller thrust limit (Prestero: an assumption, ~2.5 m/s)
    # Terms of Fossen's REMUS 100 that Prestero's form does not have (zero: absent).
    X_u: float = 0.0  # kg / s, low-speed linear surge damping, times exp(-lowspeed_decay U)
    Y_v: float = 0.0  # kg / s, low-speed linear sway damping, times exp(-lowspeed_decay U)
    lowspeed_decay: float = 0.0  # s / m, decay of X_u, Y_v with the speed U = |(u, v)|
    N_r: float = 0.0  # kg m^2 / (s rad), linear yaw damping (not decayed)
    X_uudd: float = 0.0  # kg / (m rad^2), rudder drag X = X_uudd u^2 delta^2
    # Cross-flow drag by strip theory over the hull (strip_length > 0): the integral itself,
    # not its pure-sway / pure-yaw coefficients (see strip_crossflow_forces); Y_vv, Y_rr, N_vv,
    # N_rr are then not used by the plant (they keep the integral's pure-motion values).
    strip_length: float = 0.0  # m
    strip_draft: float = 0.0  # m, the strip's height (the hull diameter)
    strip_cd: float = 0.0  # 2-D cross-flow drag coefficient of a strip

    def __post_init__(self) -> None:
        bad = [f.name for f in fields(self) if f.name not in ("name", "source")
               and not math.isfinite(getattr(self, f.name))]  # fmt: skip
        if bad:
            raise ValueError(f"HullCoefficients {self.name!r}: {bad[0]} must be finite, "
                             f"got {getattr(self, bad[0])!r}")  # fmt: skip
        for name in ("m", "Iz", "max_rudder", "max_thrust_n"):
            if not getattr(self, name) > 0.0:
                raise ValueError(
                    f"HullCoefficients {self.name!r}: {name} must be > 0, got {getattr(self, name)!r}"
                )
        for name in ("X_u", "Y_v", "N_r", "X_uudd"):
            if getattr(self, name) > 0.0:
                raise ValueError(
                    f"HullCoefficients {self.name!r}: {name} is a damping and must be <= 0, got "
                    f"{getattr(self, name)!r}"
                )
        for name in ("lowspeed_decay", "strip_length", "strip_draft", "strip_cd"):
            if getattr(self, name) < 0.0:
                raise ValueError(
                    f"HullCoefficients {self.name!r}: {name} must be >= 0, got {getattr(self, name)!r}"
                )
        if self.strip_length > 0.0 and not (self.strip_draft > 0.0 and self.strip_cd > 0.0):
            raise ValueError(
                f"HullCoefficients {self.name!r}: strip_length > 0 needs strip_draft > 0 and "
                f"strip_cd > 0, got {self.strip_draft!r}, {self.strip_cd!r}"
            )
        if self.N_uudr == 0.0:
            raise ValueError(
                f"HullCoefficients {self.name!r}: N_uudr must be non-zero (the heading "
                "controller turns its commanded moment into a rudder angle through it)"
            )
        if np.any(np.linalg.eigvalsh(0.5 * (self.mass_matrix + self.mass_matrix.T)) <= 0.0):
            raise ValueError(
                f"HullCoefficients {self.name!r}: the rigid-body plus added mass matrix must be "
                f"positive definite (m - X_ud, m - Y_vd, Iz - N_rd and the cross terms), got "
                f"{self.mass_matrix.tolist()}"
            )

    @property
    def mass_matrix(self) -> np.ndarray:
        """The 3x3 rigid-body plus added mass matrix of ``(u, v, r)``."""
        return np.array(
            [
                [self.m - self.X_ud, 0.0, 0.0],
                [0.0, self.m - self.Y_vd, -self.Y_rd],
                [0.0, -self.N_vd, self.Iz - self.N_rd],
            ]
        )


#: REMUS 100, Prestero (2001), Tables 4.1-4.2 (mass properties) and the combined nonlinear
#: force and moment coefficients of his Chapter 4. Some transcriptions of the thesis give
#: Y_vv and N_rr ten times smaller (-131 kg/m, -9.4 kg m^2); with those the hull settles into
#: a 1.1 m steady turn at any rudder angle (its linearised sway-yaw dynamics are unstable and
#: the weak cross-flow damping cannot bound them), which contradicts the REMUS's known
#: straight-line behaviour; the thesis values kept here give a 6 m turn at full rudder
#: (``tests/test_plant.py``, ``docs/vehicle.md``). With zero rudder this hull, too, settles
#: into a steady turn (about 13 m radius at 1 m/s): it is yaw-unstable open loop and only its
#: heading controller keeps it straight.
REMUS100 = HullCoefficients(
    name="remus100",
    source="Prestero (2001), MIT/WHOI thesis, REMUS 100 combined coefficients (Chapter 4)",
    m=30.48,
    Iz=3.45,
    X_ud=-0.93,
    Y_vd=-35.5,
    Y_rd=1.93,
    N_vd=1.93,
    N_rd=-4.88,
    X_uu=-1.62,
    X_vr=35.5,
    X_rr=-1.93,
    Y_vv=-1310.0,
    Y_rr=0.632,
    Y_ur=5.22,
    Y_uv=-28.6,
    Y_uudr=9.64,
    N_vv=-3.18,
    N_rr=-94.0,
    N_ur=-2.00,
    N_uv=-24.0,
    N_uudr=-6.15,
    max_rudder=math.radians(13.6),
)

#: Water density of Fossen's REMUS 100 model, kg/m^3.
RHO_FOSSEN = 1026.0
#: Hoerner's 2-D cross-flow drag coefficient of a circular section (B / 2T = 0.5), from the
#: digitised curve of Fossen's MSS ``Hoerner.m`` (Leite et al. 1998), linearly interpolated.
CD_CROSSFLOW_CIRCLE = 1.2108 + (0.5 - 0.4933) / (0.5585 - 0.4933) * (1.0836 - 1.2108)


def strip_crossflow(length: float, diameter: float, cd: float, rho: float = RHO_FOSSEN,
                    n: int = 20) -> tuple[float, float]:  # fmt: skip
    """``(Y_vv, N_rr)`` of the cross-flow drag integrals by strip theory.

    Fossen's ``crossFlowDrag`` (MSS, and ``gnc.crossFlowDrag`` of his Python toolbox) sums
    ``-1/2 rho T C_d |v + x r| (v + x r) dx`` over the ``n + 1`` strip points ``x = -L/2,
    -L/2 + dx, ..., L/2`` with ``dx = L / n``; for pure sway and pure yaw that is ``Y_vv v|v|``
    and ``N_rr r|r|`` with the coefficients returned here (``Y_rr`` and ``N_vv`` vanish by
    symmetry).
    """
    dx = length / n
    x = -0.5 * length + dx * np.arange(n + 1)
    k = -0.5 * rho * diameter * cd * dx
    return float(k * (n + 1)), float(k * np.sum(x * x * np.abs(x)))


#: Strip points of Fossen's ``crossFlowDrag``: ``STRIP_N + 1`` points ``x = -L/2 + i L/STRIP_N``.
STRIP_N = 20


@cache
def _strip_sums(length: float) -> tuple[tuple[float, ...], tuple[tuple[float, ...], ...]]:
    """Strip points ``x_i`` and the prefix sums ``P_j[k] = sum_{i<k} x_i^j``, ``j = 0..3``."""
    dx = length / STRIP_N
    xs = tuple(-0.5 * length + dx * i for i in range(STRIP_N + 1))
    pre = []
    for j in range(4):
        acc, col = 0.0, [0.0]
        for x in xs:
            acc += x**j
            col.append(acc)
        pre.append(tuple(col))
    return xs, tuple(pre)


def strip_crossflow_forces(hull: HullCoefficients, v: float, r: float) -> tuple[float, float]:
    """Sway force (N) and yaw moment (N m) of the cross-flow drag integral, by strip theory.

    Fossen's ``crossFlowDrag``: with ``w_i = v + x_i r`` the cross-flow at the strip points
    ``x_i`` (:data:`STRIP_N` + 1 of them over ``strip_length``) and ``k = -1/2 rho T C_d dx``,

    .. math:: Y = k \\sum_i |w_i| w_i, \\qquad N = k \\sum_i x_i |w_i| w_i .

    In a turn, sway and yaw both act: ``N`` then holds the term ``2 k v r sum x_i^2 sign``,
    which the pure-sway and pure-yaw coefficients of :func:`strip_crossflow` (``Y_vv v|v|``,
    ``N_rr r|r|``) do not have and which dominates the yaw damping of a steady turn. Computed
    in closed form: ``w`` is linear in ``x``, so it changes sign once, at ``x* = -v/r``, and
    each side is a polynomial in ``x`` summed from prefix sums (equal to the direct sum,
    :func:`strip_crossflow_sum`, to rounding; ``tests/test_plant_fossen.py``).
    """
    L = hull.strip_length
    dx = L / STRIP_N
    k = -0.5 * RHO_FOSSEN * hull.strip_draft * hull.strip_cd * dx
    _, (p0, p1, p2, p3) = _strip_sums(L)
    n1 = STRIP_N + 1
    vv, vr, rr = v * v, 2.0 * v * r, r * r
    if r == 0.0:
        s = k * math.copysign(1.0, v) if v != 0.0 else 0.0
        return s * vv * p0[n1], s * (vv * p1[n1] + vr * p2[n1])
    # i = number of strip points with x < x* = -v / r (NaN: 0, the sums stay NaN)
    t = (-v / r + 0.5 * L) / dx
    i = 0 if not t > 0.0 else n1 if t >= n1 else min(math.ceil(t), n1)
    # Upper part (x >= x*): w has the sign of r; lower part the opposite.
    lo0, lo1, lo2, lo3 = p0[i], p1[i], p2[i], p3[i]
    up0, up1, up2, up3 = p0[n1] - lo0, p1[n1] - lo1, p2[n1] - lo2, p3[n1] - lo3
    sg = k * math.copysign(1.0, r)
    y = sg * ((vv * up0 + vr * up1 + rr * up2) - (vv * lo0 + vr * lo1 + rr * lo2))
    n = sg * ((vv * up1 + vr * up2 + rr * up3) - (vv * lo1 + vr * lo2 + rr * lo3))
    return y, n


def strip_crossflow_sum(xp: Any, hull: HullCoefficients, v: Any, r: Any) -> tuple[Any, Any]:
    """:func:`strip_crossflow_forces` as Fossen writes it, the direct sum over the strip
    points, on any backend with ``fabs`` (``math``, numpy, CasADi)."""
    xs, _ = _strip_sums(hull.strip_length)
    k = -0.5 * RHO_FOSSEN * hull.strip_draft * hull.strip_cd * hull.strip_length / STRIP_N
    y = n = 0.0
    for x in xs:
        w = v + x * r
        q = xp.fabs(w) * w
        y = y + k * q
        n = n + k * x * q
    return y, n


def hull_forces(
    xp: Any, hull: HullCoefficients, u: Any, v: Any, r: Any, thrust: Any, rudder: Any
) -> tuple[Any, Any, Any]:
    """The right-hand sides ``X, Y, N`` of the Eq. (2) plant (module docstring), on a backend
    ``xp`` with ``fabs``, ``exp`` and ``sqrt`` (``math`` for the simulator: the strip integral
    in closed form; CasADi or numpy: the direct sum). Terms a hull does not have are zero."""
    h = hull
    uu = u * u
    # (The operations of Prestero's hull in the order they always had: bitwise the same plant.)
    fx = h.X_uu * u * xp.fabs(u) + (h.X_vr + h.m) * v * r + h.X_rr * r * r + thrust
    if h.strip_length > 0.0:
        yc, nc = (strip_crossflow_forces(h, v, r) if xp is math
                  else strip_crossflow_sum(xp, h, v, r))  # fmt: skip
    else:
        yc = h.Y_vv * v * xp.fabs(v) + h.Y_rr * r * xp.fabs(r)
        nc = h.N_vv * v * xp.fabs(v) + h.N_rr * r * xp.fabs(r)
    fy = yc + (h.Y_ur - h.m) * u * r + h.Y_uv * u * v - h.Y_uudr * uu * rudder
    fn = nc + h.N_ur * u * r + h.N_uv * u * v - h.N_uudr * uu * rudder
    if h.X_u != 0.0 or h.Y_v != 0.0:
        low = xp.exp(-h.lowspeed_decay * xp.sqrt(uu + v * v))
        fx = fx + h.X_u * low * u
        fy = fy + h.Y_v * low * v
    if h.N_r != 0.0:
        fn = fn + h.N_r * r
    if h.X_uudd != 0.0:
        fx = fx + h.X_uudd * uu * rudder * rudder
    return fx, fy, fn


def straight_drag(hull: HullCoefficients, u: float) -> float:
    """The thrust (N) that holds the straight run at surge speed ``u`` (m/s)."""
    low = math.exp(-hull.lowspeed_decay * abs(u)) if hull.X_u != 0.0 else 0.0
    return -(hull.X_uu * u * abs(u) + hull.X_u * low * u)


def _strip_set() -> HullCoefficients:
    yvv, nrr = strip_crossflow(1.6, 0.19, CD_CROSSFLOW_CIRCLE)
    return replace(
        REMUS100,
        name="remus100-strip",
        source=(
            "Prestero (2001) with the cross-flow drag Y_vv, N_rr of strip theory (Fossen's "
            "crossFlowDrag: L = 1.6 m, d = 0.19 m, Hoerner C_d = 1.198, rho = 1026 kg/m^3)"
        ),
        Y_vv=yvv,
        N_rr=nrr,
    )


#: The version of Fossen's ``remus100.py`` this set reduces (PythonVehicleSimulator, commit
#: 7e1db8e of 2025-01-15, the newest; the same model since 2024-02-13).
FOSSEN_REMUS100_VERSION = "cybergalactic/PythonVehicleSimulator@7e1db8e (2025-01-15)"


def _fossen_set() -> HullCoefficients:
    """Fossen's REMUS 100 (PythonVehicleSimulator ``vehicles/remus100.py``,
    :data:`FOSSEN_REMUS100_VERSION`; Fossen 2021, Section 8.4.2), reduced to the horizontal
    plane (``w = p = q = 0``, roll and pitch held at zero).

    Rigid body: a prolate spheroid of ``a = L/2 = 0.8 m``, ``b = d/2 = 0.095 m`` in water
    (``m = 4/3 pi rho a b^2``, ``I_z = m (a^2 + b^2) / 5``). Added mass: Lamb's k-factors
    (``X_ud = -k1 m``, ``Y_vd = -k2 m``, ``N_rd = -k' I_z``). Added-mass Coriolis: none in the
    horizontal plane (Fossen zeroes ``C_A`` at (1,6), (2,6), (6,1), (6,2): the Munk moment and
    the ``v r``, ``u r`` terms), so ``X_vr = Y_ur = N_uv = N_ur = 0``; the rigid-body terms
    ``m v r``, ``-m u r`` are the plant's. Axial drag ``X_uu = -1/2 rho C_d pi b^2`` with Allen
    et al.'s ``C_d = 0.42``. Cross-flow drag: his strip integral itself
    (:func:`strip_crossflow_forces`, ``L = 1.6 m``, ``T = d``, Hoerner's ``C_d``); ``Y_vv``,
    ``N_rr`` hold its pure-sway and pure-yaw values for tables. Linear damping
    ``D = diag(M11 / T_surge, M22 / T_sway, M66 / T_yaw)`` with ``T_surge = T_sway = 20 s``
    decayed as ``exp(-3 U)`` and ``T_yaw = 1 s`` not decayed (``N_r = -M66``). No hull lift in
    the horizontal plane (his lift acts on the angle of attack ``atan2(w, u)`` only). Tail
    rudder: two fins of ``S_fin = 0.00665 m^2`` (``A_r = 0.0133 m^2``), ``C_L = 0.5``, at
    ``x_r = -L/2``, limit 15 deg: ``Y_uudr = 1/2 rho A_r C_L`` (signed as Prestero's: Fossen's
    rudder angle has the opposite sign), ``N_uudr = -a Y_uudr``, drag ``X_uudd = -1/2 rho
    A_r C_L``. Left out (measured in ``docs/vehicle.md``): his propeller model (the plant
    takes thrust; the thrust limit is the drag at his stated 2.5 m/s top speed), the actuator
    lags, the speed ``|(u, v)|`` in his axial drag and rudder terms (ours: ``u``), and roll,
    pitch and heave.
    """
    rho, L, d = RHO_FOSSEN, 1.6, 0.19
    a, b = L / 2, d / 2
    m = 4.0 / 3.0 * math.pi * rho * a * b * b
    iz = m * (a * a + b * b) / 5.0
    e = math.sqrt(1.0 - (b / a) ** 2)
    log = math.log((1.0 + e) / (1.0 - e))
    alpha0 = 2.0 * (1.0 - e * e) / e**3 * (0.5 * log - e)
    beta0 = 1.0 / (e * e) - (1.0 - e * e) / (2.0 * e**3) * log
    k1 = alpha0 / (2.0 - alpha0)
    k2 = beta0 / (2.0 - beta0)
    kp = (
        e**4 * (beta0 - alpha0) / ((2.0 - e * e) * (2.0 * e * e - (2.0 - e * e) * (beta0 - alpha0)))
    )
    yvv, nrr = strip_crossflow(L, d, CD_CROSSFLOW_CIRCLE)
    x_uu = -0.5 * rho * 0.42 * math.pi * b * b
    area_r, cl_r = 2 * 0.00665, 0.5
    y_d = 0.5 * rho * area_r * cl_r
    return HullCoefficients(
        name="remus100-fossen",
        source=(
            "Fossen (2021), Handbook, Section 8.4.2, and his PythonVehicleSimulator "
            f"remus100.py ({FOSSEN_REMUS100_VERSION}; geometry-based: spheroid, Lamb's "
            "k-factors, strip-theory cross-flow integral, linear yaw damping, no Munk moment, "
            "two-fin tail rudder at 15 deg), horizontal plane"
        ),
        m=m, Iz=iz, X_ud=-k1 * m, Y_vd=-k2 * m, Y_rd=0.0, N_vd=0.0, N_rd=-kp * iz,
        X_uu=x_uu, X_vr=0.0, X_rr=0.0, Y_vv=yvv, Y_rr=0.0, Y_ur=0.0, Y_uv=0.0,
        Y_uudr=y_d, N_vv=0.0, N_rr=nrr, N_ur=0.0, N_uv=0.0, N_uudr=-a * y_d,
        max_rudder=math.radians(15.0), max_thrust_n=-x_uu * 2.5**2,
        X_u=-(1.0 + k1) * m / 20.0, Y_v=-(1.0 + k2) * m / 20.0, lowspeed_decay=3.0,
        N_r=-(1.0 + kp) * iz / 1.0, X_uudd=-y_d,
        strip_length=L, strip_draft=d, strip_cd=CD_CROSSFLOW_CIRCLE,
    )  # fmt: skip


REMUS100_STRIP = _strip_set()
REMUS100_FOSSEN = _fossen_set()

#: The coefficient sets ``[vehicle] hull`` names.
HULLS = {h.name: h for h in (REMUS100, REMUS100_STRIP, REMUS100_FOSSEN)}
HullName = Literal["remus100", "remus100-strip", "remus100-fossen"]


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class ControllerSpec(_Spec):
    """Low-level speed and heading controller of the Eq. (2) plant (scenario ``[vehicle.controller]``).

    The heading gains are stated at 1 m/s and scheduled with the surge speed ``q = max(|u|,
    min_rudder_speed)``: every hydrodynamic force of the model scales with ``u^2`` and its
    time scales with ``1/u``, so ``kp q^2``, ``kd q`` and ``ki q^3`` give the same closed-loop
    response in distance travelled at every speed (a 60 deg step overshoots by about 3 deg from
    0.5 to 2 m/s; without the schedule the linearly yaw-unstable hull limit-cycles above
    1.4 m/s). The commanded moment is turned into a rudder angle through the rudder's own
    ``u^2`` gain. Limits are the vehicle's: the rudder limit comes from the hull
    (13.6 deg for the REMUS 100); the thrust limit is an assumption (Prestero gives the thrust
    at 1.5 m/s, 3.86 N; 10 N holds about 2.5 m/s, the REMUS 100's top speed).
    """

    speed_kp: float = Field(default=20.0, ge=0.0, le=1e4, description="N per m/s")
    speed_ki: float = Field(default=4.0, ge=0.0, le=1e4, description="N per m")
    heading_kp: float = Field(default=12.0, ge=0.0, le=1e4, description="N m per rad at 1 m/s")
    heading_ki: float = Field(default=1.0, ge=0.0, le=1e4, description="N m per rad s at 1 m/s")
    heading_kd: float = Field(default=16.0, ge=0.0, le=1e4, description="N m s per rad at 1 m/s")
    max_thrust_n: float | None = Field(
        default=None, gt=0.0, le=1e4, description="N; None: the hull's (10 N for Prestero's)"
    )
    min_thrust_n: float = Field(default=-5.0, le=0.0, ge=-1e4)
    min_rudder_speed: float = Field(
        default=0.3, gt=0.0, le=5.0, description="m/s floor of u in the rudder's u^2 gain"
    )


class CurrentSpec(_Spec):
    """Ocean current (scenario ``[current]``): a uniform flow, optionally sheared and slowly varying.

    .. math::

        c(x, y, t) = s(t) [\\cos\\beta, \\sin\\beta] + \\gamma\\, n \\,
            ((x, y) \\cdot n^{\\perp}), \\qquad
        s(t) = s_0 (1 + a \\sin(2 \\pi t / T))

    ``speed`` ``s_0`` (m/s) flowing *towards* ``direction_deg`` ``beta`` (degrees from +x,
    counter-clockwise); ``amplitude`` ``a`` and ``period_s`` ``T`` vary it in time; ``shear_per_s``
    ``gamma`` adds a linear shear across the flow (``n`` the flow direction, ``n_perp`` its left
    normal: the flow is faster to port of the origin for ``gamma > 0``). ``estimate`` is what the
    AUV knows: ``"none"`` (it does not know there is a current) or ``"true-mean"`` (the uniform
    part ``s_0 [cos beta, sin beta]``) or ``"observer"`` (a Kalman filter's estimate from its
    navigation, updated every planner step: :mod:`toolkit.current_observer`, started at 0, its
    noise the ``observer_*`` fields; it runs even where there is no current, since the AUV
    does not know that). With an estimate, the commanded heading and speed are
    corrected so that the velocity over ground points where the planner asked (crab angle);
    ``drifts_obstacles`` moves obstacles and the target with the uniform part too.

    ``observer_position_std_m`` (m) is the standard deviation of a position fix per axis,
    ``observer_velocity_std`` (m/s) that of a water-relative velocity sample,
    ``observer_process_std`` (m/s per sqrt(s)) the random-walk intensity the filter assumes
    for the current and ``observer_prior_std`` (m/s) its uncertainty at the start.
    """

    speed: float = Field(default=0.0, ge=0.0, le=5.0)
    direction_deg: float = Field(default=0.0, ge=-360.0, le=360.0)
    shear_per_s: float = Field(default=0.0, ge=-1.0, le=1.0)
    amplitude: float = Field(default=0.0, ge=0.0, le=1.0)
    period_s: float = Field(default=600.0, gt=1.0, le=1e6)
    estimate: Literal["none", "true-mean", "observer"] = "none"
    drifts_obstacles: bool = False
    observer_position_std_m: float = Field(default=0.1, gt=0.0, le=100.0)
    observer_velocity_std: float = Field(default=0.02, ge=0.0, le=5.0)
    observer_process_std: float = Field(default=0.01, ge=0.0, le=5.0)
    observer_prior_std: float = Field(default=1.0, gt=0.0, le=10.0)

    @property
    def active(self) -> bool:
        return self.speed > 0.0 or self.shear_per_s != 0.0

    @property
    def mean(self) -> np.ndarray:
        """Uniform part of the current, m/s, shape (2,)."""
        b = math.radians(self.direction_deg)
        return np.array([self.speed * math.cos(b), self.speed * math.sin(b)])

    def velocity(self, x: float, y: float, t: float) -> tuple[float, float]:
        """Current at ``(x, y)`` (m) and time ``t`` (s), m/s."""
        b = math.radians(self.direction_deg)
        nx, ny = math.cos(b), math.sin(b)
        s = self.speed * (1.0 + self.amplitude * math.sin(2.0 * math.pi * t / self.period_s))
        s += self.shear_per_s * (-ny * x + nx * y)
        return s * nx, s * ny

    def uniform_displacement(self, t: np.ndarray) -> np.ndarray:
        """``integral_0^t`` of the uniform part (with its time variation): shape ``t.shape + (2,)``."""
        t = np.asarray(t, dtype=float)
        w = 2.0 * math.pi / self.period_s
        integral = t + self.amplitude * (1.0 - np.cos(w * t)) / w
        return integral[..., None] * self.mean

    def estimate_vector(self) -> np.ndarray:
        """The AUV's estimate of the current, m/s, shape (2,) (``"observer"``: its start, 0)."""
        return self.mean if self.estimate == "true-mean" else np.zeros(2)

    def observer_noise(self) -> Any:
        """The ``observer_*`` fields as a :class:`toolkit.current_observer.ObserverNoise`."""
        from toolkit.current_observer import ObserverNoise

        return ObserverNoise(
            position_std=self.observer_position_std_m,
            velocity_std=self.observer_velocity_std,
            process_std=self.observer_process_std,
            prior_std=self.observer_prior_std,
        )


class VehicleModelSpec(_Spec):
    """Which plant simulates the AUV (scenario ``[vehicle]``; ``--set vehicle.plant=eq2``).

    ``plant = "eq1"`` (default) integrates the paper's Eq. (1), the planners' own prediction
    model, exactly. ``plant = "eq2"`` simulates the 3-DOF dynamics of Eq. (2) for ``hull`` under
    its low-level ``controller``, with ``rk4_steps`` RK4 steps per simulator sub-step.
    ``planner_model`` is what the planners predict with: ``"scenario"`` (the ``[auv]`` Eq. (1)
    parameters as written) or ``"identified"`` (the Eq. (1) parameters fitted to the plant's
    step responses by :func:`toolkit.identification.identify_eq1`, as a lab would do; the
    default for ``eq2``, ignored for ``eq1``) or ``"scheduled"`` (that fit repeated at a grid
    of speeds, :func:`toolkit.identification.planner_schedule`; each step the planners get the
    fit of the node nearest the vehicle's current speed through the water).
    """

    plant: Literal["eq1", "eq2"] = "eq1"
    hull: HullName = "remus100"
    rk4_steps: int = Field(default=4, ge=1, le=100)
    planner_model: Literal["scenario", "identified", "scheduled"] = "identified"
    controller: ControllerSpec = ControllerSpec()


@dataclass(frozen=True)
class PlantStep:
    """One planner step of the plant: sub-sampled positions and the state at its end."""

    xy: np.ndarray  # (K, 2) positions at the K sub-sample times, m
    state: VehicleState
    max_yaw_rate: float  # rad/s, largest |r| over the step
    max_accel: float  # m/s^2, largest |du/dt| over the step
    extra: dict[str, float] = field(default_factory=dict)  # trajectory columns at the step start


class Eq1Plant:
    """The paper's Eq. (1) vehicle, integrated exactly as the planners predict it."""

    name = "eq1"

    def __init__(self, params: VehicleParams, current: CurrentSpec | None = None) -> None:
        self.params = params
        self.current = current if current is not None and current.active else None

    def reset(self, state: VehicleState) -> None:
        self._state = state

    def advance(self, psi_c: float, v_c: float, t: float, dt: float, substeps: int) -> PlantStep:
        s, K = self._state, substeps
        px, py, ps, vv = rollout(
            NUMPY, s.x, s.y, s.psi, s.v, psi_c, v_c,
            dt=dt / K, n_steps=K, params=self.params, substeps=2,
        )  # fmt: skip
        xy = np.stack([px, py], axis=-1)
        extra: dict[str, float] = {}
        if self.current is not None:
            # Drift: the current integrated along the path (explicit midpoint per sub-step on
            # the sub-sampled positions; exact for a uniform current).
            cur, drift, h = self.current, np.zeros(2), dt / K
            prev = np.array([s.x, s.y])
            for j in range(K):
                t0 = t + j * h
                if cur.shear_per_s == 0.0:  # uniform: the exact integral of s(t)
                    d = cur.uniform_displacement(np.array([t0, t0 + h]))
                    drift = drift + (d[1] - d[0])
                else:  # midpoint rule on the drifted path
                    mid = 0.5 * (prev + xy[j] + drift)
                    cx, cy = cur.velocity(float(mid[0]), float(mid[1]), t0 + 0.5 * h)
                    drift = drift + h * np.array([cx, cy])
                xy[j] = xy[j] + drift
                prev = xy[j].copy()
            cx, cy = cur.velocity(s.x, s.y, t)
            extra = {"current_x": cx, "current_y": cy}
        r, a = initial_rates(s, psi_c, v_c, self.params)
        end = VehicleState(
            x=float(xy[-1, 0]), y=float(xy[-1, 1]),
            psi=float(wrap_angle(NUMPY, ps[-1])), v=float(vv[-1]),
        )  # fmt: skip
        self._state = end
        return PlantStep(xy=xy, state=end, max_yaw_rate=abs(r), max_accel=abs(a), extra=extra)


class Eq2Plant:
    """The Eq. (2) 3-DOF plant (:data:`REMUS100`) under its speed and heading controller.

    The state is ``(x, y, psi, u, v, r)`` plus the two controller integrators; ``u, v`` are
    relative to the water. The :class:`VehicleState` handed to the planners carries the surge
    speed ``u`` as ``v`` (the speed Eq. (1) models).
    """

    name = "eq2"

    def __init__(
        self,
        params: VehicleParams,
        spec: VehicleModelSpec | None = None,
        current: CurrentSpec | None = None,
        *,
        hull: HullCoefficients | None = None,
    ) -> None:
        self.params = params
        self.spec = spec or VehicleModelSpec(plant="eq2")
        self.hull = HULLS[self.spec.hull] if hull is None else hull
        self.ctl = self.spec.controller
        self.current = current if current is not None and current.active else None
        self.max_thrust = float(
            self.hull.max_thrust_n if self.ctl.max_thrust_n is None else self.ctl.max_thrust_n
        )
        mi = np.linalg.inv(self.hull.mass_matrix)
        self._mi = (float(mi[0, 0]), float(mi[1, 1]), float(mi[1, 2]), float(mi[2, 1]),
                    float(mi[2, 2]))  # fmt: skip

    # -- dynamics ------------------------------------------------------------------------
    def derivatives(self, s: tuple, thrust: float, rudder: float, t: float) -> tuple:
        """``d/dt (x, y, psi, u, v, r)`` under constant thrust (N) and rudder (rad)."""
        x, y, psi, u, v, r = s
        c, sn = math.cos(psi), math.sin(psi)
        fx, fy, fn = hull_forces(math, self.hull, u, v, r, thrust, rudder)
        m00, m11, m12, m21, m22 = self._mi
        du = m00 * fx
        dv = m11 * fy + m12 * fn
        dr = m21 * fy + m22 * fn
        dx, dy = u * c - v * sn, u * sn + v * c
        if self.current is not None:
            cx, cy = self.current.velocity(x, y, t)
            dx, dy = dx + cx, dy + cy
        return dx, dy, r, du, dv, dr

    def rk4(self, s: tuple, thrust: float, rudder: float, t: float, h: float) -> tuple:
        """One classical RK4 step of length ``h`` (s) with the actuators held."""
        f = self.derivatives
        x, y, p, u, v, r = s
        h2 = 0.5 * h
        a = f(s, thrust, rudder, t)
        b = f(
            (x + h2 * a[0], y + h2 * a[1], p + h2 * a[2], u + h2 * a[3], v + h2 * a[4],
             r + h2 * a[5]), thrust, rudder, t + h2,
        )  # fmt: skip
        c = f(
            (x + h2 * b[0], y + h2 * b[1], p + h2 * b[2], u + h2 * b[3], v + h2 * b[4],
             r + h2 * b[5]), thrust, rudder, t + h2,
        )  # fmt: skip
        d = f(
            (x + h * c[0], y + h * c[1], p + h * c[2], u + h * c[3], v + h * c[4], r + h * c[5]),
            thrust, rudder, t + h,
        )  # fmt: skip
        w = h / 6.0
        return (
            x + w * (a[0] + 2.0 * (b[0] + c[0]) + d[0]),
            y + w * (a[1] + 2.0 * (b[1] + c[1]) + d[1]),
            p + w * (a[2] + 2.0 * (b[2] + c[2]) + d[2]),
            u + w * (a[3] + 2.0 * (b[3] + c[3]) + d[3]),
            v + w * (a[4] + 2.0 * (b[4] + c[4]) + d[4]),
            r + w * (a[5] + 2.0 * (b[5] + c[5]) + d[5]),
        )

    # -- control -------------------------------------------------------------------------
    def control(self, s: tuple, psi_c: float, v_c: float, h: float) -> tuple[float, float]:
        """Thrust (N) and rudder (rad) for the next ``h`` seconds; updates the integrators."""
        _, _, psi, u, _, r = s
        g, hull = self.ctl, self.hull
        v_c = min(max(v_c, 0.0), self.params.max_speed)
        ev = v_c - u
        ff = straight_drag(hull, v_c)  # drag at the commanded speed
        raw = ff + g.speed_kp * ev + g.speed_ki * self._iv
        thrust = min(max(raw, g.min_thrust_n), self.max_thrust)
        if thrust == raw or (raw > thrust) != (ev > 0):  # integrate unless it deepens saturation
            self._iv += ev * h
        e = float(wrap_angle(NUMPY, psi_c - psi))
        q = max(abs(u), g.min_rudder_speed)
        moment = g.heading_kp * q * q * e + g.heading_ki * q**3 * self._ipsi - g.heading_kd * q * r
        gain = -hull.N_uudr * q * q  # N m per rad of rudder (> 0: rudder turns to port)
        raw_d = moment / gain
        rudder = min(max(raw_d, -hull.max_rudder), hull.max_rudder)
        if rudder == raw_d or (raw_d > rudder) != (e > 0):
            self._ipsi += e * h
        return thrust, rudder

    # -- plant interface -----------------------------------------------------------------
    @property
    def body_state(self) -> tuple[float, float, float, float, float, float]:
        """``(x, y, psi, u, v, r)`` now (m, rad unwrapped, m/s, rad/s)."""
        return self._s

    def reset(self, state: VehicleState) -> None:
        self._s = (state.x, state.y, state.psi, state.v, 0.0, 0.0)
        self._iv = 0.0
        self._ipsi = 0.0
        self._du = 0.0

    def advance(
        self,
        psi_c: float,
        v_c: float,
        t: float,
        dt: float,
        substeps: int,
        actuators: tuple[float, float] | None = None,
    ) -> PlantStep:
        """Integrate one planner step of ``dt`` on ``substeps`` controller sub-steps.

        ``actuators`` (thrust N, rudder rad), if given, are applied directly and held over the
        step (clipped to the actuator limits; the controller and its integrators rest): the
        decision of a planner that commands the actuators itself (:mod:`toolkit.planners.nmpc_eq2`).

        Raises
        ------
        PlantDiverged
            When the state stops being finite or leaves :data:`DIVERGED_SPEED` /
            :data:`DIVERGED_YAW_RATE` (an integration step too coarse for the hull, or
            coefficients that make it unstable); the plant's state is left at the last
            finite sub-step.
        """
        K, m = substeps, self.spec.rk4_steps
        hc = dt / K
        h = hc / m
        s = self._s
        start = s
        xy = np.empty((K, 2))
        max_r = abs(s[5])
        max_a = 0.0
        thrust0 = rudder0 = 0.0
        if actuators is not None:
            held = (
                min(max(float(actuators[0]), self.ctl.min_thrust_n), self.max_thrust),
                min(max(float(actuators[1]), -self.hull.max_rudder), self.hull.max_rudder),
            )
        for j in range(K):
            thrust, rudder = held if actuators is not None else self.control(s, psi_c, v_c, hc)
            if j == 0:
                thrust0, rudder0 = thrust, rudder
                max_a = abs(self.derivatives(s, thrust, rudder, t)[3])
            tj = t + j * hc
            for i in range(m):
                try:
                    nxt = self.rk4(s, thrust, rudder, tj + i * h, h)
                except (OverflowError, ZeroDivisionError) as exc:
                    raise PlantDiverged(tj + i * h, s, f"{type(exc).__name__}: {exc}") from None
                why = _divergence(nxt)
                if why:
                    self._s = s
                    raise PlantDiverged(tj + (i + 1) * h, nxt, why)
                s = nxt
                max_r = max(max_r, abs(s[5]))
            # |du/dt| at the sub-step's end, under the actuators just applied (the sampled
            # acceleration; within a sub-step it changes smoothly)
            max_a = max(max_a, abs(self.derivatives(s, thrust, rudder, tj + hc)[3]))
            xy[j] = (s[0], s[1])
            self._s = s
        end = VehicleState(x=s[0], y=s[1], psi=float(wrap_angle(NUMPY, s[2])), v=s[3])
        extra = {
            "auv_surge": start[3],
            "auv_sway": start[4],
            "auv_yaw_rate_deg_s": math.degrees(start[5]),
            "thrust_n": thrust0,
            "rudder_deg": math.degrees(rudder0),
        }
        if self.current is not None:
            cx, cy = self.current.velocity(start[0], start[1], t)
            extra.update(current_x=cx, current_y=cy)
        return PlantStep(xy=xy, state=end, max_yaw_rate=max_r, max_accel=max_a, extra=extra)


#: A through-the-water speed (m/s) and a yaw rate (rad/s) no AUV of this size reaches: the
#: integration diverged (ten times the REMUS 100's top speed; about 570 deg/s).
DIVERGED_SPEED = 25.0
DIVERGED_YAW_RATE = 10.0
#: A position (m) beyond which the episode is meaningless (the paper's areas are ~100 m).
DIVERGED_POSITION = 1e6


class PlantDiverged(RuntimeError):
    """The Eq. (2) integration left every physical bound (``t`` s, ``state``, ``reason``)."""

    def __init__(self, t: float, state: tuple, reason: str) -> None:
        self.t = float(t)
        self.state = state
        self.reason = reason
        super().__init__(f"the Eq. (2) plant diverged at t = {t:.3g} s ({reason})")


def _divergence(s: tuple) -> str | None:
    x, y, _, u, v, r = s
    if not all(math.isfinite(c) for c in s):
        return "the state is not finite"
    if math.hypot(u, v) > DIVERGED_SPEED:
        return f"speed through the water {math.hypot(u, v):.3g} m/s > {DIVERGED_SPEED:g} m/s"
    if abs(r) > DIVERGED_YAW_RATE:
        return f"yaw rate {abs(r):.3g} rad/s > {DIVERGED_YAW_RATE:g} rad/s"
    if max(abs(x), abs(y)) > DIVERGED_POSITION:
        return f"position beyond {DIVERGED_POSITION:g} m"
    return None


def top_speed(hull: HullCoefficients, max_thrust: float) -> float:
    """Straight-line speed at full thrust, m/s: ``X_uu u^2 + T_max = 0``."""
    return math.sqrt(max_thrust / -hull.X_uu) if hull.X_uu < 0.0 else math.inf


def _closed_loop_radius(plant: Eq2Plant, speed: float, hc: float) -> float:
    """Spectral radius of one controller sub-step of length ``hc`` (with the spec's RK4 steps),
    linearised by central differences about the straight run at ``speed``: the state
    ``(psi, u, v, r)`` and the two integrators (position does not feed back)."""
    m = plant.spec.rk4_steps
    h = hc / m

    def step(z: np.ndarray) -> np.ndarray:
        plant._iv, plant._ipsi = float(z[4]), float(z[5])
        s = (0.0, 0.0, float(z[0]), float(z[1]), float(z[2]), float(z[3]))
        thrust, rudder = plant.control(s, 0.0, speed, hc)
        try:
            for i in range(m):
                s = plant.rk4(s, thrust, rudder, i * h, h)
        except OverflowError:
            return np.full(6, np.inf)
        return np.array([s[2], s[3], s[4], s[5], plant._iv, plant._ipsi])

    z0 = np.array([0.0, speed, 0.0, 0.0, 0.0, 0.0])
    eps = 1e-6
    jac = np.empty((6, 6))
    for k in range(6):
        dz = np.zeros(6)
        dz[k] = eps
        jac[:, k] = (step(z0 + dz) - step(z0 - dz)) / (2 * eps)
    if not np.all(np.isfinite(jac)):
        return math.inf
    return float(np.max(np.abs(np.linalg.eigvals(jac))))


def _rk4_limit(lam: complex) -> float:
    """Largest ``h`` with ``|R(h lam)| <= 1`` for classical RK4 (``R(z) = 1 + z + z^2/2 +
    z^3/6 + z^4/24``), by bisection along the ray of ``lam``; ``inf`` if ``Re lam >= 0``."""
    if lam.real >= 0.0:
        return math.inf

    def amp(h: float) -> float:
        z = h * lam
        return abs(1 + z + z * z / 2 + z**3 / 6 + z**4 / 24)

    lo, hi = 0.0, 3.0 / abs(lam)
    while amp(hi) <= 1.0:
        hi *= 2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if amp(mid) <= 1.0 else (lo, mid)
    return lo


def _turn_limit(plant: Eq2Plant, speed: float) -> float:
    """Largest stable RK4 step (s) of the open-loop hull in its steady turn at full rudder,
    thrust trimmed for ``speed``: the sideslip and yaw rate of the turn make the quadratic
    cross-flow damping (``2 Y_vv |v|``, ``2 N_rr |r|``) the stiffest mode the controller can
    drive the hull into, which a linearisation about the straight run does not see."""
    hull = plant.hull
    thrust = min(-hull.X_uu * speed * speed, plant.max_thrust)
    s = (0.0, 0.0, 0.0, speed, 0.0, 0.0)
    for _ in range(3000):  # 60 s at 20 ms: the turn settles within a few time constants
        s = plant.rk4(s, thrust, hull.max_rudder, 0.0, 0.02)
    if _divergence(s):
        return 0.0
    eps = 1e-7
    jac = np.empty((3, 3))
    for k in range(3):
        d = [0.0, 0.0, 0.0]
        d[k] = eps
        up = plant.derivatives(
            (0, 0, 0, s[3] + d[0], s[4] + d[1], s[5] + d[2]), thrust, hull.max_rudder, 0
        )
        dn = plant.derivatives(
            (0, 0, 0, s[3] - d[0], s[4] - d[1], s[5] - d[2]), thrust, hull.max_rudder, 0
        )
        jac[:, k] = (np.array(up[3:]) - np.array(dn[3:])) / (2 * eps)
    return min(_rk4_limit(complex(lam)) for lam in np.linalg.eigvals(jac))


@cache
def stable_step(spec: VehicleModelSpec, params: VehicleParams) -> tuple[float, float]:
    """The largest stable controller interval ``dt / substeps`` (s) of the Eq. (2) plant with
    ``spec.rk4_steps`` RK4 steps per interval, and the speed (m/s) that sets it.

    Two bounds, the smaller wins, at speeds from the rudder's speed floor to the top speed
    (the fastest modes scale with the speed): the closed loop (hull, held actuators, digital
    controller) linearised about the straight run, the interval bisected for a spectral radius
    of at most one; and RK4's stability region on the open-loop hull's eigenvalues in its
    steady full-rudder turn (:func:`_turn_limit`), times ``rk4_steps``. Other nonlinear
    transients can need a smaller step still; :class:`PlantDiverged` ends such an episode.
    """
    plant = Eq2Plant(params, spec)
    u_top = min(params.max_speed, top_speed(plant.hull, plant.max_thrust))
    speeds = np.linspace(spec.controller.min_rudder_speed, max(u_top, 0.31), 6)
    best, at = math.inf, float(speeds[-1])
    for u in speeds:
        lo, hi = 1e-4, 1e-4
        while hi < 60.0 and _closed_loop_radius(plant, float(u), hi) <= 1.0 + 1e-7:
            lo, hi = hi, hi * 2.0
        if hi < 60.0:
            for _ in range(40):
                mid = math.sqrt(lo * hi)
                if _closed_loop_radius(plant, float(u), mid) <= 1.0 + 1e-7:
                    lo = mid
                else:
                    hi = mid
        else:
            lo = math.inf
        lo = min(lo, spec.rk4_steps * _turn_limit(plant, float(u)))
        if lo < best:
            best, at = lo, float(u)
    return best, at


def step_error(
    spec: VehicleModelSpec, params: VehicleParams, dt: float, substeps: int
) -> str | None:
    """Why ``dt`` on ``substeps`` sub-steps is too coarse for the Eq. (2) plant (None if not).

    One line naming the fields and the largest stable step (:func:`stable_step`).
    """
    if spec.plant != "eq2":
        return None
    limit, speed = stable_step(spec, params)
    hc = dt / substeps
    if hc <= limit:
        return None
    need = math.ceil(dt / limit)
    return (
        f"dt / sim.substeps = {dt:g} s / {substeps} = {hc:.3g} s is too coarse for the Eq. (2) "
        f"hull {spec.hull!r} with vehicle.rk4_steps = {spec.rk4_steps}: the largest stable "
        f"step is {limit:.3g} s (from the hull's fastest mode, at {speed:.2f} m/s); set "
        f"sim.substeps >= {need} or lower dt"
    )


def make_plant(
    spec: VehicleModelSpec, params: VehicleParams, current: CurrentSpec | None = None
) -> Eq1Plant | Eq2Plant:
    """The plant a scenario asks for."""
    if spec.plant == "eq2":
        return Eq2Plant(params, spec, current)
    return Eq1Plant(params, current)


def crab_command(
    psi_c: float, v_c: float, current: np.ndarray, max_speed: float
) -> tuple[float, float]:
    """Heading and speed through the water that make good ``(psi_c, v_c)`` over ground.

    The water-relative velocity is ``v_c [cos psi_c, sin psi_c] - c``; if that needs more than
    ``max_speed``, the speed is capped and the heading kept (the course is then not made good).
    """
    wx = v_c * math.cos(psi_c) - float(current[0])
    wy = v_c * math.sin(psi_c) - float(current[1])
    speed = math.hypot(wx, wy)
    if speed == 0.0:
        return psi_c, 0.0
    return math.atan2(wy, wx), min(speed, max_speed)


def describe(spec: VehicleModelSpec) -> dict[str, Any]:
    """A JSON-able description of the plant (for result files)."""
    return {"plant": spec.plant, "hull": spec.hull if spec.plant == "eq2" else None}

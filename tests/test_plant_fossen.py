"""Fossen's REMUS 100 reduced to the horizontal plane (``remus100-fossen``) against his own code.

The reference numbers below come from Fossen's PythonVehicleSimulator at
``toolkit.plant.FOSSEN_REMUS100_VERSION`` (cybergalactic/PythonVehicleSimulator@7e1db8e), run
from a scratch script outside this repository (his code is not a dependency):

* ``CROSSFLOW``: ``lib.gnc.crossFlowDrag(1.6, 0.19, 0.19, [1.5, v, 0, 0, 0, r])`` -> ``(Y, N)``
  (elements 1 and 5 of his ``tau_crossflow``).
* ``TURN``: his ``vehicles.remus100`` 6-DOF ``dynamics`` with ``gnc.attitudeEuler`` (forward
  Euler, 0.02 s, as ``lib.mainLoop.simulate``); the propeller rpm bisected for a straight run
  that settles at ``u0`` after 150 s (308.0, 599.3, 896.2, 1194.5 rpm at 0.5, 1.0, 1.5,
  2.0 m/s), then rudder at its 15 deg limit, stern planes 0, for 400 s (600 s at 0.5 m/s);
  yaw rate and radius ``|(u, v)| / |r|`` at the end.
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest

from studies.manoeuvres import FOSSEN_6DOF, steady_turn
from toolkit.plant import (
    HULLS,
    REMUS100_FOSSEN,
    hull_forces,
    strip_crossflow,
    strip_crossflow_forces,
    strip_crossflow_sum,
)

#: (v m/s, r rad/s, Y N, N N m) from Fossen's gnc.crossFlowDrag (module docstring).
CROSSFLOW = [
    (0.3, 0.0, -17.651485578080976, 7.771561172376096e-16),
    (0.0, 0.2, 6.661338147750939e-16, -1.1571903010934106),
    (-0.1583, 0.0705, 5.143494232718708, -1.0272831974003798),
    (0.05, 0.3, -2.501654458700936, -2.808123100283515),
    (-0.2, -0.5, 17.70752204023362, 10.400367375529617),
    (0.4, -0.1, -31.840664947957645, 3.681969139842675),
]
#: u0 (m/s) -> (r deg/s, radius m) of Fossen's 6-DOF steady turn at full rudder (docstring).
TURN = {0.5: (0.856, 33.01), 1.0: (2.359, 23.90), 1.5: (4.040, 20.91), 2.0: (5.790, 19.44)}


@pytest.mark.parametrize(("v", "r", "y_ref", "n_ref"), CROSSFLOW)
def test_strip_integral_is_fossens(v: float, r: float, y_ref: float, n_ref: float) -> None:
    y, n = strip_crossflow_forces(REMUS100_FOSSEN, v, r)
    assert y == pytest.approx(y_ref, rel=1e-9, abs=1e-12)
    assert n == pytest.approx(n_ref, rel=1e-9, abs=1e-12)


def test_closed_form_equals_the_direct_sum() -> None:
    """The closed form (prefix sums either side of the sign change) is the direct sum."""
    rng = np.random.default_rng(7)
    cases = [(0.0, 0.0), (0.2, 0.0), (0.0, -0.3), (0.08, -0.1), (-0.08, -0.1)]  # x* = +-0.8
    cases += [tuple(x) for x in rng.normal(0.0, 0.3, size=(200, 2))]
    for v, r in cases:
        y, n = strip_crossflow_forces(REMUS100_FOSSEN, float(v), float(r))
        ys, ns = strip_crossflow_sum(math, REMUS100_FOSSEN, float(v), float(r))
        assert y == pytest.approx(ys, rel=1e-12, abs=1e-12)
        assert n == pytest.approx(ns, rel=1e-12, abs=1e-12)
    nan = strip_crossflow_forces(REMUS100_FOSSEN, math.nan, 0.1)
    assert all(math.isnan(q) for q in nan)


def test_pure_sway_and_yaw_are_the_tabled_coefficients() -> None:
    yvv, nrr = strip_crossflow(1.6, 0.19, REMUS100_FOSSEN.strip_cd)
    assert strip_crossflow_forces(REMUS100_FOSSEN, 0.3, 0.0)[0] == pytest.approx(yvv * 0.09)
    assert strip_crossflow_forces(REMUS100_FOSSEN, 0.0, 0.2)[1] == pytest.approx(nrr * 0.04)
    assert (REMUS100_FOSSEN.Y_vv, REMUS100_FOSSEN.N_rr) == (yvv, nrr)


@pytest.mark.parametrize("u0", sorted(TURN))
def test_steady_turn_matches_fossens_simulator(u0: float) -> None:
    """Full rudder from a straight run: within 3 % of his yaw rate and 2 % of his radius
    (ours -1.9 % and +1.1 %: his propeller's thrust rises as the turn slows the vehicle, ours
    is held; his roll of 0.4-1 deg and the |(u, v)| in his drag and rudder terms)."""
    r_ref, radius_ref = TURN[u0]
    rate, radius = steady_turn("remus100-fossen", u0, REMUS100_FOSSEN.max_rudder)
    assert rate == pytest.approx(r_ref, rel=0.03)
    assert radius == pytest.approx(radius_ref, rel=0.02)
    assert FOSSEN_6DOF[u0][1:3] == TURN[u0]  # the page's data is this test's


def test_separated_coefficients_were_the_bug() -> None:
    """The former reduction: the strip integral replaced by its pure-sway and pure-yaw
    coefficients, which drop the ``2 k v r sum x^2`` yaw moment of a turn: with it alone (and
    everything else Fossen's) the hull turns at 7.45 deg/s, 1.8 times his rate."""
    separated = dataclasses.replace(REMUS100_FOSSEN, strip_length=0.0)
    _, n = strip_crossflow_forces(REMUS100_FOSSEN, -0.1583, 0.0705)
    assert abs(n) > 5.0 * abs(separated.N_rr * 0.0705**2)
    from toolkit.plant import Eq2Plant, VehicleModelSpec
    from toolkit.vehicle import VehicleParams

    p = Eq2Plant(VehicleParams(max_speed=3.0), VehicleModelSpec(plant="eq2"), hull=separated)
    s = (0.0, 0.0, 0.0, 1.5, 0.0, 0.0)
    thrust = -separated.X_uu * 2.25 - separated.X_u * math.exp(-4.5) * 1.5
    for k in range(6000):
        s = p.rk4(s, thrust, separated.max_rudder, k * 0.02, 0.02)
    assert math.degrees(s[5]) > 1.7 * TURN[1.5][0]


def test_hull_forces_backends_agree() -> None:
    """The CasADi (direct-sum) and the simulator's (closed-form) right-hand sides agree."""
    x = ca.SX.sym("x", 5)
    for name, hull in HULLS.items():
        f = ca.Function("f", [x], list(hull_forces(ca, hull, x[0], x[1], x[2], x[3], x[4])))
        for z in ((1.5, -0.16, 0.07, 5.0, 0.2), (0.4, 0.1, -0.3, 1.0, -0.1), (1.0, 0, 0, 2, 0)):
            ref = hull_forces(math, hull, *z)
            got = [float(g) for g in f(z)]
            assert got == pytest.approx(list(ref), rel=1e-12, abs=1e-12), name


@pytest.mark.parametrize(
    ("change", "word"),
    [
        ({"N_r": 1.0}, "N_r is a damping"),
        ({"X_uudd": 0.5}, "X_uudd is a damping"),
        ({"lowspeed_decay": -1.0}, "lowspeed_decay must be >= 0"),
        ({"strip_draft": 0.0}, "strip_length > 0 needs"),
    ],
)
def test_bad_fossen_terms_are_refused(change: dict, word: str) -> None:
    with pytest.raises(ValueError, match=word):
        dataclasses.replace(REMUS100_FOSSEN, **change)


def test_former_set_with_the_strip_integral_is_his_2022_simulator() -> None:
    """The decomposition on the page: the former set (reduced from his 2022 ``remus100.py``,
    commit 3d9e9b7: one 0.005 m^2 rudder fin at 30 deg) with only the strip integral changed
    turns as that version of his 6-DOF simulator did (4.530 deg/s, 18.40 m at 1.5 m/s, same
    scratch run); the former set itself turned at 10.6 deg/s on 7.4 m."""
    from studies.manoeuvres import FOSSEN_6DOF_2022, former_fossen_set, hull_turn

    former = former_fossen_set()
    assert hull_turn(former, 1.5)[0] > 2.2 * 4.530
    rate, radius = hull_turn(dataclasses.replace(former, strip_length=1.6), 1.5)
    assert rate == pytest.approx(4.530, rel=0.02) and radius == pytest.approx(18.40, rel=0.02)
    assert FOSSEN_6DOF_2022[1:3] == (4.530, 18.40)


def test_coefficients_are_his() -> None:
    """Term by term against his ``remus100()`` (same version): ``M`` diagonal (u, v, r),
    ``D`` (surge and sway before their exp(-3 U) decay, yaw), ``1/2 rho S CD_0`` of his axial
    drag and ``1/2 rho A_r CL_delta_r`` of his rudder at ``x_r = -0.8 m``, limit 15 deg."""
    f = REMUS100_FOSSEN
    his = {"M": (31.86829356913801, 60.46702159153752, 7.453979431507365),
           "D": (1.5934146784569005, 3.0233510795768757, 7.453979431507365),
           "drag": 6.108910167110673, "rudder": 3.41145}  # fmt: skip
    np.testing.assert_allclose(np.diag(f.mass_matrix), his["M"], rtol=1e-12)
    np.testing.assert_allclose((-f.X_u, -f.Y_v, -f.N_r), his["D"], rtol=1e-12)
    assert -f.X_uu == pytest.approx(his["drag"], rel=1e-12)
    assert f.Y_uudr == pytest.approx(his["rudder"], rel=1e-12) == -f.X_uudd
    assert f.N_uudr == pytest.approx(-0.8 * his["rudder"], rel=1e-12)
    assert math.degrees(f.max_rudder) == pytest.approx(15.0)
    assert f.lowspeed_decay == 3.0

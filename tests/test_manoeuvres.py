"""Standard manoeuvres of the coefficient sets (docs/vehicle.md): the numbers the page states."""

from __future__ import annotations

import math

import pytest

from studies.manoeuvres import steady_turn, zigzag
from toolkit.plant import HULLS


def test_prestero_hull_circles_with_zero_rudder() -> None:
    rate, radius = steady_turn("remus100", 1.0, 0.0)
    assert radius == pytest.approx(13.2, abs=0.1) and rate == pytest.approx(4.2, abs=0.1)
    rate, radius = steady_turn("remus100", 1.0, HULLS["remus100"].max_rudder)
    assert radius == pytest.approx(6.0, abs=0.1)
    # Every force scales with u^2: the radius does not depend on the speed.
    assert steady_turn("remus100", 1.5, 0.0)[1] == pytest.approx(13.2, abs=0.1)


def test_fossen_hull_runs_straight_and_strip_hull_turns_tight() -> None:
    assert math.isinf(steady_turn("remus100-fossen", 1.0, 0.0)[1])
    assert steady_turn("remus100-strip", 1.0, 0.0)[1] < 4.0


def test_zigzag_overshoots() -> None:
    z = zigzag("remus100", 1.0)
    assert len(z["switches"]) >= 4
    assert 3.0 < z["overshoot_deg"][0] < 6.0
    assert zigzag("remus100-strip", 1.0)["overshoot_deg"][0] > 20.0

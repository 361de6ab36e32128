"""The standard encounter suite (the 22 Imazu situations at AUV scale) and the static fields."""

import math

import numpy as np
import pytest

from toolkit.errors import ConfigError
from toolkit.scenarios import make
from toolkit.scenarios.families import expand, family_names
from toolkit.scenarios.imazu import IMAZU, N_SITUATIONS, T_CPA_S


def test_twenty_two_situations_registered_as_a_family():
    assert N_SITUATIONS == 22 and "imazu" in family_names() and "static-field" in family_names()
    ids = expand("imazu", seed=0, count=22)
    assert ids[0] == "family:imazu/seed=0/index=0" and len(set(ids)) == 22
    counts = [len(make(i).obstacles) for i in ids]
    assert counts == [1] * 4 + [2] * 7 + [3] * 11


@pytest.mark.parametrize("index", range(22))
def test_every_ship_reaches_the_cpa_when_the_auv_would(index):
    spec = make(f"family:imazu/index={index}")
    assert spec.episode_error() is None
    cpa = np.array([0.0, T_CPA_S * spec.auv.cruise_speed])
    for ob, (rel, slow) in zip(spec.obstacles, IMAZU[index], strict=True):
        p, v, _ = ob.motion.state(np.array([T_CPA_S]))
        assert np.allclose(p[0], cpa, atol=0.01)
        speed = float(np.hypot(*v[0]))
        assert speed == pytest.approx(0.35 if slow else 1.0, abs=1e-3)
        # Relative heading: nautical degrees clockwise from the AUV's +y heading.
        heading = math.degrees(math.atan2(v[0][1], v[0][0]))
        assert math.remainder(90.0 - heading - rel, 360.0) == pytest.approx(0.0, abs=0.1)


def test_perturbed_seeds_are_reproducible_and_differ():
    a = make("family:imazu/seed=3/index=13")
    assert a == make("family:imazu/seed=3/index=13")
    assert a.obstacles != make("family:imazu/index=13").obstacles
    assert len(a.obstacles) == 3


def test_index_beyond_the_suite_names_it():
    with pytest.raises(ConfigError) as exc:
        make("family:imazu/index=22")
    assert "22 situations" in str(exc.value) and exc.value.field == "index"


@pytest.mark.parametrize("index", range(5))
def test_static_field_is_three_still_discs_clear_of_start_and_target(index):
    spec = make(f"family:static-field/seed=1/index={index}")
    assert len(spec.obstacles) == 3
    target = np.asarray(spec.target.position)
    for ob in spec.obstacles:
        assert ob.motion.velocity == (0.0, 0.0)
        p = np.asarray(ob.motion.position)
        assert np.hypot(*p) > ob.radius + 5 and np.hypot(*(p - target)) > ob.radius + 5


def test_three_disc_scenario_is_the_documented_cup():
    spec = make("static-three-discs")
    assert [ob.motion.position for ob in spec.obstacles] == [(0.0, 18.0), (-4.5, 21.0), (4.5, 21.0)]

"""Reading sets: files, validation, what each axis sets, and the new parameters they use."""

import numpy as np
import pytest

from studies.reproduce.readings import AXES, ReadingSet, load_reading, primary_reading
from toolkit.errors import ConfigError


def test_primary_reading_loads_and_names_every_axis():
    r = primary_reading()
    assert r.name == "primary"
    assert set(r.choices()) == set(AXES)
    for a in AXES.values():
        assert a.paper and a.sets and a.alternatives


def test_reading_file_omitting_axes_keeps_the_primary(tmp_path):
    f = tmp_path / "lin.toml"
    f.write_text('tapf_attraction = "linear"\n')
    r = load_reading(f)
    assert r.tapf_attraction == "linear" and r.name == "lin"
    assert r.tapf_speed == primary_reading().tapf_speed


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ('tapf_speed = "sprint"\n', "tapf_speed"),
        ("obstacle_radius = -1.0\n", "obstacle_radius"),
        ("colour = 1\n", "colour"),
        ("tapf_speed = \n", "<toml>"),
    ],
)
def test_bad_reading_file_names_file_key_and_value(tmp_path, text, field):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_reading(f)
    assert str(f) in str(e.value) and field in str(e.value)
    assert "\n" not in str(e.value)


def test_reading_set_forbids_extra_fields():
    with pytest.raises(ValueError):
        ReadingSet.model_validate({**primary_reading().model_dump(), "extra": 1})


def test_axes_become_scenario_and_planner_parameters():
    r = primary_reading().model_copy(
        update={"s5_noise": "both", "obstacle_radius": 1.5, "auv_speed": "files"}
    )
    over = r.scenario_overrides("paper-s5-noisy")
    assert over["obstacle_path_noise"] == pytest.approx(0.1)
    assert over["sensor.noise_std"] == pytest.approx(np.sqrt(0.1))
    assert over["obstacles.0.radius"] == 1.5
    assert "auv.cruise_speed" not in over
    assert r.planner_params("tapf") == {"attraction": "unit", "speed_mode": "constant"}
    assert r.planner_params("scd-sapf") == {}  # the primary: the toolkit's default cost
    assert r.scenario_overrides("motion-2")["target.segments.0.acceleration"] == [0.5, 1.0]
    assert r.section42_tracker({})["agauss_b"] == pytest.approx(np.sqrt(2 / 0.1))


@pytest.mark.slow
def test_derived_speeds_follow_from_the_papers_tapf_times():
    from studies.reproduce.readings import PAPER_TAPF_TIMES, derived_speed

    # s3 and s4 are straight chases: (gap - capture radius) / (V - v_target) = paper time.
    assert derived_speed("paper-s4", PAPER_TAPF_TIMES["paper-s4"]) == pytest.approx(
        0.5 + 19 / 50.154, abs=2e-3
    )
    assert derived_speed("paper-s3", PAPER_TAPF_TIMES["paper-s3"]) == pytest.approx(
        1.0 + 99 / 100.841, abs=2e-3
    )


def test_derived_speed_is_computed_once_per_process(monkeypatch):
    """Brent's search runs TAPF episodes; every later use of the same speed in a process (each
    scenario's overrides, every run under the primary reading) takes the memo, not a rerun."""
    import studies.spec
    from studies.reproduce.readings import PAPER_TAPF_TIMES, derived_speed, primary_reading

    v = derived_speed("paper-s5", PAPER_TAPF_TIMES["paper-s5"])

    def no_rerun(*_a, **_k):
        raise AssertionError("derived_speed re-simulated")

    monkeypatch.setattr(studies.spec, "run", no_rerun)
    assert derived_speed("paper-s5", PAPER_TAPF_TIMES["paper-s5"]) == v
    assert primary_reading().scenario_overrides("paper-s5-noisy")["auv.speed"] == v


@pytest.mark.parametrize(
    ("alt", "preset"), [("literal", "paper"), ("eq20-hinge", "eq20-hinge"), ("toolkit", "default")]
)
def test_scd_cost_axis_sets_the_named_cost_preset(tmp_path, alt, preset):
    from toolkit.cost import cost_preset

    f = tmp_path / "r.toml"
    f.write_text(f'scd_cost = "{alt}"\n')
    r = load_reading(f)
    want = {} if alt == "toolkit" else {"cost": cost_preset(preset).model_dump(mode="json")}
    assert r.planner_params("scd-sapf") == want
    assert r.planner_params("tapf") == primary_reading().planner_params("tapf")


def test_eq20_hinge_has_only_eq20_terms():
    from toolkit.cost import cost_preset

    w = cost_preset("eq20-hinge").weights
    assert (w.goal, w.fov, w.approach) == (0.0, 0.0, 0.0)
    assert (w.heading, w.speed) == (1.0, 1.0)
    assert cost_preset("eq20-hinge").phi == "hinge"

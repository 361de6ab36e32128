"""Episode figures: failures marked where they happen, the encounter zoomed, deterministic PNGs."""

import math

import numpy as np
import pytest

from studies.episodes import simulate
from studies.plots import (
    collision_point,
    comparison_figure,
    comparison_png,
    encounter_window,
    episode_figure,
    episode_png,
)

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def collided():
    # TAPF in scenario 1 is pushed through obstacle 1 (docs/tapf.md) and captures later.
    ep, m = simulate("paper-s1", planner="tapf", tracker={"model": "cv"})
    assert m["collision"]
    return ep


@pytest.fixture(scope="module")
def clean():
    ep, m = simulate("paper-s5", planner="tapf", tracker={"model": "cv"})
    assert m["success"]
    return ep


def test_collision_marker_is_inside_a_safety_circle_at_its_time(collided):
    t, x, y = collision_point(collided)
    r = {k: np.asarray(v) for k, v in collided.rows.items()}
    inside = []
    for i, o in enumerate(collided.scenario.obstacles):
        ox = np.interp(t, r["t"], r[f"obs{i}_x"])
        oy = np.interp(t, r["t"], r[f"obs{i}_y"])
        inside.append(math.hypot(ox - x, oy - y) <= o.radius + 1e-9)
    assert any(inside)
    assert t < collided.metrics.tracking_time_s  # the collision, not the capture


def test_no_collision_point_without_a_collision(clean):
    assert collision_point(clean) is None


def test_encounter_window_is_a_zoom_around_the_closest_approach(collided, clean):
    for ep in (collided, clean):
        t0, t1 = encounter_window(ep)
        t = np.asarray(ep.rows["t"])
        assert t[0] <= t0 < t1 <= t[-1]
        assert t1 - t0 <= 20.0 + 1e-9  # not the whole run
    t0, t1 = encounter_window(collided)
    assert t0 <= collision_point(collided)[0] <= t1


def test_figures_are_png_and_byte_identical_on_rerun(collided, clean):
    a = episode_png(collided, label="TAPF, k_rep = 5", dpi=50)
    assert a[:8] == PNG and a == episode_png(collided, label="TAPF, k_rep = 5", dpi=50)
    assert a != episode_png(collided, label="TAPF, k_rep = 10", dpi=50)  # the title shows it
    c = comparison_png([("noiseless", clean), ("collided", collided)], title="x", dpi=50)
    assert c[:8] == PNG


def test_figures_are_matplotlib_figures_with_the_label_in_the_title(collided):
    from matplotlib.figure import Figure

    fig = episode_figure(collided, label="TAPF, k_rep = 10")
    assert isinstance(fig, Figure) and "k_rep = 10" in fig.get_suptitle()
    assert "collision at" in fig.get_suptitle()


def test_comparison_figure_refuses_no_episodes():
    with pytest.raises(ValueError, match="episodes"):
        comparison_figure([], title="none")


def test_the_force_balance_is_marked_where_the_auv_was_then():
    """Section 4.1: scenario 1's TAPF (unit attraction) reaches the force balance between two
    steps, before it is hit; the figure marks the AUV there and says so in its title."""
    from studies.plots import _local_minimum_point, _rows

    ep, m = simulate("paper-s1", planner="tapf", planner_params={"attraction": "unit"})
    t_lm = m["local_minimum_s"]
    assert t_lm is not None and m["collision"]
    t, x, y = _local_minimum_point(ep, _rows(ep))
    r = {k: np.asarray(v) for k, v in ep.rows.items()}
    k = int(np.searchsorted(r["t"], t_lm))
    assert t == t_lm and r["t"][k - 1] < t_lm < r["t"][k]
    lo_x, hi_x = sorted((r["auv_x"][k - 1], r["auv_x"][k]))
    lo_y, hi_y = sorted((r["auv_y"][k - 1], r["auv_y"][k]))
    assert lo_x <= x <= hi_x and lo_y <= y <= hi_y
    fig = episode_figure(ep)
    assert "after the force balance at 13.5 s" in fig._suptitle.get_text()
    labels = [h.get_label() for a in fig.axes for h in a.get_lines()]
    assert any(lab.startswith("force balance (13.52 s)") for lab in labels)
    # A run that never reaches the balance (linear attraction, Section 4.1) gets no marker.
    ep2, _ = simulate("paper-s1", planner="tapf", planner_params={"attraction": "linear"})
    assert _local_minimum_point(ep2, _rows(ep2)) is None

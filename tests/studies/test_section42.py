"""Section 4.2 study: error definitions, batching, the Tables 6-7 readings and the page."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from studies.section42 import (
    MODELS,
    SECTION42_FUZZY,
    SECTION42_TRACKER,
    Envelope,
    MotionSetup,
    envelope_tracker,
    motion_setup,
    prediction_errors,
    reproduce_page,
    run_study,
    scores,
)
from studies.track import track_motion
from toolkit.motion import ConstantAcceleration, Piecewise, Segment
from toolkit.tracking import TrackerConfig

# Table 7 as printed: (t_start, x, y, vx, vy).
TABLE_7 = [
    (0, 0, 0, 0, 10),
    (50, 125, 500, 5, 10),
    (100, 375, 1000, 5, 10),
    (120, 475, 1100, 5, 0),
    (140, 575, 1220, 5, 12),
    (150, 625, 1340, 5, 12),
    (200, 750, 1940, 0, 12),
    (220, 830, 2100, 8, 12),
    (240, 1150, 2420, 8, 6),
]


def _short(mid: str, duration: float, continuity: str = "continuous") -> MotionSetup:
    s = motion_setup(mid, continuity=continuity)  # type: ignore[arg-type]
    return MotionSetup(id=s.id, motion=s.motion, dt=s.dt, duration=duration, noise_std=s.noise_std)


# ----------------------------------------------------------------- Piecewise.continuity
def test_restart_reading_is_the_table_as_printed():
    m = motion_setup("motion-3", continuity="restart").motion
    assert isinstance(m, Piecewise) and m.continuity == "restart"
    p, v = m.start_states()
    np.testing.assert_array_equal(np.c_[p, v], np.array(TABLE_7, float)[:, 1:])


def test_continuous_reading_joins_the_segments_and_keeps_the_accelerations():
    m = motion_setup("motion-3", continuity="continuous").motion
    assert isinstance(m, Piecewise)
    starts = np.array([s.t_start for s in m.segments])
    eps = 1e-7
    before, after = m.state(starts[1:] - eps), m.state(starts[1:])
    np.testing.assert_allclose(before[0], after[0], atol=1e-5)  # position continuous
    np.testing.assert_allclose(before[1], after[1], atol=1e-5)  # velocity continuous
    np.testing.assert_array_equal(after[2], [s.acceleration for s in m.segments[1:]])
    p, v = m.start_states()
    table = np.array(TABLE_7, float)
    same = np.all(np.isclose(np.c_[p, v], table[:, 1:]), axis=1)
    # Every row but the two at 220 s and 240 s is the previous one carried on.
    assert list(table[~same, 0]) == [220.0, 240.0]
    np.testing.assert_allclose(p[-2:], [[830, 2180], [990, 2420]])


def test_continuous_motion_2_runs_on_from_the_first_row():
    m = motion_setup("motion-2", continuity="continuous").motion
    p, v, a = m.state(np.array([200.0, 300.0]))
    np.testing.assert_allclose(p[0], [10000.0, 200000.0])
    np.testing.assert_allclose(v[0], [100.0, 2000.0])
    np.testing.assert_allclose(v[1], [100 - 0.2 * 100, 2000 - 0.9 * 100])
    np.testing.assert_allclose(a[1], [-0.2, -0.9])


def test_continuity_is_validated():
    segs = (Segment(t_start=0.0, position=(0.0, 0.0)),)
    with pytest.raises(ValueError, match="continuity"):
        Piecewise(segments=segs, continuity="smooth")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="continuity"):
        motion_setup("motion-2", continuity="smooth")  # type: ignore[arg-type]


# ----------------------------------------------------------------- parameter set
def test_parameter_set_follows_the_envelope_rule():
    env = Envelope(a_max=4.0, tau_m=2.0, v0_max=3.0, dt=0.25)
    p = envelope_tracker(env)
    j = 4.0 / 2.0
    assert p["cv_sigma2"] == pytest.approx(16 * 0.25)
    assert p["ca_sigma2"] == pytest.approx(j**2 * 0.25)
    assert p["singer_sigma2"] == p["sigma2_init"] == pytest.approx(16 / 3)
    assert p["singer_alpha"] == p["agauss_alpha"] == p["igauss_alpha"] == 0.5
    # The IMM's modes bracket the single models' alpha (the TrackerConfig defaults' ratios).
    assert p["imm_alphas"] == pytest.approx((0.05, 0.5, 2.0))
    assert p["imm_alphas"][1] == p["igauss_alpha"]
    assert p["sigma2_floor"] == pytest.approx((j * 0.25) ** 2)
    assert p["init_velocity_std"] == 3.0
    assert p["init_acceleration_std"] == pytest.approx(math.sqrt(16 / 3))
    assert p["fuzzy"] == {"acceleration_scale": 4.0}
    # The study's set: the rule, with the fuzzy lambda chosen on held-out motions.
    assert {**envelope_tracker(Envelope()), "fuzzy": SECTION42_FUZZY} == SECTION42_TRACKER
    TrackerConfig.model_validate(SECTION42_TRACKER)  # a valid configuration


@pytest.mark.parametrize("field", ["a_max", "tau_m", "v0_max", "dt"])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.inf, math.nan])
def test_envelope_rejects_bad_values(field: str, bad: float):
    with pytest.raises(ValueError, match=field):
        Envelope(**{field: bad})


# ----------------------------------------------------------------- error definitions
@pytest.mark.parametrize("model", MODELS)
def test_batched_seeds_equal_track_motion(model: str):
    setup = _short("motion-3", 30.0)
    seeds = (0, 1, 7)
    series = prediction_errors(setup, model=model, seeds=seeds, horizons=(1, 3))
    for h in (1, 3):
        sc = scores(series, horizon=h, warmup_s=0.0)
        for i, seed in enumerate(seeds):
            ref = track_motion(
                setup.motion,
                model=model,
                seed=seed,
                noise_std=setup.noise_std,
                dt=setup.dt,
                horizon=h,
                tracker_overrides=SECTION42_TRACKER,
                duration=setup.duration,
            )
            assert sc["rmse"][i, 0] == pytest.approx(ref["rmse_x"], rel=1e-9, abs=1e-12)
            assert sc["rmse"][i, 1] == pytest.approx(ref["rmse_y"], rel=1e-9, abs=1e-12)
            assert sc["me"][i, 0] == pytest.approx(ref["me_x"], rel=1e-9, abs=1e-12)
            assert sc["me"][i, 1] == pytest.approx(ref["me_y"], rel=1e-9, abs=1e-12)


@pytest.mark.parametrize(("model", "acc"), [("cv", (0.0, 0.0)), ("ca", (0.5, -0.3))])
def test_noiseless_matched_model_predicts_the_truth(model: str, acc: tuple[float, float]):
    # A model-matched, noiseless track: after the warm-up the h-step prediction hits the
    # true position at t_k (an off-by-one in the error's time index would leave v * dt).
    motion = ConstantAcceleration(position=(3.0, -2.0), velocity=(4.0, 7.0), acceleration=acc)
    setup = MotionSetup(id="m", motion=motion, dt=0.5, duration=120.0, noise_std=0.0)
    s = prediction_errors(setup, model=model, seeds=(0,), horizons=(1, 4))
    for h in (1, 4):
        sc = scores(s, horizon=h, warmup_s=60.0)
        assert np.all(sc["rmse"] < 2e-3), (h, sc["rmse"])
    assert np.all(np.isnan(s.errors[4][:4])) and np.all(np.isfinite(s.errors[4][4:]))


def test_warmup_mask_counts_predictions_made_after_it():
    s = prediction_errors(_short("motion-1", 20.0), model="cv", seeds=(0,), horizons=(2,))
    kept = s.kept(2, 5.0)
    # t = 0 .. 20 s by 0.5 s; predictions made at t >= 5 s target t >= 6 s.
    assert kept.sum() == int((20.0 - 6.0) / 0.5) + 1
    assert s.t[kept][0] == pytest.approx(6.0)
    with pytest.raises(ValueError, match="warmup_s"):
        scores(s, horizon=2, warmup_s=50.0)


def test_bad_arguments_raise():
    setup = _short("motion-1", 5.0)
    with pytest.raises(ValueError, match="seeds"):
        prediction_errors(setup, model="cv", seeds=())
    with pytest.raises(ValueError, match="horizons"):
        prediction_errors(setup, model="cv", seeds=(0,), horizons=(0,))
    with pytest.raises(ValueError, match="noise_std"):
        prediction_errors(setup, model="cv", seeds=(0,), noise_std=-1.0)
    with pytest.raises(ValueError, match="model"):
        prediction_errors(setup, model="cv", seeds=(0,), tracker_overrides={"model": "ca"})
    with pytest.raises(ValueError, match="seeds"):
        run_study(seeds=0)


def test_adaptive_models_record_their_variance_and_the_floor():
    s = prediction_errors(_short("motion-1", 30.0), model="igauss", seeds=(0, 1))
    assert s.sigma2 is not None and s.sigma2.shape == (61, 2, 2)
    assert np.all(s.sigma2 >= s.floor * (1 - 1e-12))
    assert 0.0 <= s.floor_fraction(10.0) <= 1.0
    assert math.isnan(
        prediction_errors(_short("motion-1", 5.0), model="ca", seeds=(0,)).floor_fraction(0.0)
    )


# ----------------------------------------------------------------- the page
@pytest.fixture(scope="module")
def page(tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path]:
    out = tmp_path_factory.mktemp("repro")
    text, cells = reproduce_page(out, quick=True)
    _CELLS["quick"] = cells
    return text, out


_CELLS: dict[str, object] = {}


def test_page_verdicts_are_the_claims_verdicts(page: tuple[str, Path]):
    """The page's verdict table and the reproduction's claims judge by the same rules (the
    page once kept its own copy of an older band rule, so the two could disagree)."""
    from studies.reproduce.claims import section42_claims

    text, _ = page
    claims = {c.id: c.verdict for c in section42_claims(_CELLS["quick"])}  # type: ignore[arg-type]
    rows = re.findall(r"^\| I-Gauss \+ IMM \| (.+?) \| .* \| \*\*(.+?)\*\* \|$", text, re.M)
    on_page = {claim: verdict for claim, verdict in rows}
    assert on_page["RMSE in x and y within [0, 1]"] == claims["s42-rmse-band"]
    assert on_page["ME in x and y within [-0.1, 0.1]"] == claims["s42-me-band"]
    assert on_page["lower RMSE than CV, CA and adaptive Gauss"] == claims["s42-better"]


def test_page_has_verdicts_tables_and_figures(page: tuple[str, Path]):
    text, out = page
    verdicts = re.findall(r"\| \*\*(reproduced|partly|not reproduced)\*\* \|$", text, re.M)
    assert len(verdicts) == 6  # 3 claims x (I-Gauss + IMM, I-Gauss single)
    for claim in ("within [0, 1]", "within [-0.1, 0.1]", "CV, CA and adaptive Gauss"):
        assert claim in text
    for name in re.findall(r"\]\(img/([\w.-]+\.png)\)", text):
        data = (out / "img" / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert len(re.findall(r"\]\(img/", text)) == 3
    assert "3 measurement-noise seeds" in text and "Not run with `--quick`" in text
    # Every motion x model row of the results table is there.
    for model in ("CV", "CA", "Singer", "adaptive Gauss", "I-Gauss (single)", "I-Gauss + IMM"):
        assert len(re.findall(rf"\| motion-\d \| {re.escape(model)} \|", text)) == 4


def test_page_lists_the_parameter_set_and_the_readings(page: tuple[str, Path]):
    text, _ = page
    for field in SECTION42_TRACKER:
        assert f"`{field}`" in text or f"`fuzzy.{field}`" in text or field == "fuzzy"
    assert "`fuzzy.acceleration_scale` | 0.123 |" in text
    assert "| `sigma2_floor` | 0.25 |" in text
    assert "180000 m" in text  # the Table 6 jump at 200 s
    assert '`continuity = "restart"`' in text
    assert "warm-up" in text and "1-step prediction" in text

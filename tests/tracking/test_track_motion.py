"""studies.track.track_motion: the Section 4.2 error definitions."""

from __future__ import annotations

import math

import pytest
from pydantic import ValidationError

from studies.track import track_motion
from toolkit.motion import Circular, ConstantAcceleration

KEYS = {"motion", "model", "seed", "rmse_x", "rmse_y", "me_x", "me_y", "nees_mean", "nis_mean"}


def test_keys_and_determinism() -> None:
    motion = Circular(radius=20.0, angular_rate_deg_s=3.0)
    kw = {"model": "igauss", "noise_std": 0.2, "dt": 0.5, "horizon": 5, "duration": 60.0}
    a = track_motion(motion, seed=1, **kw)  # type: ignore[arg-type]
    assert set(a) == KEYS and a["motion"] == "circular" and a["model"] == "igauss"
    assert a == track_motion(motion, seed=1, **kw)  # type: ignore[arg-type]
    assert a["rmse_x"] != track_motion(motion, seed=2, **kw)["rmse_x"]  # type: ignore[arg-type]


@pytest.mark.parametrize("model", ["raw", "cv", "ca", "singer", "agauss", "igauss", "imm-igauss"])
def test_stationary_noiseless_point_has_zero_error(model: str) -> None:
    still = ConstantAcceleration(position=(3.0, -4.0))
    r = track_motion(still, model=model, seed=0, noise_std=0.0, dt=0.5, horizon=3, duration=20.0)
    # Exactly 0 for single filters; the IMM's mixing leaves rounding-level residues.
    assert max(abs(r[k]) for k in ("rmse_x", "rmse_y", "me_x", "me_y")) < 1e-12
    assert r["nees_mean"] < 1e-20 and r["nis_mean"] < 1e-20


def test_raw_prediction_error_matches_its_closed_form() -> None:
    # raw on a still point: e_k = (1 + h) n_k - h n_{k-1}, so RMSE^2 = s^2 ((1 + h)^2 + h^2).
    s, h = 0.3, 2
    r = track_motion(
        ConstantAcceleration(position=(0.0, 0.0)),
        model="raw",
        seed=5,
        noise_std=s,
        dt=0.5,
        horizon=h,
        duration=2000.0,
    )
    expected = s * math.sqrt((1 + h) ** 2 + h**2)
    assert r["rmse_x"] == pytest.approx(expected, rel=0.05)
    assert r["rmse_y"] == pytest.approx(expected, rel=0.05)
    assert abs(r["me_x"]) < 0.05


def test_bad_arguments() -> None:
    still = ConstantAcceleration(position=(0.0, 0.0))
    kw = {"model": "cv", "seed": 0, "noise_std": 0.1, "dt": 0.5}
    with pytest.raises(ValueError, match="horizon"):
        track_motion(still, horizon=0, **kw)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="duration"):
        track_motion(still, horizon=5, duration=1.0, **kw)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="model"):
        track_motion(still, horizon=1, tracker_overrides={"model": "ca"}, **kw)  # type: ignore[arg-type]
    with pytest.raises(ValidationError):
        track_motion(still, horizon=1, tracker_overrides={"bogus": 1}, **kw)  # type: ignore[arg-type]

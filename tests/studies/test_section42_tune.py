"""The held-out motions and the Optuna study that chose the Section 4.2 fuzzy lambda."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from studies.section42 import SECTION42_FUZZY, SECTION42_TRACKER, Envelope
from studies.section42.heldout import KINDS, heldout_motions
from studies.section42.tune_fuzzy import (
    current_fuzzy,
    default_params,
    evaluate,
    fuzzy_from_params,
    main,
    tune,
)
from toolkit.motion import Circular, ConstantAcceleration, Piecewise
from toolkit.tracking import TrackerConfig
from toolkit.tracking.fuzzy import FuzzyConfig


def test_heldout_motions_are_seeded_and_inside_the_envelope():
    env = Envelope()
    a, b = heldout_motions(2), heldout_motions(2)
    assert [m.motion for m in a] == [m.motion for m in b]
    assert [m.motion for m in heldout_motions(2, seed=1)] != [m.motion for m in a]
    assert [m.id for m in a[:3]] == [f"heldout-{k}-0" for k in KINDS]
    types = (Piecewise, ConstantAcceleration, Circular)
    for m, kind in zip(a, KINDS * 2, strict=True):
        assert isinstance(m.motion, types[KINDS.index(kind)])
        assert (m.dt, m.noise_std) == (env.dt, 0.5)
        t = np.arange(0.0, m.duration + 1e-9, m.dt)
        p, v, acc = m.motion.state(t)
        assert np.all(np.isfinite(p))
        # Speeds within v0_max (plus the accelerating kind's gain), accelerations within
        # v0_max / tau_m: the class SECTION42_TRACKER's envelope describes.
        assert np.max(np.hypot(*acc.T)) <= env.v0_max / env.tau_m + 1e-9
        if kind != "accelerating":
            assert np.max(np.hypot(*v.T)) <= env.v0_max + 1e-9
        if kind == "turn":  # the position is continuous at the turn
            assert np.max(np.hypot(*np.diff(p, axis=0).T)) <= env.v0_max * env.dt + 1e-9


@pytest.mark.parametrize(
    ("kw", "name"), [({"n_per_kind": 0}, "n_per_kind"), ({"seed": -1}, "seed")]
)
def test_heldout_motions_reject_bad_arguments(kw: dict, name: str):
    with pytest.raises(ValueError, match=name):
        heldout_motions(**kw)


def test_search_space_gives_valid_configs():
    p = default_params()
    f = fuzzy_from_params(p)
    cfg = FuzzyConfig.model_validate(f)
    assert cfg.output_levels[2] == pytest.approx(0.10)
    assert cfg.acceleration_terms == FuzzyConfig().acceleration_terms  # warp 1: uniform
    warped = FuzzyConfig.model_validate(fuzzy_from_params({**p, "innovation_warp": 0.5}))
    assert warped.innovation_terms[2][1] == pytest.approx(math.sqrt(0.5))
    TrackerConfig.model_validate(SECTION42_TRACKER)


def test_tune_starts_from_the_default_and_never_reports_worse():
    out = tune(trials=3, seed=0, n_per_kind=1)
    assert out["best_log_rmse"] <= out["first_trial_log_rmse"]
    assert out["first_trial_log_rmse"] == pytest.approx(
        evaluate(fuzzy_from_params(default_params()), n_per_kind=1)["log_rmse"]
    )
    FuzzyConfig.model_validate(out["fuzzy"])
    assert tune(trials=3, seed=0, n_per_kind=1) == out  # seeded sampler: reproducible


def test_committed_fuzzy_beats_the_untuned_one_on_heldout_motions():
    tuned = evaluate(SECTION42_FUZZY, n_per_kind=1)
    before = evaluate(current_fuzzy(), n_per_kind=1)
    assert tuned["log_rmse"] < before["log_rmse"] - 0.01


def test_cli_bad_flag_exits_2_with_one_line():
    r = subprocess.run(
        [sys.executable, "-m", "studies.section42.tune_fuzzy", "--trials", "zero"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == ["--trials: must be an integer >= 1, got 'zero'"]


def test_cli_prints_json(capsys: pytest.CaptureFixture[str]):
    assert main(["--trials", "1", "--per-kind", "1"]) == 0
    assert '"best_log_rmse"' in capsys.readouterr().out

"""Tuning a user can judge: trial 0 runs the default settings, the summary says how much the
best beat it (and on which seeds), and ``--plot`` shows the history and the importances."""

import json

import pytest

from studies.cli import main
from studies.tune.config import load_tune
from studies.tune.run import (
    default_params,
    default_summary_line,
    default_vs_best,
    importances,
    open_study,
)


def test_default_params_are_the_base_settings_clipped_into_the_space():
    cfg = load_tune(None, overrides={"planner": "vo", "suite": "smoke"})
    assert default_params(cfg) == {
        "planner.horizon_s": 5.6, "planner.safety.margin": 0.65, "planner.safety.sqrt_scale": 0.5,
    }  # fmt: skip
    raw = {
        "planner": "vo",
        "suite": "smoke",
        "base": {"planner": {"horizon_s": 50.0, "safety": {"margin": 1.5}}},
    }
    from studies.tune.config import resolve_tune

    cfg = resolve_tune(raw, source="t")
    got = default_params(cfg)
    assert got["planner.horizon_s"] == 20.0  # clipped to the top of the range
    assert got["planner.safety.margin"] == 1.5  # [base] applies


def test_trial_zero_is_the_default_and_the_summary_compares(tmp_path, capsys):
    storage = tmp_path / "s.optuna.log"
    plot = tmp_path / "h.png"
    args = ["tune", "--planner", "vo", "--suite", "smoke", "--trials", "4", "--storage",
            str(storage), "--plot", str(plot), "--json"]  # fmt: skip
    assert main(args) == 0
    doc = json.loads(capsys.readouterr().out)
    cfg = load_tune(None, overrides={"planner": "vo", "suite": "smoke", "storage": str(storage)})
    study = open_study(cfg, resume=True, create=False)
    first = min(study.trials, key=lambda t: t.number)
    assert first.user_attrs.get("default") is True
    assert first.params == pytest.approx(default_params(cfg))
    cmp = doc["versus_default"]
    assert cmp["default"]["number"] == first.number
    assert cmp["seeds"] == [0] and cmp["episodes"] == [["paper-s4", 0]]
    assert cmp["improvement"] == pytest.approx(cmp["default"]["weighted"] - cmp["best"]["weighted"])
    assert cmp["improvement"] >= 0
    line = default_summary_line(default_vs_best(study, cfg))
    assert "trial 0" in line and "seeds 0" in line
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    imp = importances(study, cfg)
    assert set(imp) <= set(default_params(cfg)) and (
        not imp or sum(imp.values()) == pytest.approx(1)
    )


def test_resume_does_not_enqueue_the_default_again(tmp_path, capsys):
    storage = tmp_path / "s.optuna.log"
    base = ["tune", "--planner", "vo", "--suite", "smoke", "--storage", str(storage), "--quiet"]
    assert main([*base, "--trials", "2"]) == 0
    assert main([*base, "--trials", "3", "--resume"]) == 0
    capsys.readouterr()
    cfg = load_tune(None, overrides={"planner": "vo", "suite": "smoke", "storage": str(storage)})
    study = open_study(cfg, resume=True, create=False)
    assert sum(bool(t.user_attrs.get("default")) for t in study.trials) == 1

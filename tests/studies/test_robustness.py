"""The robustness study: conditions crossed with variants, and the page's distinct-episode rule."""

from __future__ import annotations

from pathlib import Path

import pytest

from studies.robustness import breaks_first, distinct_episodes, tabulate
from studies.sweep.config import load_study, resolve_study
from toolkit.errors import ConfigError

CONFIG = Path(__file__).resolve().parents[2] / "studies" / "configs" / "robustness.toml"


def test_shipped_config_crosses_every_variant_with_every_condition() -> None:
    study = load_study(CONFIG)
    names = [v.name for v in study.variants]
    assert len(names) == 6 * 7  # tapf, vo, dwa, sbmpc, scd-sapf+sa, nmpc-eq2; 7 conditions
    assert "nmpc-eq2@eq2-c0.5-cross-unknown" in names
    v = next(v for v in study.variants if v.name == "tapf@eq2-c0.5-follow")
    assert v.scenario_overrides == {
        "vehicle.plant": "eq2",
        "current.speed": 0.5,
        "current.direction_deg": 90.0,
        "current.estimate": "true-mean",
    }
    hulls = {v.scenario_overrides.get("vehicle.hull") for v in study.variants}
    assert hulls == {None, "remus100-strip", "remus100-fossen"}
    assert study.baseline == "scd-sapf+sa@eq1"
    # >= 20 encounters per cell, the same in every cell (paired).
    assert len(study.scenarios) * len(study.seeds) >= 20


def _raw(**extra):
    return {"planners": ["tapf"], "scenarios": ["paper-s4"], **extra}


def test_conditions_validate_like_scenario_overrides() -> None:
    with pytest.raises(ConfigError) as exc:
        resolve_study(
            _raw(conditions=[{"name": "bad", "scenario_overrides": {"vehicle.plant": "eq9"}}]),
            source="s.toml",
        )
    assert "plant" in str(exc.value) and "eq9" in str(exc.value)
    with pytest.raises(ConfigError, match="used twice"):
        resolve_study(_raw(conditions=[{"name": "a"}, {"name": "a"}]), source="s.toml")


def _row(variant, scenario, seed, success, clearance=1.0):
    return {
        "variant": variant, "scenario": scenario, "seed": seed, "success": success,
        "captured": success, "collision": not success, "tracking_time_s": 10.0,
        "min_clearance_m": clearance, "max_yaw_rate_radps": 0.1, "max_accel_mps2": 0.1,
        "path_length_m": 5.0,
    }  # fmt: skip


def test_identical_seeds_fold_into_one_sample() -> None:
    rows = [
        _row("p@eq1", "s", 0, True),
        _row("p@eq1", "s", 1, True),
        _row("p@eq1", "s", 2, True, 0.5),
    ]
    assert len(distinct_episodes(rows)) == 2
    tab = tabulate(rows, ["eq1"])
    assert (tab["cells"][("p", "eq1")]["k"], tab["cells"][("p", "eq1")]["n"]) == (2, 2)


def test_breaks_first_names_the_first_worse_condition() -> None:
    rows = [
        _row("p@eq1", "s1", 0, True), _row("p@eq1", "s2", 0, True),
        _row("p@eq2", "s1", 0, True), _row("p@eq2", "s2", 0, True, 0.2),
        _row("p@cur", "s1", 0, False, -0.3), _row("p@cur", "s2", 0, True),
    ]  # fmt: skip
    (line,) = breaks_first(tabulate(rows, ["eq1", "eq2", "cur"]))
    assert "first drops under `cur`" in line and "`s1`" in line and "under `cur` (0.35 m)" in line


def test_one_command_writes_the_page_quick(tmp_path: Path) -> None:
    """``python -m studies.robustness --quick``: runs the slice and writes page and figure;
    a second run reruns nothing and changes no byte."""
    from studies import robustness

    out, fig, res = tmp_path / "r.md", tmp_path / "r.png", tmp_path / "r.parquet"
    argv = ["--config", str(CONFIG), "--quick", "--results", str(res), "--out", str(out),
            "--figure", str(fig)]  # fmt: skip
    assert robustness.main(argv) == 0
    text = out.read_text()
    assert "`vo`" in text and "`eq2-c0.5-cross`" in text and "Paired against `eq2`" in text
    assert "remus100-fossen" in text and "nan" not in text.lower()
    first = (out.read_bytes(), fig.read_bytes())
    assert robustness.main(argv) == 0
    assert (out.read_bytes(), fig.read_bytes()) == first

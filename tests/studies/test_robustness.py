"""The robustness study: conditions crossed with variants, 20 seeded draws per family cell on a
held-out family seed, the step guard before any episode, and the page's distinct-episode rule."""

from __future__ import annotations

from pathlib import Path

import pytest

from studies.robustness import (
    breaks_first,
    distinct_episodes,
    samples_table,
    suite_kind,
    suite_of,
    suites,
    tabulate,
)
from studies.sweep.config import load_study, resolve_study
from toolkit.errors import ConfigError

CONFIG = Path(__file__).resolve().parents[2] / "studies" / "configs" / "robustness.toml"


def test_shipped_config_crosses_every_variant_with_every_condition() -> None:
    study = load_study(CONFIG)
    names = [v.name for v in study.variants]
    # tapf, vo, dwa, sbmpc, scd-sapf+sa, nmpc-eq2; 9 conditions
    assert len(names) == 6 * 9
    est = next(v for v in study.variants if v.name == "nmpc-eq2@eq2-c0.5-cross-observer")
    assert est.scenario_overrides["current.estimate"] == "observer"
    assert "nmpc-eq2@eq2-c0.2-cross-unknown" in names
    v = next(v for v in study.variants if v.name == "tapf@eq2-c0.5-follow")
    assert v.scenario_overrides == {
        "vehicle.plant": "eq2",
        "current.speed": 0.5,
        "current.direction_deg": 90.0,
        "current.estimate": "true-mean",
    }
    # Current speed (0.2, 0.5 m/s), direction (across, with) and known / unknown.
    slow = next(v for v in study.variants if v.name == "vo@eq2-c0.2-cross")
    assert slow.scenario_overrides["current.speed"] == 0.2
    assert slow.scenario_overrides["current.estimate"] == "true-mean"
    unknown = next(v for v in study.variants if v.name == "vo@eq2-c0.2-cross-unknown")
    assert "current.estimate" not in unknown.scenario_overrides
    hulls = {v.scenario_overrides.get("vehicle.hull") for v in study.variants}
    assert hulls == {None, "remus100-strip", "remus100-fossen"}
    assert study.baseline == "scd-sapf+sa@eq1"


def test_every_family_cell_has_twenty_seeded_draws_on_the_held_out_seed() -> None:
    """Each (planner, condition, family) cell: 20 distinct draws under family seed 3 (their
    scenarios differ); the fixed suites keep their five and 22 encounters."""
    from toolkit.scenarios import load_raw
    from toolkit.scenarios.families import parse_case_id

    study = load_study(CONFIG)
    groups = suites(study.scenarios)
    families = [g for g in groups if g not in ("paper", "imazu")]
    assert len(families) == 6
    for name in families:
        cases = [parse_case_id(s) for s in groups[name]]
        assert {c[1] for c in cases} == {3} and sorted(c[2] for c in cases) == list(range(20))
        raws = [repr(load_raw(s)[0]["obstacles"]) for s in groups[name]]
        assert len(set(raws)) == 20, name  # independent draws, not copies
    assert len(groups["paper"]) == 5 and len(groups["imazu"]) == 22
    assert list(study.seeds) == [0]


def _family_seeds(node, out: list) -> None:
    """Every (family, seed) a config refers to: inline family tables and family: strings."""
    import re

    if isinstance(node, dict):
        if "family" in node:
            out.append((node["family"], int(node.get("seed", 0))))
        for v in node.values():
            _family_seeds(v, out)
    elif isinstance(node, list):
        for v in node:
            _family_seeds(v, out)
    elif isinstance(node, str) and node.startswith("family:"):
        m = re.search(r"/seed=(\d+)", node)
        out.append((node.split("/")[0].removeprefix("family:"), int(m.group(1)) if m else 0))


def test_family_seed_3_is_held_out_from_every_other_config() -> None:
    """No other study or tuning config (nor a tuning suite) draws a family case with seed 3,
    so the robustness study's draws were seen by no choice of defaults."""
    import tomllib

    from studies.tune.suites import SUITES, _families_small

    configs = CONFIG.parent
    # Evaluations on the same held-out draws that choose nothing (no default, weight or
    # noise level was picked from their results): the observer's none / observer / true-mean
    # comparison (docs/vehicle.md, "Ocean current").
    evaluation_only = {"current-observer.toml"}
    found: list = []
    for path in sorted(configs.rglob("*.toml")):
        if path == CONFIG or path.name in evaluation_only:
            continue
        refs: list = []
        _family_seeds(tomllib.loads(path.read_text()), refs)
        found += [(path.name, *r) for r in refs]
    for episodes in [*SUITES.values(), _families_small()]:
        refs = []
        _family_seeds([s for s, _ in episodes], refs)
        found += [("suite", *r) for r in refs]
    assert found  # the scan sees the tuning configs' family cases
    assert [f for f in found if f[2] == 3] == []
    own: list = []
    _family_seeds(list(load_study(CONFIG).scenarios), own)
    assert {seed for fam, seed in own if fam != "imazu"} == {3}


def test_samples_table_says_what_each_cell_holds() -> None:
    names = ["paper-s1", "paper-s2", *(f"family:head-on/seed=3/index={i}" for i in range(20)),
             *(f"family:imazu/seed=0/index={i}" for i in range(22))]  # fmt: skip
    assert suite_of("paper-s5-noisy") == "paper" and suite_of(names[3]) == "head-on"
    assert suite_kind("head-on", names[2:22]) == "seeded draws"
    assert suite_kind("imazu", names[22:]) == "fixed encounters"
    assert suite_kind("imazu", ["family:imazu/seed=2/index=0"]) == "seeded draws"
    rows = {r[0]: r for r in samples_table(names, [0])}
    assert rows["`head-on`"][1:] == [
        "20", "independently seeded draws: family seed 3, index 0–19", "0",
    ]  # fmt: skip
    assert rows["`paper`"][1] == "2" and "fixed" in rows["`paper`"][2]
    assert rows["`imazu`"][1] == "22" and "no. 1–22), fixed" in rows["`imazu`"][2]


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
    """``python -m studies.robustness --quick``: runs the slice and writes page and figure,
    with the samples table and a table per suite; a second run reruns nothing and changes no
    byte."""
    from studies import robustness

    out, fig, res = tmp_path / "r.md", tmp_path / "r.png", tmp_path / "r.parquet"
    argv = ["--config", str(CONFIG), "--quick", "--results", str(res), "--out", str(out),
            "--figure", str(fig)]  # fmt: skip
    assert robustness.main(argv) == 0
    text = out.read_text()
    assert "`vo`" in text and "`eq2-c0.5-cross`" in text and "Paired against `eq2`" in text
    assert "remus100-fossen" in text and "nan" not in text.lower()
    assert "| `head-on` | 2 | independently seeded draws: family seed 3, index 0–1 | 0 |" in text
    assert "`head-on` (2 seeded draws per cell): successes / distinct episodes" in text
    assert "`paper` (1 fixed encounters per cell): successes / distinct episodes" in text
    first = (out.read_bytes(), fig.read_bytes())
    assert robustness.main(argv) == 0
    assert (out.read_bytes(), fig.read_bytes()) == first
    # Rendering the result file alone (--no-run) gives the same page.
    assert robustness.main([*argv, "--no-run"]) == 0
    assert (out.read_bytes(), fig.read_bytes()) == first


def test_too_coarse_step_exits_2_before_any_episode(tmp_path: Path, capsys) -> None:
    """The issue's ``dt=1, sim.substeps=1, vehicle.rk4_steps=1`` as a condition: refused once,
    up front, with one line naming the condition and the largest stable step; nothing runs and
    nothing is written."""
    from studies import robustness

    cfg = tmp_path / "coarse.toml"
    cfg.write_text(
        'planners = ["tapf"]\nscenarios = ["paper-s4"]\nsim = { substeps = 1 }\n'
        '[[conditions]]\nname = "eq1"\n'
        '[[conditions]]\nname = "eq2-coarse"\n'
        'scenario_overrides = { "vehicle.plant" = "eq2", "dt" = 1.0, "vehicle.rk4_steps" = 1 }\n'
    )
    out, fig, res = tmp_path / "r.md", tmp_path / "r.png", tmp_path / "r.parquet"
    argv = ["--config", str(cfg), "--results", str(res), "--out", str(out), "--figure", str(fig)]
    assert robustness.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    for word in ("eq2-coarse", "paper-s4", "sim.substeps", "largest stable step"):
        assert word in err, (word, err)
    assert not res.exists() and not out.exists() and not fig.exists()
    assert not list(tmp_path.glob("r.parquet*"))  # no journal either


def test_bad_config_exits_2_with_one_line(tmp_path: Path, capsys) -> None:
    from studies import robustness

    assert robustness.main(["--config", str(tmp_path / "missing.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "missing.toml" in err and "Traceback" not in err


def test_the_conditions_cut_for_the_budget_are_ready_to_enable() -> None:
    """The commented-out conditions the config names as cut (0.5 m/s unknown cross, 0.5 m/s
    head current) resolve as written once uncommented."""
    import tomllib

    text = CONFIG.read_text()
    block = text[text.index("# Cut for the CPU budget") :].splitlines()[1:]
    raw = tomllib.loads("\n".join(line.removeprefix("#").removeprefix(" ") for line in block))
    names = [c["name"] for c in raw["conditions"]]
    assert names == ["eq2-c0.5-cross-unknown", "eq2-c0.5-head"]
    study = resolve_study(_raw(conditions=raw["conditions"]), source="s.toml")
    head = next(v for v in study.variants if v.name == "tapf@eq2-c0.5-head")
    assert head.scenario_overrides["current.direction_deg"] == 270.0

"""Study configs: resolution, task keys, pairing, and one-line errors for bad configs."""

from __future__ import annotations

from pathlib import Path

import pytest

from studies.sweep.config import load_study, parse_out, resolve_study
from studies.sweep.tasks import expand_tasks
from toolkit.errors import ConfigError

BASE = """
name = "t"
planners = ["tapf"]
scenarios = ["paper-s4"]
seeds = 2
"""


def _write(tmp_path: Path, text: str, name: str = "study.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_flags_style_study_resolves_variants_scenarios_and_seeds(tmp_path: Path):
    study = resolve_study(
        {
            "planners": ["tapf"],
            "scenarios": ["paper-s4", "family:head-on/count=2/seed=3"],
            "seeds": 3,
            "variants": [{"name": "tapf-k10", "planner": "tapf", "planner_params": {"k_rep": 10}}],
        },
        source="flags",
        out=str(tmp_path / "r.parquet"),
    )
    assert [v.name for v in study.variants] == ["tapf", "tapf-k10"]
    # Parameters are complete: defaults filled in, so the hash names what ran.
    assert study.variants[0].planner_params["k_rep"] == 5.0
    assert study.variants[1].planner_params["k_rep"] == 10.0
    assert study.scenarios == (
        "paper-s4",
        "family:head-on/seed=3/index=0",
        "family:head-on/seed=3/index=1",
    )
    assert study.seeds == (0, 1, 2)
    assert study.out == tmp_path / "r.parquet"


def test_tasks_are_paired_and_keyed_by_resolved_config():
    raw = {
        "planners": ["tapf"],
        "variants": [{"name": "k10", "planner": "tapf", "planner_params": {"k_rep": 10.0}}],
        "scenarios": ["paper-s4", "paper-s5"],
        "seeds": 2,
    }
    tasks = expand_tasks(resolve_study(raw, source="x"))
    assert len(tasks) == 2 * 2 * 2
    assert len({t.task_key for t in tasks}) == len(tasks)
    by_variant: dict[str, set] = {}
    for t in tasks:
        by_variant.setdefault(t.variant, set()).add((t.scenario, t.seed))
    assert by_variant["tapf"] == by_variant["k10"]  # same seeds for every variant
    # Renaming or reordering variants keeps the keys; changing a parameter does not.
    renamed = {**raw, "variants": [{**raw["variants"][0], "name": "other"}]}
    assert {t.task_key for t in expand_tasks(resolve_study(renamed, source="x"))} == {
        t.task_key for t in tasks
    }
    changed = {**raw, "variants": [{**raw["variants"][0], "planner_params": {"k_rep": 11.0}}]}
    keys2 = {t.task_key for t in expand_tasks(resolve_study(changed, source="x"))}
    assert len(keys2 & {t.task_key for t in tasks}) == 4  # only the default tapf variant


def test_seed_entropy_draws_distinct_reproducible_seeds():
    a = resolve_study({**_min(), "seeds": 5, "seed_entropy": 42}, source="x").seeds
    b = resolve_study({**_min(), "seeds": 5, "seed_entropy": 42}, source="x").seeds
    c = resolve_study({**_min(), "seeds": 5, "seed_entropy": 43}, source="x").seeds
    assert a == b != c and len(set(a)) == 5


def _min() -> dict:
    return {"planners": ["tapf"], "scenarios": ["paper-s4"]}


def test_scenario_files_are_relative_to_the_config(tmp_path: Path):
    (tmp_path / "sc").mkdir()
    (tmp_path / "sc" / "mine.toml").write_text(
        "dt = 0.5\nt_max = 20.0\n[auv]\nposition = [0.0, 0.0]\n[target]\nposition = [0.0, 10.0]\n"
    )
    p = _write(tmp_path, BASE.replace('["paper-s4"]', '["sc/mine.toml"]'))
    study = load_study(p)
    assert study.scenarios == (str(tmp_path / "sc" / "mine.toml"),)
    assert study.out == Path("t.parquet")


BAD = [
    # (config text, field named, value named)
    (BASE.replace('["tapf"]', '["nope"]'), "planners.0", "'nope'"),
    (BASE + 'solvers = ["nope"]\n', "solvers.0", "'nope'"),
    (BASE.replace('["paper-s4"]', "[]"), "scenarios", "[]"),
    (BASE.replace('["tapf"]', "[]"), "planners", "[]"),
    (BASE.replace("seeds = 2", "seeds = []"), "seeds", "[]"),
    (BASE.replace("seeds = 2", "seeds = 0"), "seeds", "0"),
    (BASE + "colour = 3\n", "colour", "3"),
    (BASE + 'out = "s3://bucket/r.parquet"\n', "out", "'s3://bucket/r.parquet'"),
    (BASE + 'out = "results.csv"\n', "out", "'results.csv'"),
    (BASE.replace('["paper-s4"]', '["paper-s9"]'), "scenarios.0", "'paper-s9'"),
    (BASE.replace('["paper-s4"]', '[{family = "nope", count = 2}]'), "scenarios.0", "'nope'"),
    (BASE.replace('["paper-s4"]', '["family:head-on/count=x"]'), "scenarios.0", "count=x"),
    (BASE + 'baseline = "nope"\n', "baseline", "'nope'"),
    (BASE + 'reading = "nope.toml"\n', "reading", "'nope.toml'"),
    (BASE + '[[variants]]\nname = "v"\nplanner = "tapf"\nreading = 3\n', "variants.0.reading", "3"),
    (BASE + '[[variants]]\nname = "v"\nplanner = "nope"\n', "variants.0.planner", "'nope'"),
    (
        BASE + '[[variants]]\nname = "v"\nplanner = "tapf"\nplanner_params = {k_rep = -1}\n',
        "variants.0.planner.k_rep",
        "-1",
    ),
    (BASE + '[[variants]]\nname = "v"\nplanner = "tapf"\ncolour = 1\n', "variants.0.colour", "1"),
    (
        BASE + '[[variants]]\nname = "v"\nplanner = "tapf"\nsolver = "sa"\n',
        "variants.0.solver",
        "'sa'",
    ),
    (
        BASE + '[[variants]]\nname = "tapf"\nplanner = "tapf"\nplanner_params = {k_rep = 9.0}\n',
        "variants",
        "'tapf'",
    ),
    (BASE + '[[variants]]\nname = "same"\nplanner = "tapf"\n', "variants", "'same'"),
    (
        BASE + '[[variants]]\nname = "v"\nplanner = "tapf"\nscenario_overrides = {dt = -1.0}\n',
        "variants.v.scenario_overrides.dt",
        "-1.0",
    ),
    (
        BASE + '[[variants]]\nname = "v"\nplanner = "tapf"\nsim = {substeps = 0}\n',
        "variants.0.sim.substeps",
        "0",
    ),
    (
        BASE + '[[variants]]\nname = "v"\nplanner = "tapf"\ntracker = {colour = 1}\n',
        "variants.0.tracker.colour",
        "1",
    ),
]


@pytest.mark.parametrize(("text", "field", "value"), BAD)
def test_bad_configs_name_file_field_and_value(tmp_path: Path, text: str, field: str, value: str):
    p = _write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_study(p)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(f"{p}: ")
    assert f"field '{field}'" in msg
    assert value in msg


def test_malformed_and_missing_files_are_config_errors(tmp_path: Path):
    with pytest.raises(ConfigError, match="malformed TOML"):
        load_study(_write(tmp_path, "name = \n"))
    with pytest.raises(ConfigError, match="file not found"):
        load_study(tmp_path / "missing.toml")


def test_storage_urls():
    assert parse_out("file:///tmp/x/r.parquet", "s") == Path("/tmp/x/r.parquet")
    assert parse_out("r.parquet", "s", base=Path("/a")) == Path("/a/r.parquet")
    for bad in ("http://h/r.parquet", "gs://b/r.parquet", "file://relative/r.parquet", "r.txt"):
        with pytest.raises(ConfigError):
            parse_out(bad, "s")


def test_shipped_study_configs_load():
    from importlib import resources

    configs = resources.files("studies") / "configs"
    smoke = load_study(Path(str(configs / "smoke.toml")))
    assert [v.name for v in smoke.variants] == ["tapf", "scd-sapf+sa"]
    assert smoke.scenarios == ("paper-s4",) and smoke.seeds == (0, 1)
    abl = load_study(Path(str(configs / "ablations.toml")))
    names = [v.name for v in abl.variants]
    assert names[:2] == ["tapf", "scd-sapf"] and abl.baseline == "scd-sapf"
    v = {x.name: x for x in abl.variants}
    assert v["scd-sapf"].tracker["model"] == "imm-igauss"
    assert v["no-imm"].tracker["model"] == "igauss"
    assert v["const-lambda"].tracker["fuzzy"]["output_levels"] == [0.1] * 5
    assert v["risk-literal"].planner_params["scd"]["risk_radius"]["variant"] == "literal"
    assert {v[s].solver for s in ("dual-annealing", "gradient", "mpc", "qp")} == {
        "dual-annealing",
        "gradient",
        "mpc",
        "qp",
    }
    assert len(abl.scenarios) == 18 and abl.seeds == (0, 1, 2)


def test_the_reading_is_part_of_a_variant_and_its_tasks():
    # A reading ablation: the same planner under the primary reading and the files as written.
    raw = {
        "planners": ["tapf"],
        "variants": [{"name": "as-written", "planner": "tapf", "reading": "none"}],
        "scenarios": ["paper-s4"],
    }
    study = resolve_study(raw, source="x")
    v = {x.name: x for x in study.variants}
    assert v["tapf"].reading == "primary" and v["as-written"].reading == "none"
    assert v["tapf"].config_hash != v["as-written"].config_hash
    # The primary reading's TAPF parameters, the defaults under "none".
    assert v["tapf"].planner_params["attraction"] == "unit"
    assert v["as-written"].planner_params["attraction"] == "linear"
    assert {t.variant: t.reading for t in expand_tasks(study)} == {
        "tapf": "primary",
        "as-written": "none",
    }
    # --reading (the study's key) reaches the variants that name none.
    one = {**raw, "variants": [{"name": "k9", "planner": "tapf", "planner_params": {"k_rep": 9}}]}
    study = resolve_study({**one, "reading": "none"}, source="x")
    assert {x.reading for x in study.variants} == {"none"}

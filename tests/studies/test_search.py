"""`auvoa reproduce --search`: claims over reading combinations, on the sweep store."""

import json

import pytest

from studies.reproduce.claims import Claim
from studies.reproduce.readings import AXES, primary_reading
from studies.reproduce.search import GroupResult, _combos, main_search, summarise


def claim(cid, verdict):
    return Claim(cid, "4.1", cid, "", {}, verdict, "why")


def test_combos_are_the_product_of_unfixed_axes():
    cs = _combos(("tapf_attraction", "tapf_speed"), {"tapf_speed": "constant"})
    assert cs == [
        {"tapf_attraction": a, "tapf_speed": "constant"}
        for a in AXES["tapf_attraction"].alternatives
    ]


def test_summary_names_where_each_claim_holds_and_the_best_set():
    p = primary_reading()
    combos = [
        {"tapf_attraction": p.tapf_attraction, "tapf_speed": "constant"},
        {"tapf_attraction": p.tapf_attraction, "tapf_speed": "projection"},
    ]
    g = GroupResult(
        ("tapf_attraction", "tapf_speed"),
        combos,
        [
            [claim("s1-tapf-deadlock", "partly"), claim("s1-scd-passes", "reproduced")],
            [claim("s1-tapf-deadlock", "reproduced"), claim("s1-scd-passes", "reproduced")],
        ],
        "exhaustive",
    )
    s = summarise([g])
    d = s["claims"]["s1-tapf-deadlock"]
    assert d["primary"] == "partly"
    assert d["one_axis_changes"] == {"tapf_speed=projection": "reproduced"}
    assert d["holds_in"] == 1 and d["holds_nearest"]["tapf_speed"] == "projection"
    assert s["best_set"]["tapf_speed"] == "projection" and s["best_set_reproduced"] == 2
    assert s["primary_reproduced"] == 1


def test_unknown_fixed_axis_is_refused(tmp_path):
    with pytest.raises(ValueError, match="colour"):
        main_search(out=tmp_path, quick=True, fixed={"colour": 1})


@pytest.mark.slow
def test_quick_search_is_journaled_and_resumable(tmp_path):
    p = primary_reading()
    fixed = {a: v for a, v in p.choices().items() if a not in ("tapf_attraction", "table6_ay")}
    doc = main_search(out=tmp_path, quick=True, executor="serial", fixed=fixed)
    assert len(doc["claims"]) == 19
    assert [g["combinations"] for g in doc["groups"]] == [2, 2]
    assert (tmp_path / ".search" / "quick.parquet").exists()
    page = (tmp_path / "readings.md").read_text()
    assert "tapf_attraction=linear" in page and "table6_ay=printed" in page
    # A rerun finds every episode in the store and writes the same bytes.
    again = main_search(out=tmp_path, quick=True, executor="serial", fixed=fixed)
    assert again == doc
    assert (tmp_path / "readings.md").read_text() == page
    assert json.loads((tmp_path / "search.json").read_text()) == doc


@pytest.mark.parametrize("part", ["parquet", "journal"])
def test_a_corrupt_hidden_cache_is_rebuilt(tmp_path, part, capsys):
    from studies.reproduce.search import rebuild_if_corrupt
    from studies.sweep.store import ResultStore

    store = tmp_path / ".search" / "quick.parquet"
    store.parent.mkdir()
    rs = ResultStore(store)
    bad = rs.path if part == "parquet" else rs.journal
    bad.write_bytes(b"\xff\xfenot a parquet file\n")
    if part == "journal":
        try:
            rs.load()
        except (OSError, ValueError):
            pass
        else:
            pytest.skip("the store reads this journal line as torn, nothing to rebuild")
    assert rebuild_if_corrupt(store) is True
    assert not bad.exists()
    assert "rebuilding" in capsys.readouterr().err
    assert rebuild_if_corrupt(store) is False  # an empty cache is a good one

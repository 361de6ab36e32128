"""`auvoa reproduce --quick --json`: 19 claim records whose verdicts match the golden file."""

import copy
import json
import subprocess
import sys
from pathlib import Path

import pytest

GOLDEN = Path(__file__).parent / "golden" / "claims-primary-quick.json"
FIELDS = {
    "id",
    "section",
    "claim",
    "paper",
    "ours",
    "verdict",
    "reason",
    "axes",
    "rule",
    "rules_version",
}


def verdict_changes(doc: dict, golden: dict) -> list[str]:
    """Claims whose verdict differs from the golden file (and claims missing on either side)."""
    ours = {c["id"]: c["verdict"] for c in doc["claims"]}
    want = golden["verdicts"]
    return [
        f"{cid}: golden {want.get(cid)!r}, now {ours.get(cid)!r}"
        for cid in sorted(set(ours) | set(want))
        if ours.get(cid) != want.get(cid)
    ]


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:
    out = tmp_path_factory.mktemp("repro")
    r = subprocess.run(
        [sys.executable, "-m", "studies.cli", "reproduce", "--quick", "--json", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout), out


def test_quick_json_gives_19_strict_records(quick_run):
    doc, out = quick_run
    assert len(doc["claims"]) == 19
    assert len({c["id"] for c in doc["claims"]}) == 19
    for c in doc["claims"]:
        assert set(c) == FIELDS, c["id"]
        assert c["verdict"] in ("reproduced", "partly", "not reproduced", "not comparable")
        assert c["reason"]
        # A reversed ordering is never labelled anything but "not reproduced".
        if "reversed" in c["reason"]:
            assert c["verdict"] == "not reproduced", c
    assert sum(doc["counts"].values()) == 19
    assert json.loads((out / "claims.json").read_text()) == doc
    from studies.reproduce.rules import RULES, RULES_VERSION

    for c in doc["claims"]:
        assert c["rule"] in RULES and c["rules_version"] == RULES_VERSION, c["id"]
    assert doc["rules_version"] == RULES_VERSION


def test_document_counts_each_scd_cost_and_the_page_leads_with_the_literal(quick_run):
    doc, out = quick_run
    assert list(doc["by_scd_cost"]) == ["literal", "eq20-hinge", "toolkit"]
    for v in doc["by_scd_cost"].values():
        assert sum(v["counts"].values()) == 19
    # The primary reading runs the toolkit's cost: its counts are the document's own.
    assert doc["by_scd_cost"]["toolkit"]["counts"] == doc["counts"]
    first = (out / "claims.md").read_text().split("\n\n")[2]
    n = doc["by_scd_cost"]["literal"]["counts"]["reproduced"]
    assert first.startswith("With SCD-SAPF's cost as the paper prints it")
    assert f"**{n} of 19 claims reproduced**" in first.split("eq20-hinge")[0]
    for term in ("hinge", "approach term", "goal-progress term", "field-of-view term"):
        assert term in first
    assert {r["scd_cost"] for r in doc["sensitivity"]} == {"literal", "eq20-hinge", "toolkit"}
    assert (out / "rules.md").exists()


def test_floats_in_claims_json_are_rounded(quick_run):
    from studies.reproduce.rules import JSON_DIGITS

    doc, _ = quick_run

    def floats(o):
        if isinstance(o, dict):
            for v in o.values():
                yield from floats(v)
        elif isinstance(o, list):
            for v in o:
                yield from floats(v)
        elif isinstance(o, float):
            yield o

    for x in floats(doc):
        assert x == float(f"{x:.{JSON_DIGITS}g}")


def test_verdicts_match_the_golden_file(quick_run):
    doc, _ = quick_run
    assert verdict_changes(doc, json.loads(GOLDEN.read_text())) == []


def test_a_verdict_edited_by_hand_is_caught(quick_run):
    doc, _ = quick_run
    golden = copy.deepcopy(json.loads(GOLDEN.read_text()))
    cid = next(iter(golden["verdicts"]))
    golden["verdicts"][cid] = "reproduced" if golden["verdicts"][cid] != "reproduced" else "partly"
    assert verdict_changes(doc, golden) == [
        f"{cid}: golden {golden['verdicts'][cid]!r}, now {doc['claims'][0]['verdict']!r}"
    ]


def test_pages_carry_the_verdicts_and_the_papers_values(quick_run):
    doc, out = quick_run
    for name in ("section-4-1.md", "section-4-2.md", "section-4-3.md", "parameters.md"):
        assert (out / name).exists(), name
    s43 = (out / "section-4-3.md").read_text()
    for table in ("Table 10", "Table 12", "Table 14"):
        assert table in s43
    assert "101.145" in s43 and "42.756" in s43
    claims_md = (out / "claims.md").read_text()
    for c in doc["claims"]:
        assert f"`{c['id']}`" in claims_md
    assert "Reading set `primary`" in (out / "parameters.md").read_text()
    assert list((out / "img").glob("*.png"))


def test_committed_claims_match_the_golden_pages():
    """docs/reproduction/claims.json (the full run) must agree with its golden verdicts."""
    docs = Path(__file__).parents[1] / "docs" / "reproduction" / "claims.json"
    golden = Path(__file__).parent / "golden" / "claims-primary.json"
    assert verdict_changes(json.loads(docs.read_text()), json.loads(golden.read_text())) == []


@pytest.mark.slow
def test_reading_with_the_literal_cost_runs_and_prints_its_verdicts(tmp_path: Path):
    r_file = tmp_path / "literal.toml"
    r_file.write_text('scd_cost = "literal"\ntapf_speed = "projection"\n')
    r = subprocess.run(
        [sys.executable, "-m", "studies.cli", "reproduce", "--quick", "--json",
         "--reading", str(r_file), "--out", str(tmp_path / "o")],
        capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["reading"]["scd_cost"] == "literal" and len(doc["claims"]) == 19
    assert doc["by_scd_cost"]["literal"]["counts"] == doc["counts"]


def test_bad_reading_file_exits_2_with_one_line(tmp_path: Path):
    bad = tmp_path / "r.toml"
    bad.write_text('tapf_speed = "sprint"\n')
    r = subprocess.run(
        [sys.executable, "-m", "studies.cli", "reproduce", "--reading", str(bad)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1
    assert str(bad) in r.stderr and "tapf_speed" in r.stderr and "sprint" in r.stderr

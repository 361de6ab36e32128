"""Every script in examples/ runs as documented (docs/examples.md), with small budgets, and
prints what it says it prints; none writes anything it was not told to."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def _run(tmp_path: Path, script: str, *args: str) -> str:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    r = subprocess.run(
        [sys.executable, str(EXAMPLES / script), *args],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    return r.stdout


def test_every_example_has_a_test_and_a_docs_entry():
    here = Path(__file__).read_text()
    page = (ROOT / "docs" / "examples.md").read_text()
    for f in sorted(EXAMPLES.glob("*.py")):
        assert f'"{f.name}"' in here, f"{f.name} has no test"
        assert f"examples/{f.name}" in page, f"{f.name} is not on docs/examples.md"


def test_one_episode(tmp_path):
    out = _run(tmp_path, "one_episode.py", "--figure", "ep.png")
    assert "paper-s4: success=True collision=False" in out
    assert (tmp_path / "ep.png").read_bytes()[:4] == b"\x89PNG"
    assert sorted(os.listdir(tmp_path)) == ["ep.png"]


def test_own_scenario(tmp_path):
    out = _run(tmp_path, "own_scenario.py")
    rows = re.findall(
        r"^(scd-sapf|tapf|vo|dwa|sbmpc)\s+(success|collision|not captured)", out, re.M
    )
    assert [r[0] for r in rows] == ["scd-sapf", "tapf", "vo", "dwa", "sbmpc"]
    assert dict(rows)["scd-sapf"] == "success"
    assert os.listdir(tmp_path) == []


def test_compare_optimisers(tmp_path):
    out = _run(tmp_path, "compare_optimisers.py", "--solvers", "sa", "gradient")
    sa = re.search(r"^sa\s+success.*\s(\d+)$", out, re.M)
    grad = re.search(r"^gradient\s+success.*\s(\d+)$", out, re.M)
    assert sa and grad, out
    assert int(sa.group(1)) > 10 * int(grad.group(1))  # SA spends the budget, gradient not


def test_tuning(tmp_path):
    out = _run(tmp_path, "tuning.py", "--trials", "3")
    assert re.search(r"^3 trials; best value \d", out, re.M), out
    assert "planner.horizon_s = " in out and "planner.safety.margin = " in out
    assert os.listdir(tmp_path) == []  # the journal went to a temporary directory


def test_custom_cost_term(tmp_path):
    out = _run(tmp_path, "custom_cost_term.py")
    spreads = [float(x) for x in re.findall(r"= ([0-9.]+) m/s", out)]
    assert len(spreads) == 2 and spreads[1] < spreads[0], out  # the term holds the speed


def test_custom_planner(tmp_path):
    out = _run(tmp_path, "custom_planner.py", "--scenarios", "paper-s1")
    assert re.search(r"^paper-s1\s+pursuit\s+success", out, re.M), out
    assert re.search(r"^paper-s1\s+vo\s+", out, re.M), out


def test_gym_policies(tmp_path):
    pytest.importorskip("gymnasium")
    out = _run(tmp_path, "gym_policies.py", "--figure", "g.png")
    assert re.search(r"^SCD-SAPF as a policy\s+success", out, re.M), out
    assert re.search(r"^random\s+", out, re.M) and re.search(r"^scripted\s+", out, re.M)
    assert (tmp_path / "g.png").read_bytes()[:4] == b"\x89PNG"
    # docs/gym.md shows this run's numbers (its table is copied from this command's output).
    page = (ROOT / "docs" / "gym.md").read_text()
    rows = re.findall(
        r"^(?:random|scripted|SCD-SAPF as a policy)\s+(success|no capture|collision)\s+(\d+)"
        r"\s+(-?[0-9.]+)\s+(-?[0-9.]+)$",
        out,
        re.M,
    )
    assert len(rows) == 3, out
    for outcome, steps, ret, clear in rows:
        assert f"| {outcome} | {steps} | {ret} | {clear} |" in page, (outcome, steps, ret)

"""``--workers`` is bounded by the machine (issue 27): the bound and its reason in the error."""

from __future__ import annotations

import pytest

from studies.lifeline import check_workers, max_workers


def test_the_bound_follows_the_cpus_and_the_memory(monkeypatch):
    import studies.lifeline as lf

    monkeypatch.setattr(lf, "machine_cpus", lambda: 2)
    monkeypatch.setattr(lf, "machine_memory", lambda: 24 * 2**30)
    assert max_workers() == (8, "4 per CPU, 2 CPUs")
    monkeypatch.setattr(lf, "machine_memory", lambda: 2 * 2**30)
    n, why = max_workers()
    assert n == 5 and "2.0 GiB" in why and "400 MiB" in why
    with pytest.raises(ValueError, match=r"--workers.*6.*at most 5 on this machine"):
        check_workers(6)
    assert check_workers(5) == 5 and check_workers(None) is None


@pytest.mark.parametrize("cmd", ["compare", "tune"])
def test_1024_workers_are_refused_naming_the_bound(cli, tmp_path, cmd):
    n, why = max_workers()
    args = ["--planners", "tapf", "--scenarios", "paper-s4", "--out", "r.parquet"]
    if cmd == "tune":
        args = ["--planner", "tapf"]
    r = cli(cmd, *args, "--workers", str(n + 1), cwd=tmp_path)
    r.one_error("--workers", str(n + 1), f"at most {n}", why)
    assert not list(tmp_path.iterdir())


def test_the_library_checks_the_bound_too(tmp_path):
    from studies.tune.config import load_tune
    from studies.tune.run import run_tune

    cfg = load_tune(None, overrides={"planner": "tapf", "storage": str(tmp_path / "t.log")})
    with pytest.raises(ValueError, match="at most"):
        run_tune(cfg, workers=max_workers()[0] + 1)
    assert not list(tmp_path.iterdir())

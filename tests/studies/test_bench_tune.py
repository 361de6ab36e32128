"""The tuning-overhead benchmarks (studies.bench.studies): the headline on two episodes a
trial, with the issue's target, and the same measurement on auvoa tune's default suite."""

from __future__ import annotations

from studies.bench.studies import (
    BENCHMARKS,
    bench_tune_overhead,
    bench_tune_overhead_default_suite,
)


def _check(r: dict, episodes: int) -> None:
    assert r["peer"] == f"objective (SCD-SAPF + SA, {episodes} episodes)"
    assert r["trials"] == 4 and r["steady_trials"] == 3
    assert 0 < r["overhead_fraction"] < 1 and r["ours_ms"] > 0 and r["peer_ms"] > 0
    assert r["tunes_weights"] and r["builds_after_first_trial"] == 0


def test_headline_keeps_its_target_and_the_default_suite_has_none() -> None:
    assert BENCHMARKS["tune-trial-overhead"] is bench_tune_overhead
    assert BENCHMARKS["tune-trial-overhead.default-suite"] is bench_tune_overhead_default_suite
    head = bench_tune_overhead(True)
    _check(head, 2)
    assert head["target"] == 19.0 and head["overhead_target"] == 0.05
    suite = bench_tune_overhead_default_suite(True)
    _check(suite, 8)
    assert suite["target"] is None

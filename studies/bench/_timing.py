"""Tiny timing helper shared by the micro-benchmarks."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any


def median_ms(
    fn: Callable[[], Any],
    *,
    repeats: int,
    warmup: int,
    number: int = 1,
    clock: Callable[[], float] = time.perf_counter,
) -> float:
    """Median time of one call of ``fn``, in milliseconds: wall time (``time.perf_counter``) by
    default, or another ``clock`` (``time.process_time``: this process's CPU time, which other
    processes' load does not add to, except through shared caches and memory bandwidth).

    ``fn`` is called ``warmup`` times untimed, then ``repeats`` samples are taken, each timing
    ``number`` consecutive calls (divided by ``number``).
    """
    if repeats < 1 or warmup < 0 or number < 1:
        raise ValueError(
            f"median_ms: need repeats >= 1, warmup >= 0, number >= 1; "
            f"got repeats={repeats!r}, warmup={warmup!r}, number={number!r}"
        )
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeats):
        t0 = clock()
        for _ in range(number):
            fn()
        samples.append((clock() - t0) / number)
    return 1e3 * statistics.median(samples)

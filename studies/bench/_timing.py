"""Tiny timing helper shared by the micro-benchmarks."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any


def median_ms(fn: Callable[[], Any], *, repeats: int, warmup: int, number: int = 1) -> float:
    """Median wall time of one call of ``fn``, in milliseconds.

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
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        samples.append((time.perf_counter() - t0) / number)
    return 1e3 * statistics.median(samples)

"""Summary statistics for study tables: means with 95 % intervals that respect their quantity.

Three intervals, each named on the pages that show it (:data:`METHODS`):

* :func:`wilson`: a success *rate*, the Wilson score interval (``scipy.stats.binomtest``); it
  stays inside ``[0, 1]``.
* :func:`bootstrap_ci`: the mean of a quantity that cannot be negative (a time, a yaw rate, a
  count of evaluations, a cost), the percentile bootstrap (``scipy.stats.bootstrap``, 9999
  resamples, a fixed seed so a rerun changes no byte). A resampled mean never leaves the range
  of the data, so the interval is never below zero for a non-negative quantity (with two
  values it is their range).
* :func:`mean_ci`: the mean of a signed quantity (a clearance, a paired difference), the
  Student t interval (``scipy.stats.t``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

#: How each interval is named on a page.
METHODS = {
    "wilson": "Wilson score interval",
    "bootstrap": "percentile bootstrap of the mean (9999 resamples)",
    "t": "Student t interval",
}
#: Resamples and seed of :func:`bootstrap_ci` (fixed: the same values give the same interval).
N_RESAMPLES = 9999
BOOTSTRAP_SEED = 20240101


def _finite(values: Sequence[float | None]) -> np.ndarray:
    x = np.asarray([v for v in values if v is not None], dtype=float)
    return x[np.isfinite(x)]


def mean_ci(values: Sequence[float], level: float = 0.95) -> tuple[float, float, float]:
    """Mean and Student-t ``level`` interval of the finite values (NaNs dropped).

    For signed quantities (clearances, paired differences); for a quantity that cannot be
    negative use :func:`bootstrap_ci`, for a rate :func:`wilson`.

    Returns ``(mean, lo, hi)``; with one value the interval is that value; with none, NaNs.
    """
    from scipy import stats

    x = _finite(values)
    if x.size == 0:
        return (math.nan, math.nan, math.nan)
    m = float(x.mean())
    if x.size == 1:
        return (m, m, m)
    half = float(stats.t.ppf(0.5 + level / 2, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    return (m, m - half, m + half)


def bootstrap_ci(values: Sequence[float], level: float = 0.95) -> tuple[float, float, float]:
    """Mean and percentile-bootstrap ``level`` interval of the finite values (NaNs dropped).

    ``scipy.stats.bootstrap`` of the mean with :data:`N_RESAMPLES` resamples drawn from a
    generator seeded with :data:`BOOTSTRAP_SEED`, so the same values always give the same
    interval. The bounds are means of resamples, so they lie inside ``[min(values),
    max(values)]``: a quantity that cannot be negative gets an interval that is not either.

    Returns ``(mean, lo, hi)``; with one value, or all values equal, the interval is the
    mean; with none, NaNs.
    """
    from scipy import stats

    if not 0.0 < level < 1.0:
        raise ValueError(f"bootstrap_ci: level must be in (0, 1), got {level!r}")
    x = _finite(values)
    if x.size == 0:
        return (math.nan, math.nan, math.nan)
    m = float(x.mean())
    if x.size == 1 or float(np.ptp(x)) == 0.0:
        return (m, m, m)
    res = stats.bootstrap(
        (x,),
        np.mean,
        confidence_level=level,
        n_resamples=N_RESAMPLES,
        method="percentile",
        vectorized=True,
        rng=np.random.default_rng(BOOTSTRAP_SEED),
    )
    lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
    # The percentile bounds are resampled means: inside the data's range up to rounding.
    return (m, max(lo, float(x.min())), min(hi, float(x.max())))


#: Metrics that cannot be negative (``toolkit.metrics.EpisodeMetrics`` fields and the
#: tracking errors); :func:`metric_ci` gives them :func:`bootstrap_ci`.
NONNEGATIVE = frozenset(
    {
        "tracking_time_s",
        "final_time_s",
        "local_minimum_s",
        "max_yaw_rate_radps",
        "max_accel_mps2",
        "path_length_m",
        "steps",
        "solver_failures",
        "solver_max_consecutive_failures",
        "nfev",
        "J",
        "rmse",
        "rmse_x",
        "rmse_y",
        "nees_mean",
        "nis_mean",
    }
)


def method_for(metric: str) -> str:
    """The :data:`METHODS` key of the interval :func:`metric_ci` gives ``metric``."""
    return "bootstrap" if metric in NONNEGATIVE else "t"


def metric_ci(
    metric: str, values: Sequence[float], level: float = 0.95
) -> tuple[float, float, float]:
    """Mean and interval of a named metric: :func:`bootstrap_ci` for one that cannot be
    negative (:data:`NONNEGATIVE`), :func:`mean_ci` (Student t) for a signed one (a
    clearance, a difference). The choice depends on the name only, never on the values."""
    return (
        bootstrap_ci(values, level) if method_for(metric) == "bootstrap" else mean_ci(values, level)
    )


def wilson(successes: int, n: int, level: float = 0.95) -> tuple[float, float, float]:
    """Success rate and its Wilson score interval (``scipy.stats.binomtest``)."""
    from scipy import stats

    if n == 0:
        return (math.nan, math.nan, math.nan)
    ci = stats.binomtest(int(successes), int(n)).proportion_ci(
        confidence_level=level, method="wilson"
    )
    return (successes / n, max(0.0, float(ci.low)), min(1.0, float(ci.high)))


def fmt_ci(m: float, lo: float, hi: float, digits: int = 2) -> str:
    if not math.isfinite(m):
        return "–"
    if lo == hi:
        return f"{m:.{digits}f}"
    return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out) + "\n"

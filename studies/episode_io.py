"""Writing an episode: ``metrics.json``, ``trajectory.csv``, ``config.toml`` and ``path.png``.

Floats are written with 17 significant digits so that the files are bit-exact records of the
run: the same scenario, planner and seed give byte-identical ``trajectory.csv`` and (but for
the step-time fields) ``metrics.json``.
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from studies.atomic import write_dir_atomic
from toolkit.simulation import Episode


def _fmt(v: Any) -> str:
    if isinstance(v, bool | np.bool_):
        return "1" if v else "0"
    if isinstance(v, int | np.integer):
        return str(int(v))
    f = float(v)
    return "nan" if math.isnan(f) else format(f, ".17g")


def info_columns(infos: list[dict[str, Any]]) -> dict[str, list[float]]:
    """Flatten per-step planner infos to ``info.<key>`` (arrays: ``info.<key>.<i>``) columns."""
    cols: dict[str, list[float]] = {}
    n = len(infos)
    for step, info in enumerate(infos):
        for key, value in info.items():
            arr = np.atleast_1d(np.asarray(value, dtype=float)).ravel()
            names = (
                [f"info.{key}"]
                if np.ndim(value) == 0
                else [f"info.{key}.{i}" for i in range(arr.size)]
            )
            for name, x in zip(names, arr, strict=True):
                col = cols.setdefault(name, [math.nan] * n)
                col[step] = float(x)
    return cols


def trajectory_csv(ep: Episode) -> str:
    cols = {**ep.rows, **info_columns(ep.infos)}
    names = list(cols)
    n = len(cols["t"])
    buf = io.StringIO()
    buf.write(",".join(names) + "\n")
    for i in range(n):
        buf.write(",".join(_fmt(cols[c][i]) for c in names) + "\n")
    return buf.getvalue()


def metrics_json(metrics: dict[str, Any]) -> str:
    return json.dumps(metrics, indent=2, sort_keys=False, allow_nan=False) + "\n"


#: The files ``auvoa run --out DIR`` writes (and the only ones it replaces).
RUN_FILES = ("metrics.json", "trajectory.csv", "config.toml", "path.png")


def write_episode(ep: Episode, out: Path, *, metrics: dict[str, Any], config_toml: str) -> None:
    """Write the four output files into ``out``, all or nothing.

    Everything is rendered in memory first, then :func:`studies.atomic.write_dir_atomic`
    puts the set in place: ``out`` holds this run's four files or the previous run's four,
    never some of each (a full disk or a kill mid-write leaves the previous run).
    """
    from studies.plots import episode_png

    files = {
        "metrics.json": metrics_json(metrics).encode("utf-8"),
        "trajectory.csv": trajectory_csv(ep).encode("utf-8"),
        "config.toml": config_toml.encode("utf-8"),
        "path.png": episode_png(ep),
    }
    assert tuple(files) == RUN_FILES
    write_dir_atomic(out, files)

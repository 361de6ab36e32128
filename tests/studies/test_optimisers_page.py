"""``python -m studies.optimisers``: the page holds no wall time, so a rerun changes no byte."""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from studies import optimisers as opt


def _inputs(step_ms: float) -> tuple[list, list]:
    loop = []
    for sid in opt.SCENARIOS:
        for v in opt.variants():
            n = 3 if sid in opt.NOISY else 1
            ms = [
                {
                    "success": True,
                    "collision": False,
                    "tracking_time_s": 50.0 + k,
                    "max_yaw_rate_radps": 0.5,
                    "min_clearance_m": 1.2,
                    "solver_failures": 0,
                    # Timings an episode records; the page must not show them.
                    "step_time_ms_median": step_ms,
                    "step_time_ms_p95": 3 * step_ms,
                }
                for k in range(n)
            ]
            loop.append({"scenario": sid, "variant": v, "metrics": ms,
                         "solves": [{"J": 10.0, "nfev": 1755.0}] * n})  # fmt: skip
    row = {"problems": 4, "nfev": 30.0, "nit": 6.5, "gap_mean": 1e-3, "gap_max": 1e-2,
           "best_share": 0.5, "failures": 0}  # fmt: skip
    same = [
        {"decision": d, "solver": s, **row}
        for d in ("potential-field", "sequence")
        for s in opt.solver_names()
    ]
    return loop, same


def test_page_and_figure_do_not_depend_on_timings():
    a = opt.render(*_inputs(0.7), seeds=3, every=1, command="python -m studies.optimisers")
    b = opt.render(*_inputs(9.9), seeds=3, every=1, command="python -m studies.optimisers")
    assert a == b
    assert "0.70" not in a and "9.90" not in a
    assert not re.search(r"\bms\b", a.split("\n", 1)[1]) and " s. " not in a
    assert "| iterations |" in a and "| evaluations |" in a
    fa = opt.figure(_inputs(0.7)[1], _inputs(0.7)[0])
    fb = opt.figure(_inputs(9.9)[1], _inputs(9.9)[0])
    assert fa[:8] == b"\x89PNG\r\n\x1a\n" and fa == fb


@dataclass(frozen=True, kw_only=True)
class _SixthOptions:
    pass


def _first_point(problem, x0, lower, upper, budget, rng, options):  # type: ignore[no-untyped-def]
    from toolkit.optim import STATUS_OK, OptimizeResult

    x = np.asarray(x0, dtype=float).copy()
    return OptimizeResult(x=x, fun=0.0, success=True, nfev=1, nit=1, status=STATUS_OK,
                          message="ok")  # fmt: skip


def test_a_sixth_registered_solver_is_compared_and_drawn():
    """The comparison reads the solver registry: a newly registered solver is re-solved on the
    same problems, gets a closed-loop variant, and the page and figure show it (its declared
    display data or a grey)."""
    import solvers
    from solvers import registry

    assert opt.solver_names()[0] == "sa"
    assert set(opt.solver_names()) == set(solvers.available())
    solvers.register("sixth-toy", options=_SixthOptions, summary="a test's toy")(_first_point)
    try:
        assert opt.solver_names()[-1] == "sixth-toy"
        assert opt.variants()[-1] == opt.Variant("sixth-toy", "sixth-toy", "potential-field")
        loop, same = _inputs(1.0)
        assert {r["solver"] for r in same} >= {"sixth-toy"}
        page = opt.render(loop, same, seeds=3, every=1, command="auvoa optimisers")
        assert "| sixth-toy |" in page
        png = opt.figure(same, loop)
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
    finally:
        registry._REGISTRY.pop("sixth-toy", None)
    assert "sixth-toy" not in opt.solver_names()

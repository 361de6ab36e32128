"""The library is re-entrant: solves from several threads give the serial results, bit for bit.

Every solver caches what it builds per problem structure, process-wide (the compiled cost's
CasADi functions and their call buffers, QP layouts, ``nlpsol`` instances, C kernels), and
every solve of that structure shares them. These tests solve real avoidance problems (planner
steps of paper scenarios 4 and 1 with their zones flagged) first one after another, then from
four threads at once (started together, each thread taking the problems in its own order),
and require the same ``x``, ``fun``, status, counts and message for every solve.
"""

from __future__ import annotations

import threading

import numpy as np
import pytest

import solvers
from solvers.testing import scenario_problem
from toolkit.optim import Budget

N_THREADS = 4

#: (solver, options, decision kind, budget) cases: every registered solver with its defaults,
#: and the other back ends that keep cached state (nlpsol, cvxpy).
CASES = [
    ("sa", None, "potential-field", None),
    ("dual-annealing", None, "potential-field", Budget(max_evals=300)),
    ("gradient", None, "potential-field", None),
    ("qp", None, "potential-field", None),
    ("qp", {"backend": "osqp"}, "potential-field", None),
    ("qp", {"backend": "cvxpy"}, "potential-field", None),
    ("mpc", None, "sequence", None),
    ("mpc", {"method": "rti"}, "sequence", None),
    ("mpc", {"method": "ipopt"}, "sequence", None),
    ("mpc", {"method": "sqpmethod"}, "sequence", None),
]


def _problems(kind: str) -> list:
    n = 10 if kind == "sequence" else 5
    steps = [("paper-s4", t) for t in (3.5, 4.5, 5.5, 6.5)] + [
        ("paper-s1", t) for t in (9.0, 11.0, 13.0, 15.0)
    ]
    return [scenario_problem(s, t=t, n_steps=n, kind=kind) for s, t in steps]


def _record(r) -> tuple:
    return (r.x.tobytes(), np.float64(r.fun).tobytes(), r.success, r.status, r.nit, r.nfev,
            r.message)  # fmt: skip


def test_every_registered_solver_is_covered():
    assert {name for name, *_ in CASES} == set(solvers.available())


@pytest.mark.parametrize(
    ("name", "options", "kind", "budget"),
    CASES,
    ids=[f"{n}-{next(iter(o.values())) if o else 'default'}" for n, o, *_ in CASES],
)
def test_threaded_solves_equal_serial_bitwise(name, options, kind, budget):
    problems = _problems(kind)
    jobs = [(p, seed) for seed, p in enumerate(problems)]

    def solve(job: tuple) -> tuple:
        p, seed = job
        r = solvers.minimize(p, p.start(), method=name, budget=budget, rng=seed, options=options)
        return _record(r)

    serial = [solve(j) for j in jobs]
    assert any(rec[2] for rec in serial)  # the problems are solvable: the test can fail
    threaded: dict[tuple[int, int], tuple] = {}
    errors: list[BaseException] = []
    barrier = threading.Barrier(N_THREADS)

    def worker(w: int) -> None:
        order = np.random.default_rng(w).permutation(len(jobs))
        try:
            barrier.wait()
            for i in order:
                threaded[(w, int(i))] = solve(jobs[int(i)])
        except BaseException as exc:  # reported by the main thread
            errors.append(exc)

    threads = [threading.Thread(target=worker, args=(w,)) for w in range(N_THREADS)]
    for th in threads:
        th.start()
    for th in threads:
        th.join(timeout=300)
    assert not errors, errors
    assert len(threaded) == N_THREADS * len(jobs)
    differ = [(w, i) for (w, i), rec in threaded.items() if rec != serial[i]]
    assert not differ, f"{len(differ)} of {len(threaded)} threaded solves differ: {differ[:5]}"

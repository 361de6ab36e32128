"""argparse value types shared by every ``auvoa`` subcommand (argparse only: fast to import).

Every integer flag has an upper bound as well as a lower one (``toolkit.limits``): a seed is
stored as a signed 64-bit integer, and a count or horizon past its bound would only exhaust
memory or time. The bounds are repeated here as literals so that ``auvoa --help`` does not
import the toolkit; ``tests/faults`` checks that they agree.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

#: ``toolkit.limits.MAX_SEED``.
MAX_SEED = 2**63 - 1


def bounded_int(low: int, high: int) -> Callable[[str], int]:
    """An argparse type for integers in ``low .. high``."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        if not low <= v <= high:
            raise argparse.ArgumentTypeError(f"must be in {low}..{high}, got {text!r}")
        return v

    parse.__name__ = f"int_{low}_{high}"
    return parse


#: Choices listed in ``--help`` without importing the registries (``auvoa --help`` stays fast);
#: tests/studies/test_cli_newuser.py checks them against ``studies.factory`` and ``solvers``.
PLANNER_NAMES = ("scd-sapf", "tapf", "vo", "dwa", "sbmpc", "nmpc-eq2")
SOLVER_NAMES = ("sa", "dual-annealing", "gradient", "mpc", "qp")


def nonneg_int(text: str) -> int:
    """An integer in ``0 .. 2**63 - 1`` (seeds, counts)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}")
    if v > MAX_SEED:
        raise argparse.ArgumentTypeError(f"must be at most 2**63 - 1 = {MAX_SEED}, got {text!r}")
    return v


def positive_int(text: str) -> int:
    """An integer in ``1 .. 2**63 - 1`` (trials, workers, horizons; see :func:`bounded_int`)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    if v > MAX_SEED:
        raise argparse.ArgumentTypeError(f"must be at most 2**63 - 1 = {MAX_SEED}, got {text!r}")
    return v


#: ``--seed`` of every command.
seed_int = nonneg_int
#: ``scenarios --count`` (``toolkit.limits.MAX_FAMILY_COUNT``).
family_count = bounded_int(1, 100_000)
#: ``track --horizon`` (``toolkit.limits.MAX_HORIZON``).
horizon_steps = bounded_int(1, 1_000)
#: ``compare --seeds`` (``toolkit.limits.MAX_SEED_COUNT``).
seed_count = bounded_int(1, 100_000)
#: ``tune --trials`` (``toolkit.limits.MAX_TRIALS``).
trial_count = bounded_int(1, 1_000_000)
#: ``--workers`` (``toolkit.limits.MAX_WORKERS``).
worker_count = bounded_int(1, 1_024)

"""argparse value types shared by every ``auvoa`` subcommand (argparse only: fast to import)."""

from __future__ import annotations

import argparse

#: Choices listed in ``--help`` without importing the registries (``auvoa --help`` stays fast);
#: tests/studies/test_cli_newuser.py checks them against ``studies.factory`` and ``solvers``.
PLANNER_NAMES = ("scd-sapf", "tapf", "vo", "dwa", "sbmpc")
SOLVER_NAMES = ("sa", "dual-annealing", "gradient", "mpc", "qp")


def nonneg_int(text: str) -> int:
    """An integer >= 0 (seeds, counts)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}")
    return v


def positive_int(text: str) -> int:
    """An integer >= 1 (trials, workers, horizons)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return v

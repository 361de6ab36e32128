"""Validation helpers for the frozen, keyword-only options dataclasses of the solvers.

Every solver declares its options as a ``@dataclass(frozen=True, kw_only=True)`` whose
``__post_init__`` calls the checkers below, so that a bad value raises a ``ValueError`` naming
the option and the value, whether the options come from a dict (``minimize(..., options={})``)
or are built directly.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from typing import Any, TypeVar

from toolkit.limits import MAX_EVALS, MAX_WORKERS

T = TypeVar("T")


def _label(obj: object, name: str) -> str:
    return f"{type(obj).__name__}.{name}"


def check_real(
    obj: object,
    name: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """Check that ``obj.name`` is a finite real number in the given interval and store it as float.

    ``bool`` is rejected (it is an ``int`` subclass but never a meaningful number here).
    """
    v = getattr(obj, name)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ValueError(f"{_label(obj, name)}: must be a finite real number, got {v!r}")
    fv = float(v)
    if low is not None and (fv < low or (low_open and fv == low)):
        raise ValueError(
            f"{_label(obj, name)}: must be {'>' if low_open else '>='} {low}, got {v!r}"
        )
    if high is not None and (fv > high or (high_open and fv == high)):
        raise ValueError(
            f"{_label(obj, name)}: must be {'<' if high_open else '<='} {high}, got {v!r}"
        )
    object.__setattr__(obj, name, fv)
    return fv


#: Largest iteration count an option accepts (``toolkit.limits.MAX_EVALS``, the largest
#: budget of a step): more is a typo's extra zeros, not a setting.
MAX_ITERATIONS = MAX_EVALS
#: Largest thread count an option accepts (``toolkit.limits.MAX_WORKERS``).
MAX_THREADS = MAX_WORKERS


def check_int(obj: object, name: str, *, low: int | None = None, high: int | None = None) -> int:
    """Check that ``obj.name`` is an integer (not bool) in ``[low, high]``."""
    v = getattr(obj, name)
    if isinstance(v, bool) or not isinstance(v, int):
        raise ValueError(f"{_label(obj, name)}: must be an integer, got {v!r}")
    if low is not None and v < low:
        raise ValueError(f"{_label(obj, name)}: must be >= {low}, got {v!r}")
    if high is not None and v > high:
        raise ValueError(f"{_label(obj, name)}: must be <= {high}, got {v!r}")
    return v


def check_bool(obj: object, name: str) -> bool:
    """Check that ``obj.name`` is a ``bool``."""
    v = getattr(obj, name)
    if not isinstance(v, bool):
        raise ValueError(f"{_label(obj, name)}: must be True or False, got {v!r}")
    return v


def check_choice(obj: object, name: str, choices: Iterable[str]) -> str:
    """Check that ``obj.name`` is one of the allowed strings."""
    v = getattr(obj, name)
    allowed = tuple(choices)
    if not isinstance(v, str) or v not in allowed:
        raise ValueError(f"{_label(obj, name)}: must be one of {allowed}, got {v!r}")
    return v


_DEFAULTS: dict[type, Any] = {}


def _defaults(cls: type[T]) -> T:
    """The default instance of a frozen options class, built and validated once: a solve
    without options (``solvers.minimize(..., options=None)``) then reuses it, with whatever it
    caches (the SA's schedule), instead of validating a new one per call."""
    got = _DEFAULTS.get(cls)
    if got is None:
        got = _DEFAULTS[cls] = cls()
    return got


def parse_options(cls: type[T], options: Mapping[str, Any] | T | None, *, method: str) -> T:
    """Build ``cls`` from a mapping of option values, or pass an instance of ``cls`` through.

    Parameters
    ----------
    cls : type
        A frozen, keyword-only options dataclass.
    options : mapping, instance of ``cls`` or None
        ``None`` gives the defaults.
    method : str
        Solver name, for the error messages.

    Raises
    ------
    ValueError
        On an unknown option (named), on a value the dataclass rejects, or when ``options`` is
        neither a mapping nor an instance of ``cls``.
    """
    if options is None:
        return _defaults(cls)
    if isinstance(options, cls):
        return options
    if not isinstance(options, Mapping):
        raise ValueError(
            f"options: for method {method!r} expected a dict or {cls.__name__}, "
            f"got {type(options).__name__} {options!r}"
        )
    names = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
    unknown = [k for k in options if k not in names]
    if unknown:
        raise ValueError(
            f"options: unknown option(s) {', '.join(repr(k) for k in unknown)} for method "
            f"{method!r}; valid options are {', '.join(names)}"
        )
    return cls(**options)

"""Progress of a long command on stderr: a tqdm bar on a terminal, plain lines otherwise.

A :class:`Progress` counts *sections* (known in advance) and, inside the current one, notes
what it is running (``note``: an episode, a study cell). On a terminal the bar shows the
section count and the last note; when stderr is not a terminal (a log file, CI) it writes one
line per section as the section starts, and nothing for notes, so logs stay short.

Long-running code reports through :func:`note`, which goes to the innermost active
:class:`Progress` (a context variable) and does nothing when there is none, so the study code
does not depend on who, if anyone, is watching. Progress never goes to stdout and never into
a page: pages must not change between identical runs.
"""

from __future__ import annotations

import contextvars
import sys
from types import TracebackType
from typing import Any, TextIO

__all__ = ["Progress", "note"]

_ACTIVE: contextvars.ContextVar[Progress | None] = contextvars.ContextVar(
    "auvoa_progress", default=None
)


class Progress:
    """Progress over ``total`` sections of the command ``name``.

    Parameters
    ----------
    total : int
        Number of sections (>= 0).
    name : str
        Prefix of the plain lines (e.g. ``"auvoa reproduce"``).
    stream : file, optional
        Where to write (default ``sys.stderr``).
    bar : bool, optional
        Force the tqdm bar on (``True``) or off (``False``); default: on when ``stream`` is a
        terminal.
    """

    def __init__(
        self, total: int, name: str, *, stream: TextIO | None = None, bar: bool | None = None
    ) -> None:
        if not (isinstance(total, int) and total >= 0):
            raise ValueError(f"Progress: total must be an int >= 0, got {total!r}")
        self.total = total
        self.name = name
        self.stream = sys.stderr if stream is None else stream
        isatty = getattr(self.stream, "isatty", None)
        self.bar = bool(isatty and isatty()) if bar is None else bar
        self.done = 0
        self._section: str | None = None
        self._tqdm: Any = None
        self._token: contextvars.Token[Progress | None] | None = None

    def __enter__(self) -> Progress:
        if self.bar:
            from tqdm import tqdm

            self._tqdm = tqdm(
                total=self.total, desc=self.name, file=self.stream, unit="section", leave=True
            )
        self._token = _ACTIVE.set(self)
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._finish_section()
        if self._tqdm is not None:
            self._tqdm.close()
            self._tqdm = None
        if self._token is not None:
            _ACTIVE.reset(self._token)
            self._token = None

    def section(self, label: str) -> None:
        """Start the next section (the previous one, if any, counts as done)."""
        self._finish_section()
        self._section = label
        if self._tqdm is not None:
            self._tqdm.set_description_str(f"{self.name}: {label}")
        else:
            self.stream.write(f"{self.name}: [{self.done + 1}/{self.total}] {label}\n")
            self.stream.flush()

    def note(self, text: str) -> None:
        """What the current section is running now (shown on the bar only)."""
        if self._tqdm is not None:
            self._tqdm.set_postfix_str(text, refresh=True)

    def _finish_section(self) -> None:
        if self._section is None:
            return
        self._section = None
        self.done += 1
        if self._tqdm is not None:
            self._tqdm.set_postfix_str("", refresh=False)
            self._tqdm.update(1)


def note(text: str) -> None:
    """Tell the active :class:`Progress`, if any, what is running now."""
    p = _ACTIVE.get()
    if p is not None:
        p.note(text)

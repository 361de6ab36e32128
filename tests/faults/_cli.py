"""Helpers of the fault-injection tests: ``auvoa`` in-process and as a subprocess."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


@dataclass
class Outcome:
    rc: int
    out: str
    err: str

    @property
    def err_lines(self) -> list[str]:
        return [line for line in self.err.splitlines() if line.strip()]

    def one_error(self, *words: str) -> str:
        """Exit status 2, exactly one stderr line, no traceback, naming every word."""
        assert self.rc == 2, (self.rc, self.err)
        assert len(self.err_lines) == 1, self.err
        line = self.err_lines[0]
        assert "Traceback" not in self.err
        for w in words:
            assert w in line, (w, line)
        return line


def env() -> dict[str, str]:
    """The environment of a subprocess that imports this tree's code, whatever its cwd."""
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [e.get("PYTHONPATH")])])
    e.pop("COLUMNS", None)
    return e


def default_sigint() -> None:
    """``preexec_fn`` of every child: SIGINT back to its default disposition. A child inherits
    an *ignored* SIGINT (pytest started in the background by a shell, under ``nohup`` in some
    shells), and a Python started with SIGINT ignored never raises KeyboardInterrupt: the
    Ctrl-C tests would then test nothing, or fail."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def spawn(
    args: Sequence[str], cwd: Path, *, extra_env: dict[str, str] | None = None, **kw
) -> subprocess.Popen:
    """``auvoa ARGS`` as a subprocess in its own session (its process group is its tree)."""
    return subprocess.Popen(
        [sys.executable, "-m", "studies.cli", *args],
        cwd=cwd,
        env={**env(), **(extra_env or {})},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=default_sigint,
        **kw,
    )


def run(args: Sequence[str], cwd: Path, timeout: float = 300) -> Outcome:
    r = subprocess.run(
        [sys.executable, "-m", "studies.cli", *args],
        cwd=cwd,
        env=env(),
        capture_output=True,
        text=True,
        timeout=timeout,
        preexec_fn=default_sigint,
    )
    return Outcome(r.returncode, r.stdout, r.stderr)


def session_members(sid: int) -> list[int]:
    """PIDs of live (not zombie) processes in session ``sid`` (Linux ``/proc``)."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            text = (d / "stat").read_text()
        except OSError:
            continue
        fields = text[text.rindex(")") + 2 :].split()
        state, session = fields[0], int(fields[3])
        if session == sid and state not in ("Z", "X"):
            out.append(int(d.name))
    return out

"""Fixtures of the fault-injection tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from ._cli import Outcome


@pytest.fixture
def cli(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch):
    """``cli(*argv)`` runs ``auvoa`` in this process (fast: no interpreter start-up)."""
    from studies.cli import main

    def run(*argv: str, cwd: Path | None = None) -> Outcome:
        if cwd is not None:
            monkeypatch.chdir(cwd)
        capsys.readouterr()
        try:
            rc = main(list(argv))
        except SystemExit as exc:  # argparse's usage errors
            rc = int(exc.code or 0)
        cap = capsys.readouterr()
        return Outcome(rc, cap.out, cap.err)

    return run

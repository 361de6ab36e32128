"""Real services for the cluster tests: a PostgreSQL server on loopback (session-scoped).

The server comes from the Debian ``postgresql`` package (``.ci/run`` installs it on a fresh
machine): ``initdb`` into a temporary data directory, ``pg_ctl start`` on a free loopback port
with trust authentication and no Unix socket, ``pg_ctl stop`` afterwards. PostgreSQL refuses to
run as root, so as root the server runs as the ``postgres`` user (or ``nobody``).
Durability settings are off (``fsync``, ``synchronous_commit``): the data directory is thrown
away, and the tests are about concurrency, not power loss.

Without the binaries the tests that need the server are skipped, except under ``CI`` (set by
the CI runner), where that is a failure: CI must run them.
"""

from __future__ import annotations

import contextlib
import glob
import os
import pwd
import shutil
import socket
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

PG_USER = "auvoa"


def _pg_bindir() -> Path | None:
    env = os.environ.get("AUVOA_PG_BINDIR")
    if env:
        return Path(env)
    found = sorted(
        glob.glob("/usr/lib/postgresql/*/bin/pg_ctl"), key=lambda p: int(Path(p).parts[-3])
    )
    if found:
        return Path(found[-1]).parent
    on_path = shutil.which("pg_ctl")
    return Path(on_path).parent if on_path else None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _run_as() -> list[str]:
    """The command prefix that runs the server as an unprivileged user when we are root."""
    if os.geteuid() != 0:
        return []
    for user in ("postgres", "nobody"):
        with contextlib.suppress(KeyError):
            pwd.getpwnam(user)
            return ["runuser", "-u", user, "--"]
    pytest.fail("running as root and neither a 'postgres' nor a 'nobody' user exists")


class PostgresServer:
    """A running server; :meth:`new_database` gives each test a database of its own."""

    def __init__(self, port: int) -> None:
        self.port = port
        self._n = 0

    def url(self, database: str = "postgres") -> str:
        return f"postgresql+psycopg2://{PG_USER}@127.0.0.1:{self.port}/{database}"

    def new_database(self, stem: str) -> str:
        import psycopg2

        self._n += 1
        name = f"{stem}_{self._n}"
        conn = psycopg2.connect(host="127.0.0.1", port=self.port, user=PG_USER, dbname="postgres")
        try:
            conn.autocommit = True
            with conn.cursor() as cur:
                cur.execute(f'CREATE DATABASE "{name}"')
        finally:
            conn.close()
        return self.url(name)


@pytest.fixture(scope="session")
def postgres() -> Iterator[PostgresServer]:
    bindir = _pg_bindir()
    if bindir is None or not (bindir / "initdb").exists():
        msg = "PostgreSQL server binaries not found (apt-get install postgresql)"
        if os.environ.get("CI"):
            pytest.fail(msg)
        pytest.skip(msg)
    pytest.importorskip("psycopg2", reason="the postgres extra: pip install '.[postgres]'")
    prefix = _run_as()
    # In /tmp (not pytest's per-user 0700 tree) so that the server's user can reach it.
    root = Path(tempfile.mkdtemp(prefix="auvoa-pg-"))
    data = root / "data"
    if prefix:
        user = prefix[2]
        pw = pwd.getpwnam(user)
        os.chown(root, pw.pw_uid, pw.pw_gid)
    port = _free_port()
    log = root / "server.log"

    def run(*cmd: str) -> None:
        proc = subprocess.run(
            [*prefix, *cmd], capture_output=True, text=True, timeout=120, check=False
        )
        if proc.returncode != 0:
            detail = log.read_text() if log.exists() else ""
            pytest.fail(f"{' '.join(cmd)} failed: {proc.stderr.strip()}\n{detail}")

    run(
        str(bindir / "initdb"),
        "-D",
        str(data),
        "-U",
        PG_USER,
        "--auth=trust",
        "--no-sync",
        "-E",
        "UTF8",
    )
    opts = (
        f"-c listen_addresses=127.0.0.1 -c port={port} -c unix_socket_directories='' "
        "-c fsync=off -c synchronous_commit=off -c full_page_writes=off"
    )
    run(str(bindir / "pg_ctl"), "-D", str(data), "-l", str(log), "-o", opts, "-w", "start")
    try:
        yield PostgresServer(port)
    finally:
        subprocess.run(
            [*prefix, str(bindir / "pg_ctl"), "-D", str(data), "-m", "fast", "-w", "stop"],
            capture_output=True,
            timeout=120,
            check=False,
        )
        shutil.rmtree(root, ignore_errors=True)

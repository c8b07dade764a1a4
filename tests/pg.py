"""A real PostgreSQL server for the tests: Debian's ``postgresql`` package (``make test``
installs it where it is missing), started in a temporary directory and stopped after."""

from __future__ import annotations

import contextlib
import glob
import os
import shutil
import socket
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest


def bindir() -> Path | None:
    """Where initdb and pg_ctl are: PATH, else Debian's /usr/lib/postgresql/<major>/bin."""
    found = shutil.which("initdb")
    if found and shutil.which("pg_ctl"):
        return Path(found).resolve().parent
    dirs = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"), reverse=True)
    return Path(dirs[0]).parent if dirs else None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


#: the data directory of each running server, by its URL
_DATA: dict[str, Path] = {}


def pids(url: str) -> list[int]:
    """The processes of the running server at ``url``: the postmaster (its postmaster.pid's
    first line) and its children."""
    main = int((_DATA[url] / "postmaster.pid").read_text().split()[0])
    kids = Path(f"/proc/{main}/task/{main}/children").read_text().split()
    return [main, *map(int, kids)]


@contextlib.contextmanager
def server(netns: list[str] | None = None) -> Iterator[str]:
    """Starts a PostgreSQL server on 127.0.0.1 (trust authentication) and yields its URL;
    ``netns``: the prefix of a network namespace (``loopback.namespace``) to start it in.
    Without the server binaries the test is skipped, unless ROLLER_RACER_REQUIRE_POSTGRES
    is set (as ``make test`` does), when it fails."""
    bins = bindir()
    if bins is None:
        msg = "PostgreSQL's server binaries (Debian's postgresql package) are not installed"
        if os.environ.get("ROLLER_RACER_REQUIRE_POSTGRES"):
            pytest.fail(msg)
        pytest.skip(msg)
    # the server refuses to run as root: then it runs as Debian's postgres user
    prefix: list[str] = list(netns or [])
    root = Path(tempfile.mkdtemp(prefix="roller-racer-pg-"))
    if os.geteuid() == 0:
        import pwd

        pw = pwd.getpwnam("postgres")
        os.chown(root, pw.pw_uid, pw.pw_gid)
        prefix += ["runuser", "-u", "postgres", "--"]
    data, port = root / "data", _free_port()

    def run(*cmd: str) -> None:
        out = subprocess.run([*prefix, *cmd], capture_output=True, text=True, timeout=120)
        if out.returncode != 0:
            log = (root / "log").read_text() if (root / "log").exists() else ""
            raise RuntimeError(f"{cmd[0]} failed: {out.stdout}{out.stderr}{log}")

    try:
        run(str(bins / "initdb"), "-D", str(data), "-U", "postgres", "--auth=trust", "--no-sync")
        opts = f"-p {port} -k {root} -c listen_addresses=127.0.0.1 -c fsync=off"
        run(
            str(bins / "pg_ctl"),
            "-D",
            str(data),
            "-l",
            str(root / "log"),
            "-o",
            opts,
            "-w",
            "start",
        )
        url = f"postgresql://postgres@127.0.0.1:{port}/postgres"
        _DATA[url] = data
        try:
            yield url
        finally:
            del _DATA[url]
            run(str(bins / "pg_ctl"), "-D", str(data), "-m", "fast", "-w", "stop")
    finally:
        shutil.rmtree(root, ignore_errors=True)

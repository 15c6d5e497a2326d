"""A throwaway PostgreSQL server for tests: initdb in a temp dir, on 127.0.0.1, a free port.

``.ci/run`` installs the server (``apt-get install postgresql``) where it is missing. As
root the cluster runs as the ``postgres`` system user (PostgreSQL refuses to run as root).
When no server can be started, :func:`server` raises :class:`Unavailable` saying why; the
tests skip with that reason (never pass silently).
"""

from __future__ import annotations

import contextlib
import glob
import os
import pwd
import secrets
import shutil
import socket
import subprocess
import tempfile
import time


class Unavailable(RuntimeError):
    """No PostgreSQL server could be started here (the message says why)."""


def _bindir():
    for name in ("initdb", "pg_ctl"):
        if shutil.which(name) is None:
            break
    else:
        return os.path.dirname(shutil.which("pg_ctl"))
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/pg_ctl"))
    if found:
        return os.path.dirname(found[-1])
    raise Unavailable("PostgreSQL is not installed (no initdb/pg_ctl; `apt-get install -y "
                      "postgresql`, which .ci/run does)")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def server():
    """Start a server; yields ``(url, password)`` with a password-protected superuser."""
    bindir = _bindir()
    user = None
    if os.geteuid() == 0:
        try:
            user = pwd.getpwnam("postgres")
        except KeyError:
            raise Unavailable("running as root and there is no 'postgres' user to run the "
                              "server as") from None
    root = tempfile.mkdtemp(prefix="orchid_pg_")
    data, sock = os.path.join(root, "data"), os.path.join(root, "sock")
    os.mkdir(sock)
    password = "pw-" + secrets.token_hex(8)
    pwfile = os.path.join(root, "pw")
    with open(pwfile, "w") as f:
        f.write(password)
    if user is not None:
        for p in (root, sock, pwfile):
            os.chown(p, user.pw_uid, user.pw_gid)

    def run(*cmd):
        if user is not None:
            cmd = ("su", "postgres", "-s", "/bin/sh", "-c", " ".join(map(_quote, cmd)))
        return subprocess.run(cmd, capture_output=True, text=True, timeout=120)

    port = _free_port()
    started = False
    try:
        r = run(f"{bindir}/initdb", "-D", data, "-U", "orchid", "--pwfile", pwfile,
                "--auth", "scram-sha-256", "-E", "UTF8", "--no-sync")
        if r.returncode:
            raise Unavailable(f"initdb failed: {r.stderr.strip()[-300:]}")
        r = run(f"{bindir}/pg_ctl", "-D", data, "-w", "-t", "60", "-l",
                os.path.join(root, "log"), "-o",
                f"-p {port} -k {sock} -c listen_addresses=127.0.0.1 -c fsync=off",
                "start")
        if r.returncode:
            raise Unavailable(f"pg_ctl start failed: {r.stderr.strip()[-300:]}")
        started = True
        url = f"postgresql://orchid:{password}@127.0.0.1:{port}/postgres"
        deadline = time.time() + 30
        while True:
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=1):
                    break
            except OSError:
                if time.time() > deadline:
                    raise Unavailable("the server started but does not accept connections")
                time.sleep(0.2)
        yield url, password
    finally:
        if started:
            run(f"{bindir}/pg_ctl", "-D", data, "-m", "immediate", "stop")
        shutil.rmtree(root, ignore_errors=True)


def _quote(s: str) -> str:
    return "'" + s.replace("'", "'\\''") + "'"

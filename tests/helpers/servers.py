"""Local servers for the tests: a free port on 127.0.0.1, start with a bounded health poll, stop.

A server runs in its own process group (``start_new_session``), so :func:`stop` ends it and
every worker it forked (uvicorn) with one signal, SIGKILL after a grace period.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import time
import urllib.error
import urllib.request
from pathlib import Path

HOST = "127.0.0.1"


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free now (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((HOST, 0))
        return int(s.getsockname()[1])


def get(url: str, timeout_s: float = 5.0) -> tuple[int, bytes]:
    with urllib.request.urlopen(url, timeout=timeout_s) as r:
        return r.status, r.read()


def post_json(url: str, body: bytes, timeout_s: float = 60.0) -> tuple[int, bytes]:
    req = urllib.request.Request(url, data=body, headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=timeout_s) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.read()


class Server:
    """``cmd`` started in its own process group, output in ``log``; ready when ``health_url`` says 200."""

    def __init__(self, cmd: list[str], health_url: str, log: Path, env: dict | None = None,
                 cwd: Path | None = None):
        self.cmd, self.health_url, self.log = cmd, health_url, Path(log)
        self._out = open(self.log, "wb")  # noqa: SIM115 (closed in stop)
        self.proc = subprocess.Popen(cmd, stdout=self._out, stderr=subprocess.STDOUT, env=env, cwd=cwd,
                                     start_new_session=True)

    def wait_ready(self, timeout_s: float = 180.0, poll_s: float = 0.5) -> float:
        """Seconds until ``health_url`` answered 200; RuntimeError if the process exits or time runs out."""
        t0 = time.monotonic()
        for _ in range(int(timeout_s / poll_s) + 1):  # bounded
            if self.proc.poll() is not None:
                raise RuntimeError(f"{self.cmd[:4]} exited with {self.proc.returncode}:\n{self.tail()}")
            with contextlib.suppress(OSError):
                if get(self.health_url, timeout_s=2.0)[0] == 200:
                    return time.monotonic() - t0
            if time.monotonic() - t0 > timeout_s:
                break
            time.sleep(poll_s)
        raise RuntimeError(f"{self.health_url} not ready after {timeout_s:.0f} s:\n{self.tail()}")

    def tail(self, n_chars: int = 3000) -> str:
        self._out.flush()
        return self.log.read_text(errors="replace")[-n_chars:]

    def stop(self, grace_s: float = 20.0) -> int | None:
        """SIGTERM to the process group, SIGKILL to what is left after ``grace_s``; waits (bounded)
        until no process of the group runs. Returns the exit status of the leader."""
        pgid = self.proc.pid
        with contextlib.suppress(ProcessLookupError):
            os.killpg(pgid, signal.SIGTERM)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(timeout=grace_s)
        if not _wait_gone(pgid, grace_s):
            with contextlib.suppress(ProcessLookupError):  # workers that outlived their parent
                os.killpg(pgid, signal.SIGKILL)
            _wait_gone(pgid, 10.0)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(timeout=5.0)
        self._out.close()
        return self.proc.returncode


def start(cmd_of_port, health_path: str, log: Path, *, env=None, cwd=None, timeout_s: float = 180.0,
          attempts: int = 2) -> tuple[Server, int]:
    """Start ``cmd_of_port(port)`` on a free port and wait until ``health_path`` answers; a start
    that fails (another process took the port first) is retried on a new port, ``attempts`` in all."""
    for attempt in range(attempts):
        port = free_port()
        srv = Server(cmd_of_port(port), f"http://{HOST}:{port}{health_path}", log, env=env, cwd=cwd)
        try:
            srv.wait_ready(timeout_s=timeout_s)
            return srv, port
        except RuntimeError:
            srv.stop()
            if attempt == attempts - 1:
                raise
    raise ValueError(f"attempts must be >= 1, got {attempts}")


def _wait_gone(pgid: int, timeout_s: float, poll_s: float = 0.1) -> bool:
    """Poll (bounded) until process group ``pgid`` has no running process; whether it is gone."""
    for _ in range(int(timeout_s / poll_s) + 1):
        if not group_alive(pgid):
            return True
        time.sleep(poll_s)
    return not group_alive(pgid)


def group_alive(pgid: int) -> bool:
    """Whether any process of process group ``pgid`` is still running (zombies excluded)."""
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError, IndexError, ValueError):
            fields = stat.read_text().rsplit(")", 1)[1].split()
            if int(fields[2]) == pgid and fields[0] != "Z":
                return True
    return False

"""``deeppack serve`` as a child process on a free loopback port (for the tests, the browser
test and ``benchmarks/serve_load.py``): start it, wait until ``/v1/health`` answers, SIGKILL or
stop it, start it again on the same database."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port nothing listens on now (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class ServerProcess:
    """One ``python -m deeppack serve`` on ``127.0.0.1``, with a token file next to ``db``.

    Args:
        db: the SQLite file (kept across :meth:`kill` and :meth:`start`).
        token: the bearer token (written to ``db``'s folder as ``token``); ``None``: --no-auth.
        log: the server's stdout and stderr go here (default: next to ``db``).
    """

    def __init__(self, db: str | Path, token: str | None = "test-token", log: Path | None = None):
        self.db = Path(db)
        self.token = token
        self.log = Path(log) if log else self.db.with_suffix(".log")
        self.port = 0
        self.proc: subprocess.Popen | None = None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def headers(self) -> dict[str, str]:
        return {} if self.token is None else {"Authorization": f"Bearer {self.token}"}

    def start(self, timeout: float = 60.0) -> ServerProcess:
        """Start on a fresh free port; wait for ``/v1/health``."""
        cmd = [sys.executable, "-m", "deeppack", "serve", "--port", "0", "--db", str(self.db)]
        if self.token is None:
            cmd.append("--no-auth")
        else:
            tf = self.db.parent / "token"
            tf.write_text(self.token + "\n")
            cmd += ["--token-file", str(tf)]
        env = dict(os.environ)
        src = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
        deadline = time.monotonic() + timeout
        for _attempt in range(5):  # a port taken between picking and binding: pick another
            self.port = free_port()
            cmd[5] = str(self.port)
            with open(self.log, "ab") as fh:
                self.proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env)
            while time.monotonic() < deadline:
                if self.proc.poll() is not None:
                    break
                try:
                    with urllib.request.urlopen(self.url + "/v1/health", timeout=2) as r:
                        if r.status == 200:
                            return self
                except OSError:
                    time.sleep(0.05)
            if self.proc.poll() is None:
                self.proc.kill()
                raise TimeoutError(
                    f"deeppack serve did not answer in {timeout:g} s; see {self.log}"
                )
            if "cannot listen" not in self.log.read_text(errors="replace"):
                break
        tail = self.log.read_text(errors="replace")[-2000:]
        raise RuntimeError(f"deeppack serve exited ({self.proc.returncode}):\n{tail}")

    def kill(self) -> None:
        """SIGKILL (no shutdown handler runs), and reap it."""
        if self.proc is not None and self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=30)

    def stop(self) -> None:
        """SIGTERM, then SIGKILL after 10 s."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.kill()

    def __enter__(self) -> ServerProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

"""``aet-hil`` in a subprocess, for tests and benches: start, read what it serves, send fault commands, stop.

    with HilProcess(config_path, "--duration", "60") as hil:
        hil.endpoints["servo_bus"]["link"]      # the symlink path; ["pty"] the /dev/pts path
        hil.command({"fault": "imu_unplug", "disk": 2})
    hil.returncode, hil.usage                   # exit status, the ``exit {json}`` line

Every wait is bounded by ``wait_s`` (hang guards, not timing checks).
"""

from __future__ import annotations

import json
import os
import select
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ENDPOINT_DEVICES = ("servo_bus", "flight_board", "odometry", "control")


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    """A port the kernel just handed out on 127.0.0.1 (free now; another process could still take it)."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def parse_endpoint(line: str) -> tuple[str, dict[str, str]]:
    """``servo_bus pty=/dev/pts/3 link=/tmp/x baud=1000000`` → ("servo_bus", {"pty": ..., "link": ..., ...})."""
    name, *fields = line.split()
    return name, dict(f.split("=", 1) for f in fields if "=" in f)


class HilProcess:
    """One ``aet-hil`` subprocess (see the module docstring)."""

    def __init__(
        self, config: Path, *args: str, wait_s: float = 30.0, cwd: Path | None = None, stdin: int | None = None
    ) -> None:
        self._socket_dir: str | None = None
        if "--control-socket" not in args:  # one per process: several may run at once
            self._socket_dir = tempfile.mkdtemp(prefix="aet-hil-")  # 0700, and short (a socket path is < 108 bytes)
            args = (*args, "--control-socket", os.path.join(self._socket_dir, "control.sock"))
        self.argv = [sys.executable, "-m", "aet_rt.hil.main", "--config", str(config), *args]
        self.wait_s = wait_s
        self.cwd = cwd
        self.stdin = subprocess.DEVNULL if stdin is None else stdin  # never the test runner's terminal
        self.endpoints: dict[str, dict[str, str]] = {}
        self.lines: list[str] = []
        self.usage: dict[str, Any] | None = None
        self.returncode: int | None = None
        self.stderr = ""
        self._proc: subprocess.Popen[bytes] | None = None
        self._out = b""

    # -- life cycle -----------------------------------------------------------------------------------------------
    def __enter__(self) -> HilProcess:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self._proc = subprocess.Popen(
            self.argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=self.stdin, bufsize=0, env=env,
            cwd=self.cwd,
        )
        try:
            while True:
                line = self.next_line()
                if line is None:
                    raise RuntimeError(f"aet-hil exited before ready: {self._finish()}")
                if line == "ready":
                    return self
                if "=" in line and not line.startswith(("aet-hil", "status")):
                    name, fields = parse_endpoint(line)
                    self.endpoints[name] = fields
        except BaseException:
            self._finish(kill=True)
            raise

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def stop(self, sig: int = signal.SIGTERM) -> int:
        """Signal it, collect the rest of its output; the exit status."""
        if self._proc is not None and self._proc.poll() is None:
            self._proc.send_signal(sig)
        self._finish()
        assert self.returncode is not None
        return self.returncode

    def _finish(self, kill: bool = False) -> str:
        proc = self._proc
        if proc is None:
            return self.stderr
        if kill and proc.poll() is None:
            proc.kill()
        try:
            out, err = proc.communicate(timeout=self.wait_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate()
        self.returncode = proc.returncode
        self.stderr = err.decode(errors="replace")
        for line in (self._out + out).decode(errors="replace").splitlines():
            self._keep(line)
        self._out = b""
        self._proc = None
        if self._socket_dir is not None:
            shutil.rmtree(self._socket_dir, ignore_errors=True)
            self._socket_dir = None
        return self.stderr

    # -- output -----------------------------------------------------------------------------------------------------
    def _keep(self, line: str) -> None:
        self.lines.append(line)
        if line.startswith("exit "):
            self.usage = json.loads(line[5:])

    def next_line(self) -> str | None:
        """The next stdout line, or None at EOF; RuntimeError after ``wait_s`` of silence."""
        assert self._proc is not None and self._proc.stdout is not None
        fd = self._proc.stdout.fileno()
        while b"\n" not in self._out:
            ready, _, _ = select.select([fd], [], [], self.wait_s)
            if not ready:
                raise RuntimeError(f"aet-hil printed nothing for {self.wait_s} s")
            chunk = os.read(fd, 65536)
            if not chunk:
                return None
            self._out += chunk
        raw, self._out = self._out.split(b"\n", 1)
        line = raw.decode(errors="replace")
        self._keep(line)
        return line

    def wait_status(self, count: int = 1) -> str:
        """Wait for ``count`` status lines printed after this call (older ones waiting in the pipe are skipped)."""
        self._skip_waiting()
        seen = 0
        while True:
            line = self.next_line()
            if line is None:
                raise RuntimeError("aet-hil exited")
            if line.startswith("status "):
                seen += 1
                if seen >= count:
                    return line

    def _skip_waiting(self) -> None:
        assert self._proc is not None and self._proc.stdout is not None
        fd = self._proc.stdout.fileno()
        while select.select([fd], [], [], 0)[0]:
            chunk = os.read(fd, 65536)
            if not chunk:
                break
            self._out += chunk
        *lines, self._out = self._out.split(b"\n")
        for line in lines:
            self._keep(line.decode(errors="replace"))

    # -- control port -----------------------------------------------------------------------------------------------
    def control_socket(self) -> socket.socket:
        """A new connection to the control port's Unix socket (the caller closes it)."""
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        sock.settimeout(self.wait_s)
        try:
            sock.connect(self.endpoints["control"]["unix"])
        except BaseException:
            sock.close()
            raise
        return sock

    def command(self, cmd: object) -> dict[str, Any]:
        """Send one command (an object, or a raw str line) on a connection of its own (a line that is not a command
        ends its connection; an idle one is closed): its reply."""
        line = cmd if isinstance(cmd, str) else json.dumps(cmd)
        with self.control_socket() as sock:
            sock.sendall(line.encode() + b"\n")
            received = b""
            while b"\n" not in received:
                chunk = sock.recv(65536)
                if not chunk:
                    raise RuntimeError("control port closed")
                received += chunk
        out: dict[str, Any] = json.loads(received.split(b"\n", 1)[0])
        return out

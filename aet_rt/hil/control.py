"""``aet-hil``'s control port: JSON-line fault commands over TCP on 127.0.0.1 (``nc 127.0.0.1 PORT`` works),
and the same commands typed on its terminal (:class:`TerminalControl`, only when stdin is a TTY).

Each line is one command (see :mod:`aet_rt.hil.faults`); each gets one JSON reply line. A line longer than
:data:`MAX_LINE` is refused and the connection closed (a client that never sends a newline cannot grow us).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
from collections.abc import Callable

from aet_rt.hil.faults import FaultController
from aet_rt.transport import ByteStream, LinkClosed, TcpListener

MAX_LINE = 4096


class ControlServer:
    """Serves :class:`FaultController` on a TCP port until :meth:`close`."""

    def __init__(self, controller: FaultController, host: str = "127.0.0.1", port: int = 0) -> None:
        self.controller = controller
        self.listener = TcpListener(host, port)
        self.commands = 0
        self.refused = 0
        self._tasks: set[asyncio.Task[None]] = set()
        self._acceptor: asyncio.Task[None] | None = None

    @property
    def address(self) -> tuple[str, int]:
        return self.listener.address

    async def open(self) -> ControlServer:
        await self.listener.open()
        self._acceptor = asyncio.create_task(self._accept(), name="hil-control")
        return self

    async def close(self) -> None:
        tasks = [t for t in (self._acceptor, *self._tasks) if t is not None]
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        await self.listener.close()

    async def _accept(self) -> None:
        while True:
            link = await self.listener.accept()
            task = asyncio.create_task(self._session(link), name="hil-control-session")
            self._tasks.add(task)
            task.add_done_callback(self._tasks.discard)

    async def _session(self, link: ByteStream) -> None:
        buffer = b""
        try:
            while True:
                buffer += await link.read(4096)
                *lines, buffer = buffer.split(b"\n")
                for line in lines:
                    if line.strip():
                        self._answer(link, line)
                if len(buffer) > MAX_LINE:
                    link.write(b'{"ok": false, "error": "line too long"}\n')
                    return
        except LinkClosed:
            return
        finally:
            with contextlib.suppress(LinkClosed):
                await link.close()

    def _answer(self, link: ByteStream, line: bytes) -> None:
        reply = self.controller.handle_line(line)
        self.commands += 1
        self.refused += not reply["ok"]
        link.write(json.dumps(reply).encode() + b"\n")


class TerminalControl:
    """Commands typed on a TTY (canonical mode: one line per read); replies printed as ``control {json}``."""

    def __init__(self, controller: FaultController, fd: int, say: Callable[[str], None]) -> None:
        self.controller = controller
        self.fd = fd
        self.say = say
        self._loop: asyncio.AbstractEventLoop | None = None

    def open(self) -> TerminalControl:
        self._loop = asyncio.get_running_loop()
        self._loop.add_reader(self.fd, self._on_line)
        return self

    def close(self) -> None:
        if self._loop is not None:
            self._loop.remove_reader(self.fd)
            self._loop = None

    def _on_line(self) -> None:
        try:
            data = os.read(self.fd, MAX_LINE)
        except OSError:
            data = b""
        if not data:  # the terminal went away: stop listening, keep serving
            self.close()
            return
        for line in data.splitlines():
            if line.strip():
                self.say("control " + json.dumps(self.controller.handle_line(line)))

"""``aet-hil``'s control port: JSON-line fault commands over TCP on 127.0.0.1 (``nc 127.0.0.1 PORT`` works).

Each line is one command (see :mod:`aet_rt.sim.hil_faults`); each gets one JSON reply line. A line longer than
:data:`MAX_LINE` is refused and the connection closed (a client that never sends a newline cannot grow us).
"""

from __future__ import annotations

import asyncio
import contextlib
import json

from aet_rt.sim.hil_faults import FaultController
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

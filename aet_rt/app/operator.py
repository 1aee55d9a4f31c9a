"""The operator's local command interface: JSON lines over TCP on 127.0.0.1 (``aet-run --command-port N``).

One command per line, one JSON reply per line (the schema is in :mod:`aet_rt.control.commands`). A command is
validated twice — its form by the schema, its effect by the vehicle (mode machine, limits, IK) — and a refused
command changes nothing. Try it with ``nc 127.0.0.1 N`` and ``{"cmd": "status"}``.
"""

from __future__ import annotations

import asyncio
import contextlib

from aet_rt.app.commander import Commander
from aet_rt.app.daemon import Daemon
from aet_rt.control.commands import CommandError, parse_command, reply_error, reply_ok
from aet_rt.transport import LinkClosed
from aet_rt.transport.net import TcpLink, TcpListener


class OperatorInterface:
    def __init__(self, daemon: Daemon, port: int) -> None:
        self.daemon = daemon
        self.listener = TcpListener("127.0.0.1", port)
        self.commander = Commander(daemon, "operator")

    async def serve(self) -> None:
        await self.listener.open()
        self.daemon.log.write(f"operator interface on tcp://127.0.0.1:{self.listener.address[1]}")
        clients: set[asyncio.Task[None]] = set()
        try:
            while True:
                link = await self.listener.accept()
                task = asyncio.create_task(self._client(link))
                clients.add(task)
                task.add_done_callback(clients.discard)
        finally:
            for task in clients:
                task.cancel()
            await asyncio.gather(*clients, return_exceptions=True)
            await self.listener.close()

    async def _client(self, link: TcpLink) -> None:
        buffer = b""
        try:
            while True:
                buffer += await link.read()
                while b"\n" in buffer:
                    line, buffer = buffer.split(b"\n", 1)
                    if line.strip():
                        link.write(await self.execute(line))
                if len(buffer) > 64 * 1024:
                    link.write(reply_error("line too long (64 KiB max)"))
                    buffer = b""
        except LinkClosed:
            pass
        finally:
            with contextlib.suppress(Exception):
                await link.close()

    async def execute(self, line: bytes) -> bytes:
        self.daemon.operator_seen_at = self.daemon.clock.now()
        try:
            reason = await self.commander.execute(parse_command(line))
        except CommandError as exc:
            reason = str(exc)
        if reason is None:
            return reply_ok(mode=self.daemon.modes.vehicle.value, arm=self.daemon.modes.arm.value)
        self.daemon.log.write(f"operator command refused: {reason}")
        return reply_error(reason)

"""``aet-hil``'s control port: JSON-line fault commands on a private Unix socket (``nc -U PATH``), and, when asked
for, a loopback TCP port whose clients send a token first; the same commands typed on its terminal
(:class:`TerminalControl`, only when stdin is a TTY of ours).

Each line is one command (see :mod:`aet_rt.hil.faults`); each gets one JSON reply line. The socket and port follow
the operator interface's rules (:mod:`aet_rt.access.lines`: peer uid checked, connection limit, idle timeout, line
cap, rate limit, a client that does not read dropped); a line that is not a command closes its connection after
the reply. The terminal is the user's own: a typo there gets its error reply and the terminal keeps listening.
"""

from __future__ import annotations

import asyncio
import json
import os
from collections.abc import Callable

from aet_rt.access import AccessError
from aet_rt.access.lines import Answer, CredentialsOf, link_credentials
from aet_rt.access.ports import configured_server
from aet_rt.config.access import PortAccessConfig
from aet_rt.hil.faults import FaultController
from aet_rt.runtime.clock import Clock

TTY_MAX_LINE = 4096  # a canonical-mode terminal line is at most 4095 bytes


class ControlServer:
    """Serves :class:`FaultController` as ``access`` describes until :meth:`close`."""

    def __init__(self, controller: FaultController, access: PortAccessConfig, clock: Clock,
                 say: Callable[[str], None], *, credentials: CredentialsOf = link_credentials) -> None:
        self.controller = controller
        self.commands = 0
        self.refused = 0
        self.server = configured_server(access, "aet-hil", "control", self._answer, clock, say,
                                        credentials=credentials)

    def endpoints(self) -> list[str]:
        return self.server.endpoints()

    async def open(self) -> ControlServer:
        await self.server.open()
        return self

    async def close(self) -> None:
        await self.server.close()

    async def _answer(self, line: bytes) -> Answer:
        reply, valid = self.controller.answer_line(line)
        self.commands += 1
        self.refused += not reply["ok"]
        return Answer(json.dumps(reply).encode() + b"\n", valid)


class TerminalControl:
    """Commands typed on a TTY (canonical mode: one line per read); replies printed as ``control {json}``."""

    def __init__(self, controller: FaultController, fd: int, say: Callable[[str], None]) -> None:
        owner = os.fstat(fd).st_uid
        if not os.isatty(fd) or owner not in (os.geteuid(), 0):
            raise AccessError(f"fd {fd}: not a terminal of ours (owner uid {owner}): no terminal control")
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
            data = os.read(self.fd, TTY_MAX_LINE)
        except OSError:
            data = b""
        if not data:  # the terminal went away: stop listening, keep serving
            self.close()
            return
        for line in data.splitlines():
            if line.strip():
                self.say("control " + json.dumps(self.controller.handle_line(line)))

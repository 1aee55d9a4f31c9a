"""COMMAND_LONG transactions: send, match the COMMAND_ACK, retry, follow IN_PROGRESS. Outcomes are data.

MAVLink command protocol: the ACK is matched by command id and the target that was addressed; a resend
increments ``confirmation``; after MAV_RESULT_IN_PROGRESS the sender waits for the final ACK and does not resend.
Only one command of a given id is outstanding per target at a time (a later call waits its turn).
"""

from __future__ import annotations

import asyncio
import enum
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from aet_rt.runtime import Clock
from protocols.mavlink import build_message

MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
ARM_DISARM_FORCE = 21196.0
"""param2 of ARM_DISARM that overrides pre-arm checks / forces disarm in flight (PX4 and ArduPilot)."""


class MavResult(enum.IntEnum):
    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5
    CANCELLED = 6
    COMMAND_LONG_ONLY = 7
    COMMAND_INT_ONLY = 8
    COMMAND_UNSUPPORTED_MAV_FRAME = 9


class CommandOutcome(enum.Enum):
    ACCEPTED = "accepted"
    REFUSED = "refused"  # the board answered with another MAV_RESULT
    TIMEOUT = "timeout"  # no (final) ACK after all attempts
    LINK_DOWN = "link_down"  # could not be written
    NOT_SENT = "not_sent"  # refused locally (precondition), see ``detail``


@dataclass(frozen=True, slots=True)
class FlightCommandResult:
    command: int
    outcome: CommandOutcome
    result: MavResult | int | None = None
    attempts: int = 0
    progress: int | None = None
    result_param2: int | None = None
    detail: str | None = None

    @property
    def accepted(self) -> bool:
        return self.outcome is CommandOutcome.ACCEPTED


def _result_code(value: int) -> MavResult | int:
    return MavResult(value) if value in MavResult._value2member_map_ else value


@dataclass(slots=True)
class _Pending:
    command: int
    target: tuple[int, int]
    acks: asyncio.Queue[Any]


class CommandClient:
    """Runs command transactions over ``send`` (encode + write; False when the link is down)."""

    def __init__(self, send: Callable[[Any], bool], clock: Clock, counters: Counter[str]) -> None:
        self._send = send
        self._clock = clock
        self._counters = counters
        self._pending: list[_Pending] = []
        self._locks: dict[tuple[int, int, int], asyncio.Lock] = {}

    def on_ack(self, msg: Any, source: tuple[int, int], own: tuple[int, int]) -> None:
        """Route a COMMAND_ACK from ``source`` to the transaction waiting for it."""
        to_sys, to_comp = int(msg.target_system), int(msg.target_component)
        if to_sys not in (0, own[0]) or to_comp not in (0, own[1]):
            return  # an ACK for another GCS / companion on the same link
        for pending in self._pending:
            sys_ok = pending.target[0] in (0, source[0])
            comp_ok = pending.target[1] in (0, source[1])
            if pending.command == msg.command and sys_ok and comp_ok:
                pending.acks.put_nowait(msg)
                return
        self._counters["unmatched_acks"] += 1

    async def command_long(
        self,
        command: int,
        params: Sequence[float] = (),
        *,
        target: tuple[int, int],
        timeout: float = 0.5,
        retries: int = 3,
        in_progress_timeout: float = 5.0,
    ) -> FlightCommandResult:
        """Send COMMAND_LONG and wait for its final ACK; resend with ``confirmation`` + 1 on each timeout.

        Each wait is ``timeout`` × 1.5^attempt, capped at 4 × ``timeout`` (bounded backoff).
        """
        values = [float(p) for p in params]
        if len(values) > 7:
            detail = f"{len(values)} params, COMMAND_LONG has 7"
            return FlightCommandResult(command, CommandOutcome.NOT_SENT, detail=detail)
        values += [0.0] * (7 - len(values))
        key = (command, *target)
        async with self._locks.setdefault(key, asyncio.Lock()):
            pending = _Pending(command, target, asyncio.Queue())
            self._pending.append(pending)
            try:
                return await self._attempts(pending, values, timeout, retries, in_progress_timeout)
            finally:
                self._pending.remove(pending)

    async def _attempts(
        self, pending: _Pending, values: list[float], timeout: float, retries: int, in_progress_timeout: float
    ) -> FlightCommandResult:
        command = pending.command
        for attempt in range(retries + 1):
            msg = build_message(
                "COMMAND_LONG", target_system=pending.target[0], target_component=pending.target[1],
                command=command, confirmation=min(attempt, 255),
                param1=values[0], param2=values[1], param3=values[2], param4=values[3],
                param5=values[4], param6=values[5], param7=values[6],
            )
            if not self._send(msg):
                return FlightCommandResult(command, CommandOutcome.LINK_DOWN, attempts=attempt + 1)
            self._counters["commands_sent"] += 1
            ack = await self._next_ack(pending, min(timeout * 1.5**attempt, 4 * timeout))
            if ack is None:
                self._counters["ack_timeouts"] += 1
                continue
            return await self._final(pending, ack, attempt + 1, in_progress_timeout)
        return FlightCommandResult(command, CommandOutcome.TIMEOUT, attempts=retries + 1)

    async def _final(
        self, pending: _Pending, ack: Any, attempts: int, in_progress_timeout: float
    ) -> FlightCommandResult:
        progress: int | None = None
        while ack.result == MavResult.IN_PROGRESS:
            progress = int(ack.progress)
            nxt = await self._next_ack(pending, in_progress_timeout)
            if nxt is None:
                self._counters["ack_timeouts"] += 1
                return FlightCommandResult(pending.command, CommandOutcome.TIMEOUT, MavResult.IN_PROGRESS, attempts,
                                           progress, detail="no final ACK after IN_PROGRESS")
            ack = nxt
        result = _result_code(int(ack.result))
        outcome = CommandOutcome.ACCEPTED if result == MavResult.ACCEPTED else CommandOutcome.REFUSED
        if outcome is CommandOutcome.REFUSED:
            self._counters["commands_refused"] += 1
        return FlightCommandResult(pending.command, outcome, result, attempts, progress, int(ack.result_param2))

    async def _next_ack(self, pending: _Pending, wait: float) -> Any | None:
        try:
            return await self._clock.wait_for(pending.acks.get(), wait)
        except TimeoutError:
            return None

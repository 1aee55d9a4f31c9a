"""Operations on the flight board over its link: message intervals, commands, modes, parameters."""

from __future__ import annotations

import asyncio
from collections import Counter
from collections.abc import Sequence
from typing import Any

from aet_rt.config.devices import FlightBoardConfig
from aet_rt.devices.flight_commands import (
    ARM_DISARM_FORCE,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_REQUEST_MESSAGE,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    CommandClient,
    CommandOutcome,
    FlightCommandResult,
)
from aet_rt.devices.flight_health import LinkHealth
from aet_rt.devices.flight_modes import MAV_AUTOPILOT_PX4, FlightMode, UnsupportedAutopilot, set_mode_params
from aet_rt.devices.flight_param_client import ParamClient, ParamList
from aet_rt.devices.flight_params import Param, ParamType
from aet_rt.devices.flight_setpoints import SetpointStream
from aet_rt.devices.flight_telemetry import BoardHeartbeat
from aet_rt.runtime import Clock
from protocols.errors import EncodeError
from protocols.mavlink import message_class


class FlightOperations:
    """Mixin of :class:`~aet_rt.devices.flight_link.FlightLink`: the request/response side of the link."""

    config: FlightBoardConfig
    target: tuple[int, int]
    counters: Counter[str]
    health: LinkHealth
    commands: CommandClient
    params: ParamClient
    setpoints: SetpointStream
    board: BoardHeartbeat | None
    interval_results: dict[str, FlightCommandResult]
    _clock: Clock
    _command_timeout: float
    _command_retries: int
    _waiters: dict[str, list[asyncio.Future[Any]]]

    def expect(self, msg_name: str) -> asyncio.Future[Any]:
        """A future for the next ``msg_name`` from the board (registered now, before any request is sent)."""
        fut: asyncio.Future[Any] = asyncio.get_running_loop().create_future()
        self._waiters.setdefault(msg_name, []).append(fut)
        return fut

    async def wait_expected(self, msg_name: str, fut: asyncio.Future[Any], timeout: float) -> Any | None:
        """The message ``fut`` (from :meth:`expect`) resolves to, or None after ``timeout`` seconds."""
        try:
            return await self._clock.wait_for(asyncio.shield(fut), timeout)
        except TimeoutError:
            return None
        finally:
            waiters = self._waiters.get(msg_name, [])
            if fut in waiters:
                waiters.remove(fut)
            fut.cancel()

    async def wait_message(self, msg_name: str, timeout: float) -> Any | None:
        """The next ``msg_name`` from the board, or None after ``timeout`` seconds."""
        return await self.wait_expected(msg_name, self.expect(msg_name), timeout)

    async def request_intervals(self) -> dict[str, FlightCommandResult]:
        """MAV_CMD_SET_MESSAGE_INTERVAL for every configured message; results (refusals too) are kept."""
        for msg_name, rate in self.config.message_intervals.items():
            if rate <= 0:
                continue
            result = await self.set_message_interval(msg_name, rate)
            self.interval_results[msg_name] = result
            if not result.accepted:
                self.counters["interval_refused"] += 1
                self.health.note_error(f"SET_MESSAGE_INTERVAL {msg_name}: {result.outcome.value} {result.result!r}")
        return dict(self.interval_results)

    async def set_message_interval(self, msg_name: str, rate_hz: float) -> FlightCommandResult:
        """Ask the board to stream ``msg_name`` at ``rate_hz`` (≤ 0: stop it)."""
        try:
            msgid = int(message_class(msg_name).id)
        except EncodeError as exc:
            return FlightCommandResult(MAV_CMD_SET_MESSAGE_INTERVAL, CommandOutcome.NOT_SENT, detail=str(exc))
        interval_us = 1e6 / rate_hz if rate_hz > 0 else -1.0
        return await self.command_long(MAV_CMD_SET_MESSAGE_INTERVAL, (msgid, interval_us))

    # -- commands ---------------------------------------------------------------------------------------------

    async def command_long(
        self,
        command: int,
        params: Sequence[float] = (),
        *,
        timeout: float | None = None,
        retries: int | None = None,
        in_progress_timeout: float = 5.0,
    ) -> FlightCommandResult:
        """COMMAND_LONG to the board; see :class:`CommandClient`. Never raises for protocol faults."""
        return await self.commands.command_long(
            command, params, target=self.target,
            timeout=self._command_timeout if timeout is None else timeout,
            retries=self._command_retries if retries is None else retries,
            in_progress_timeout=in_progress_timeout,
        )

    async def arm(self, *, force: bool = False) -> FlightCommandResult:
        return await self.command_long(MAV_CMD_COMPONENT_ARM_DISARM, (1.0, ARM_DISARM_FORCE if force else 0.0))

    async def disarm(self, *, force: bool = False) -> FlightCommandResult:
        return await self.command_long(MAV_CMD_COMPONENT_ARM_DISARM, (0.0, ARM_DISARM_FORCE if force else 0.0))

    async def set_mode(self, mode: FlightMode) -> FlightCommandResult:
        """MAV_CMD_DO_SET_MODE with the board's custom mode for ``mode`` (table in :mod:`flight_modes`).

        PX4 OFFBOARD is only requested while setpoints stream above 2 Hz (else PX4 refuses or falls back).
        """
        autopilot = self.board.autopilot if self.board is not None else -1
        try:
            p = set_mode_params(mode, autopilot)
        except UnsupportedAutopilot as exc:
            return FlightCommandResult(MAV_CMD_DO_SET_MODE, CommandOutcome.NOT_SENT, detail=str(exc))
        offboard = mode in (FlightMode.OFFBOARD, FlightMode.OFFBOARD_NOGPS)
        if offboard and autopilot == MAV_AUTOPILOT_PX4 and not self.setpoints.streaming(self._clock.now()):
            return FlightCommandResult(MAV_CMD_DO_SET_MODE, CommandOutcome.NOT_SENT,
                                       detail="PX4 OFFBOARD needs setpoints streaming above 2 Hz first")
        return await self.command_long(MAV_CMD_DO_SET_MODE, (p.base_mode, p.custom_mode, p.custom_sub_mode))

    async def request_message(self, msg_name: str, *, timeout: float = 1.0) -> Any | None:
        """MAV_CMD_REQUEST_MESSAGE (e.g. ``AUTOPILOT_VERSION``); the message, or None if refused or not sent."""
        try:
            msgid = int(message_class(msg_name).id)
        except EncodeError:
            return None
        fut = self.expect(msg_name)
        result = await self.command_long(MAV_CMD_REQUEST_MESSAGE, (msgid,))
        return await self.wait_expected(msg_name, fut, timeout if result.accepted else 0.0)

    # -- parameters -------------------------------------------------------------------------------------------

    async def get_param(self, name: str, *, timeout: float = 0.5, retries: int = 3) -> Param:
        return await self.params.get_param(name, timeout=timeout, retries=retries)

    async def set_param(
        self, name: str, value: float, ptype: ParamType | None = None, *, timeout: float = 0.5, retries: int = 3
    ) -> Param:
        return await self.params.set_param(name, value, ptype, timeout=timeout, retries=retries)

    async def list_params(self, *, quiet: float = 0.3, retries: int = 3) -> ParamList:
        return await self.params.list_params(quiet=quiet, retries=retries)


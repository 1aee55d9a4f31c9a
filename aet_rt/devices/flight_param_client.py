"""Parameter transactions: read, set and list, matched on PARAM_VALUE, with retries and re-requests."""

from __future__ import annotations

import asyncio
import math
import struct
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from aet_rt.devices.flight_params import (
    Param,
    ParamEncoding,
    ParamType,
    decode_param,
    param_id,
    param_set_message,
)
from aet_rt.runtime import Clock
from protocols.mavlink import build_message

INDEX_UNKNOWN = 0xFFFF
"""param_index of a PARAM_VALUE that is not part of a list (some firmwares answer reads and sets so)."""


class ParamTimeout(TimeoutError):
    """No PARAM_VALUE for ``name`` after ``attempts`` requests."""

    def __init__(self, name: str, attempts: int) -> None:
        self.name = name
        self.attempts = attempts
        super().__init__(f"parameter {name}: no PARAM_VALUE after {attempts} request(s)")


class ParamRejected(ValueError):
    """The board answered a PARAM_SET with a different value (it refused or clamped it)."""

    def __init__(self, name: str, requested: float, reported: Param) -> None:
        self.name = name
        self.requested = requested
        self.reported = reported
        super().__init__(f"parameter {name}: set to {requested!r}, board reports {reported.value!r}")


@dataclass(frozen=True, slots=True)
class ParamList:
    """Result of :meth:`ParamClient.list_params`; ``missing`` are indices never received."""

    params: dict[str, Param]
    count: int
    missing: tuple[int, ...]
    rerequested: int = 0

    @property
    def complete(self) -> bool:
        return self.count > 0 and not self.missing


@dataclass(slots=True)
class _Listing:
    by_index: dict[int, Param] = field(default_factory=dict)
    count: int = 0
    news: asyncio.Event = field(default_factory=asyncio.Event)


def _same_value(param: Param, requested: float) -> bool:
    if param.type == ParamType.REAL32:
        want = struct.unpack("<f", struct.pack("<f", float(requested)))[0]
        return bool(param.value == want or (math.isnan(want) and math.isnan(float(param.value))))
    return param.value == requested


class ParamClient:
    """Parameter protocol for one target over ``send``; ``encoding`` follows the board's firmware."""

    def __init__(self, send: Callable[[Any], bool], clock: Clock, counters: Counter[str]) -> None:
        self._send = send
        self._clock = clock
        self._counters = counters
        self.target: tuple[int, int] = (1, 1)
        self.encoding = ParamEncoding.BYTEWISE
        self.cache: dict[str, Param] = {}
        self._waiters: dict[str, list[asyncio.Future[Param]]] = {}
        self._listing: _Listing | None = None

    def on_param_value(self, msg: Any) -> None:
        param = decode_param(msg, self.encoding)
        self.cache[param.name] = param
        for fut in self._waiters.pop(param.name, []):
            if not fut.done():
                fut.set_result(param)
        listing = self._listing
        if listing is not None and param.index != INDEX_UNKNOWN and 0 <= param.index < param.count:
            listing.count = max(listing.count, param.count)
            if param.index not in listing.by_index:
                listing.by_index[param.index] = param
                listing.news.set()

    async def get_param(self, name: str, *, timeout: float = 0.5, retries: int = 3) -> Param:
        """Read one parameter by name (PARAM_REQUEST_READ → PARAM_VALUE)."""
        raw = param_id(name)
        msg = build_message("PARAM_REQUEST_READ", target_system=self.target[0], target_component=self.target[1],
                            param_id=raw, param_index=-1)
        return await self._transact(name, msg, timeout, retries)

    async def set_param(
        self, name: str, value: float, ptype: ParamType | None = None, *, timeout: float = 0.5, retries: int = 3
    ) -> Param:
        """Write one parameter and return what the board confirms; :class:`ParamRejected` if it differs.

        Without ``ptype`` the type is the board's own (read first if not cached).
        """
        if ptype is None:
            known = self.cache.get(name) or await self.get_param(name, timeout=timeout, retries=retries)
            ptype = ParamType(int(known.type))
        msg = param_set_message(self.target, name, value, int(ptype), self.encoding)
        reported = await self._transact(name, msg, timeout, retries)
        if not _same_value(reported, value):
            self._counters["param_rejected"] += 1
            raise ParamRejected(name, value, reported)
        return reported

    async def _transact(self, name: str, msg: Any, timeout: float, retries: int) -> Param:
        loop = asyncio.get_running_loop()
        for attempt in range(retries + 1):
            fut: asyncio.Future[Param] = loop.create_future()
            self._waiters.setdefault(name, []).append(fut)
            try:
                if self._send(msg):
                    return await self._clock.wait_for(asyncio.shield(fut), min(timeout * 1.5**attempt, 4 * timeout))
            except TimeoutError:
                self._counters["param_timeouts"] += 1
            finally:
                waiters = self._waiters.get(name, [])
                if fut in waiters:
                    waiters.remove(fut)
                fut.cancel()
        raise ParamTimeout(name, retries + 1)

    async def list_params(self, *, quiet: float = 0.3, retries: int = 3, batch: int = 16) -> ParamList:
        """All parameters: PARAM_REQUEST_LIST, then PARAM_REQUEST_READ by index for each one missing.

        Collection ends when ``quiet`` seconds pass without a new value; ``retries`` bounds both the list
        requests (while nothing arrives) and the rounds of re-requests; ``batch`` caps reads sent per round.
        """
        listing = _Listing()
        self._listing = listing
        rerequested = 0
        try:
            request = build_message("PARAM_REQUEST_LIST", target_system=self.target[0],
                                    target_component=self.target[1])
            for _ in range(retries + 1):
                if self._send(request):
                    await self._until_quiet(listing, quiet)
                if listing.count:
                    break
            for _ in range(retries):
                missing = [i for i in range(listing.count) if i not in listing.by_index]
                if not missing:
                    break
                for index in missing[:batch]:
                    rerequested += self._send(self._read_by_index(index))
                await self._until_quiet(listing, quiet)
        finally:
            self._listing = None
        missing_final = tuple(i for i in range(listing.count) if i not in listing.by_index)
        self._counters["param_missing"] += len(missing_final)
        params = {p.name: p for _, p in sorted(listing.by_index.items())}
        return ParamList(params, listing.count, missing_final, rerequested)

    def _read_by_index(self, index: int) -> Any:
        return build_message("PARAM_REQUEST_READ", target_system=self.target[0], target_component=self.target[1],
                             param_id=b"", param_index=index)

    async def _until_quiet(self, listing: _Listing, quiet: float) -> None:
        while len(listing.by_index) < listing.count or not listing.count:
            listing.news.clear()
            try:
                await self._clock.wait_for(listing.news.wait(), quiet)
            except TimeoutError:
                return

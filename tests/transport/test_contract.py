"""One contract, every link kind (python-can's Back2BackTestCase idea): each pair is (driver end, far end).

Real hardware joins opt-in: set AET_SERIAL_PAIR to two cross-wired serial ports (see ``serial_pair``)."""

from __future__ import annotations

import asyncio
import os
from collections.abc import AsyncIterator, Awaitable, Callable
from contextlib import asynccontextmanager

import pytest

from aet_rt.transport import (
    ByteStream,
    LinkClosed,
    MemoryLink,
    PtyPair,
    TcpLink,
    TcpListener,
    UdpLink,
    open_link,
    open_links,
)

GUARD = 5.0  # hang guard only
Pair = tuple[ByteStream, ByteStream]


@asynccontextmanager
async def memory_pair() -> AsyncIterator[Pair]:
    link = await MemoryLink("contract", 1_000_000).open()
    try:
        yield link.host, link.device
    finally:
        await link.close()


@asynccontextmanager
async def pty_pair() -> AsyncIterator[Pair]:
    pair = await PtyPair(1_000_000).open()
    client = pair.client()
    try:
        await client.open()
        yield client, pair.master
    finally:
        await client.close()
        await pair.close()


@asynccontextmanager
async def udp_pair() -> AsyncIterator[Pair]:
    far = UdpLink(local=("127.0.0.1", 0))
    await far.open()
    near = UdpLink(remote=far.local_address)
    await near.open()
    try:
        near.write(b"\x00")  # the bound end learns its peer from the first datagram
        assert await asyncio.wait_for(far.read(), GUARD) == b"\x00"
        yield near, far
    finally:
        await near.close()
        await far.close()


@asynccontextmanager
async def tcp_pair() -> AsyncIterator[Pair]:
    listener = TcpListener()
    await listener.open()
    near = TcpLink(*listener.address)
    await near.open()
    far = await asyncio.wait_for(listener.accept(), GUARD)
    try:
        yield near, far
    finally:
        await near.close()
        await far.close()
        await listener.close()


@asynccontextmanager
async def serial_pair() -> AsyncIterator[Pair]:
    """Opt-in hardware: two adapters wired TX↔RX, named by AET_SERIAL_PAIR="/dev/ttyUSB0,/dev/ttyUSB1@1000000"."""
    ports, _, baud = os.environ["AET_SERIAL_PAIR"].partition("@")
    first, second = ports.split(",")
    near = await open_link(f"serial:{first}@{baud or 1_000_000}")
    try:
        far = await open_link(f"serial:{second}@{baud or 1_000_000}")
    except BaseException:
        await near.close()
        raise
    try:
        yield near, far
    finally:
        await near.close()
        await far.close()


PAIRS: dict[str, Callable[[], object]] = {"memory": memory_pair, "pty": pty_pair, "udp": udp_pair, "tcp": tcp_pair}
if os.environ.get("AET_SERIAL_PAIR"):
    PAIRS["serial"] = serial_pair


async def _read_exactly(link: ByteStream, n: int) -> bytes:
    got = bytearray()
    while len(got) < n:
        chunk = await asyncio.wait_for(link.read(n - len(got)), GUARD)
        assert 1 <= len(chunk) <= n - len(got)
        got += chunk
    return bytes(got)


async def _run(kind: str, body: Callable[[ByteStream, ByteStream], Awaitable[None]]) -> None:
    async with PAIRS[kind]() as (near, far):  # type: ignore[attr-defined]
        await body(near, far)


@pytest.mark.asyncio
@pytest.mark.parametrize("kind", sorted(PAIRS))
async def test_bytes_cross_both_ways_unchanged(kind: str) -> None:
    async def body(near: ByteStream, far: ByteStream) -> None:
        request = bytes.fromhex("FFFEFE168E2A0201000802000403000C04000005FF0F06D0072A")
        near.write(request)
        await near.drain()
        assert await _read_exactly(far, len(request)) == request
        far.write(bytes(range(256)))
        await far.drain()
        assert await _read_exactly(near, 256) == bytes(range(256))
        assert near.counters.bytes_tx >= len(request) and near.counters.bytes_rx == 256

    await _run(kind, body)


@pytest.mark.asyncio
@pytest.mark.parametrize("kind", sorted(PAIRS))
async def test_read_respects_max_bytes_and_a_cancelled_read_loses_nothing(kind: str) -> None:
    async def body(near: ByteStream, far: ByteStream) -> None:
        pending = asyncio.get_running_loop().create_task(near.read())
        await asyncio.sleep(0)
        pending.cancel()
        with pytest.raises(asyncio.CancelledError):
            await pending
        far.write(b"0123456789")
        await far.drain()
        assert await _read_exactly(near, 4) == b"0123"
        assert await _read_exactly(near, 6) == b"456789"

    await _run(kind, body)


@pytest.mark.asyncio
@pytest.mark.parametrize("kind", sorted(PAIRS))
async def test_open_links_are_registered_and_closed_ones_refuse_io(kind: str) -> None:
    async def body(near: ByteStream, far: ByteStream) -> None:
        assert near in open_links() and far in open_links()
        assert near.is_open and near.info.name
        reader = asyncio.get_running_loop().create_task(near.read())
        await asyncio.sleep(0)
        await near.close()
        await near.close()  # idempotent
        with pytest.raises(LinkClosed):
            await asyncio.wait_for(reader, GUARD)
        assert not near.is_open and near not in open_links()
        with pytest.raises(LinkClosed):
            near.write(b"x")
        with pytest.raises(LinkClosed):
            await near.read()

    await _run(kind, body)


@pytest.mark.asyncio
async def test_serial_client_sees_link_closed_when_the_device_end_disappears() -> None:
    """A USB adapter pulled out looks like this to pyserial: EIO on read, then LinkClosed after buffered bytes."""
    pair = await PtyPair(1_000_000).open()
    client = pair.client()
    await client.open()
    pair.master.write(b"last words")
    await pair.master.drain()
    assert await _read_exactly(client, 10) == b"last words"
    await pair.close()
    with pytest.raises(LinkClosed) as info:
        await asyncio.wait_for(client.read(), GUARD)
    assert "connection lost" in info.value.reason
    with pytest.raises(LinkClosed):
        client.write(b"x")
    await client.close()

"""LinkBase.listen: chunks handed to a callback as they arrive, in order, with the same timing as read()."""

from __future__ import annotations

import asyncio

import pytest

from aet_rt.transport import MemoryLink
from aet_rt.transport.base import ListenableStream
from aet_rt.transport.errors import ConcurrentRead, LinkClosed
from tests.transport.vloop import run_virtual


def test_listener_gets_the_buffered_bytes_first_then_each_chunk_then_the_close() -> None:
    async def main() -> tuple[list[tuple[float, bytes]], list[str], int, int]:
        link = await MemoryLink("listen", 1_000_000).open()
        loop = asyncio.get_running_loop()
        assert isinstance(link.device, ListenableStream)
        link.host.write(b"early")
        await asyncio.sleep(0.001)  # arrives while nobody listens: buffered
        got: list[tuple[float, bytes]] = []
        closed: list[str] = []
        link.device.listen(lambda b: got.append((loop.time(), b)), closed.append)
        with pytest.raises(ConcurrentRead):
            await link.device.read()
        link.host.write(b"A" * 10)
        link.host.write(b"B")
        await asyncio.sleep(0.001)
        link.device.unlisten()
        link.host.write(b"later")
        await asyncio.sleep(0.001)
        tail = await link.device.read()
        link.device.listen(lambda b: got.append((loop.time(), b)), closed.append)
        await link.close()
        return got, closed, len(tail), link.device.counters.bytes_rx

    got, closed, tail, rx = run_virtual(main())
    assert [c for _, c in got] == [b"early", b"A" * 10, b"B"]
    assert got[1][0] < got[2][0]  # each chunk at its own wire time, as read() would see it
    assert tail == 5 and rx == 5 + 11 + 5
    assert len(closed) == 1


def test_listen_on_an_unopened_link_is_refused() -> None:
    link = MemoryLink("unopened", 1_000_000)
    with pytest.raises(LinkClosed):
        link.device.listen(lambda b: None, lambda r: None)


class _ReadOnly:
    """A stream with read() only (not a ListenableStream)."""

    def __init__(self, link: object) -> None:
        self._link = link

    def __getattr__(self, name: str) -> object:
        if name in ("listen", "unlisten"):
            raise AttributeError(name)
        return getattr(self._link, name)


def test_receive_gives_the_same_chunks_and_reason_listening_or_reading() -> None:
    from aet_rt.transport import receive

    def scenario(listen: bool) -> tuple[list[tuple[float, bytes]], str]:
        async def main() -> tuple[list[tuple[float, bytes]], str]:
            link = await MemoryLink("rx", 115_200).open()
            loop = asyncio.get_running_loop()
            stream = link.device if listen else _ReadOnly(link.device)
            assert isinstance(stream, ListenableStream) is listen
            got: list[tuple[float, bytes]] = []

            async def writer() -> None:
                for k in range(5):
                    link.host.write(bytes([k]) * (k + 1))
                    await asyncio.sleep(0.002)
                await link.close()

            w = asyncio.create_task(writer())
            reason = await receive(stream, lambda b: got.append((loop.time(), b)))  # type: ignore[arg-type]
            await w
            return got, reason

        return run_virtual(main())

    listened, read = scenario(True), scenario(False)
    assert listened == read
    assert len(listened[0]) == 5 and listened[1]


def test_receive_raises_what_the_chunk_handler_raised_and_stops_listening() -> None:
    from aet_rt.transport import receive

    async def main() -> bytes:
        link = await MemoryLink("boom", 1_000_000).open()
        link.host.write(b"x")

        def handler(b: bytes) -> None:
            raise ValueError("bad chunk")

        with pytest.raises(ValueError, match="bad chunk"):
            await receive(link.device, handler)
        link.host.write(b"y")
        data = await link.device.read()  # no longer listening: read() works again
        await link.close()
        return data

    assert run_virtual(main()) == b"y"

"""MemoryLink: wire-time delivery, impairments, echo, bus topology, unplug and the leak registry.

Timing is asserted on a virtual-time loop only (exact, no wall clock)."""

from __future__ import annotations

import asyncio

import pytest

from aet_rt.transport import (
    LinkClosed,
    MemoryLink,
    drop_all,
    flip_bit,
    open_links,
    split_at,
    split_every,
)
from aet_rt.transport.errors import ConcurrentRead
from tests.golden.seeded import assert_stored
from tests.transport.vloop import run_virtual

BYTE_1M = 10e-6  # 10 bit times per byte at 1 Mbps


async def _collect(endpoint, n_bytes: int) -> list[tuple[float, bytes]]:
    """Read until n_bytes arrived; each chunk with its (virtual) arrival time."""
    loop = asyncio.get_running_loop()
    got: list[tuple[float, bytes]] = []
    total = 0
    while total < n_bytes:
        chunk = await endpoint.read()
        got.append((loop.time(), chunk))
        total += len(chunk)
    return got


def test_back_to_back_writes_queue_on_the_wire_and_arrive_in_order() -> None:
    async def main() -> tuple[float, list[tuple[float, bytes]]]:
        link = await MemoryLink("wire", 1_000_000).open()
        t0 = asyncio.get_running_loop().time()
        link.host.write(b"A" * 10)
        link.host.write(b"B" * 5)
        link.host.write(b"C")
        got = await _collect(link.device, 16)
        await link.close()
        return t0, got

    t0, got = run_virtual(main())
    assert [c for _, c in got] == [b"A" * 10, b"B" * 5, b"C"]
    assert [t - t0 for t, _ in got] == pytest.approx([10 * BYTE_1M, 15 * BYTE_1M, 16 * BYTE_1M], abs=1e-12)


def test_a_write_after_the_wire_went_idle_starts_when_written() -> None:
    async def main() -> tuple[float, float]:
        link = await MemoryLink("idle", 115_200).open()
        loop = asyncio.get_running_loop()
        link.host.write(b"x")
        await link.device.read()
        await asyncio.sleep(0.5)
        start = loop.time()
        link.host.write(b"yz")
        await _collect(link.device, 2)
        end = loop.time()
        await link.close()
        return start, end

    start, end = run_virtual(main())
    assert end - start == pytest.approx(2 * 10 / 115_200, abs=1e-12)


def test_chunking_delivers_each_piece_when_its_last_byte_lands_plus_latency() -> None:
    async def main() -> tuple[float, list[tuple[float, bytes]]]:
        link = await MemoryLink("chunks", 1_000_000).open()
        link.to_device.set_manipulator(split_at(3, 7))
        link.to_device.latency_s = 0.001
        t0 = asyncio.get_running_loop().time()
        link.host.write(bytes(range(10)))
        got = await _collect(link.device, 10)
        await link.close()
        return t0, got

    t0, got = run_virtual(main())
    assert [c for _, c in got] == [bytes(range(3)), bytes(range(3, 7)), bytes(range(7, 10))]
    expected = [0.001 + 3 * BYTE_1M, 0.001 + 7 * BYTE_1M, 0.001 + 10 * BYTE_1M]
    assert [t - t0 for t, _ in got] == pytest.approx(expected, abs=1e-12)


def test_full_duplex_directions_do_not_wait_for_each_other() -> None:
    async def main() -> tuple[float, float, float]:
        link = await MemoryLink("duplex", 1_000_000).open()
        t0 = asyncio.get_running_loop().time()
        link.host.write(b"h" * 100)
        link.device.write(b"d" * 10)
        (t_host, _), = await _collect(link.host, 10)
        (t_dev, _), = await _collect(link.device, 100)
        await link.close()
        return t0, t_host, t_dev

    t0, t_host, t_dev = run_virtual(main())
    assert t_host - t0 == pytest.approx(10 * BYTE_1M, abs=1e-12)
    assert t_dev - t0 == pytest.approx(100 * BYTE_1M, abs=1e-12)


def test_half_duplex_shares_one_wire_and_echo_lets_the_host_hear_itself() -> None:
    request = bytes.fromhex("FFFF0104023802BE")  # READ id1 @56 L2: also parses as a status packet

    async def main() -> tuple[float, list[tuple[float, bytes]], list[tuple[float, bytes]]]:
        link = await MemoryLink("sts", 1_000_000, half_duplex=True, echo=True).open()
        t0 = asyncio.get_running_loop().time()
        link.host.write(request)
        link.device.write(b"R" * 8)  # a reply queued behind the request on the single wire
        heard = await _collect(link.host, 16)
        served = await _collect(link.device, 8)
        await link.close()
        return t0, heard, served

    t0, heard, served = run_virtual(main())
    assert [c for _, c in heard] == [request, b"R" * 8]
    assert [t - t0 for t, _ in heard] == pytest.approx([8 * BYTE_1M, 16 * BYTE_1M], abs=1e-12)
    assert [c for _, c in served] == [request]  # the device does not hear its own reply


def test_split_every_delivers_byte_by_byte_in_order() -> None:
    async def main() -> list[bytes]:
        link = await MemoryLink("bytes", 1_000_000).open()
        link.to_host.set_manipulator(split_every(1))
        link.device.write(b"hello")
        got = []
        for _ in range(5):
            got.append(await link.host.read())
        await link.close()
        return got

    assert run_virtual(main()) == [b"h", b"e", b"l", b"l", b"o"]


def test_without_wire_time_chunks_arriving_together_read_as_one() -> None:
    async def main() -> bytes:
        link = await MemoryLink("together").open()
        link.to_host.set_manipulator(split_every(1))
        link.device.write(b"hello")
        got = await link.host.read()
        await link.close()
        return got

    assert run_virtual(main()) == b"hello"


def test_manipulators_drop_and_corrupt_bytes() -> None:
    async def main() -> tuple[bytes, int]:
        link = await MemoryLink("mangle").open()
        link.to_device.set_manipulator(drop_all)
        link.host.write(b"lost")
        link.to_device.set_manipulator(flip_bit(1, 7))
        link.host.write(b"\x00\x00\x00")
        got = await link.device.read()
        await link.close()
        return got, link.device.counters.bytes_rx

    got, received = run_virtual(main())
    assert got == b"\x00\x80\x00"
    assert received == 3


def test_bit_error_rate_flips_about_the_expected_number_of_bits_reproducibly() -> None:
    n = 20_000

    async def main(seed: int) -> tuple[bytes, int]:
        link = await MemoryLink("ber", seed=seed).open()
        link.to_device.bit_error_rate = 1e-3
        link.host.write(bytes(n))
        got = b"".join(c for _, c in await _collect(link.device, n))
        await link.close()
        return got, link.to_device.corrupted_bits

    got, flips = run_virtual(main(7))
    assert sum(bin(b).count("1") for b in got) == flips
    assert 100 < flips < 230  # 160 expected; ±5 sigma
    assert run_virtual(main(7)) == (got, flips)
    assert_stored("transport.memory.bit_errors.seed7", (got, flips))
    assert run_virtual(main(8))[0] != got


def test_drop_probability_drops_whole_chunks_and_keeps_order() -> None:
    async def main() -> tuple[list[int], int]:
        link = await MemoryLink("drop", seed=3).open()
        link.to_device.drop_probability = 0.5
        for i in range(200):
            link.host.write(bytes([i]))
        link.host.write(b"\xff")
        link.to_device.drop_probability = 0.0
        link.host.write(b"\xff")
        got = bytearray()
        while not got.endswith(b"\xff"):
            got += await link.device.read()
        await link.close()
        return list(got.rstrip(b"\xff")), link.to_device.dropped_chunks

    kept, dropped = run_virtual(main())
    assert kept == sorted(kept)
    assert len(kept) + dropped in (200, 201)
    assert 60 < dropped < 140


def test_unplug_makes_bytes_vanish_even_those_on_the_wire() -> None:
    async def main() -> tuple[bytes, int, int]:
        link = await MemoryLink("plug", 9600).open()
        link.host.write(b"in flight")
        link.unplug()
        link.host.write(b"never sent")
        await asyncio.sleep(0.1)  # virtual: long after "in flight" would have landed
        link.replug()
        link.host.write(b"ok")
        got = await link.device.read()
        await link.close()
        return got, link.to_device.lost_bytes, link.host.counters.tx_dropped_bytes

    got, lost, dropped = run_virtual(main())
    assert got == b"ok"
    assert lost == len(b"in flight")
    assert dropped == len(b"never sent")


def test_bus_devices_hear_the_host_and_the_host_hears_each_device() -> None:
    async def main() -> tuple[bytes, bytes, bytes]:
        link = MemoryLink("bus", 1_000_000, half_duplex=True)
        second = link.attach("servo2")
        await link.open()
        link.host.write(b"ping")
        a = await link.device.read()
        b = await second.read()
        second.write(b"pong")
        c = await link.host.read()
        await link.close()
        assert link.device.counters.bytes_rx == 4  # did not hear servo2's reply
        return a, b, c

    assert run_virtual(main()) == (b"ping", b"ping", b"pong")


def test_bytes_to_an_endpoint_that_is_not_open_vanish() -> None:
    async def main() -> int:
        link = MemoryLink("half-open")
        await link.host.open()
        link.host.write(b"nobody")
        await link.host.close()
        return link.to_device.lost_bytes

    assert run_virtual(main()) == 6


def test_closed_endpoint_raises_link_closed_on_read_write_and_drain() -> None:
    async def main() -> None:
        link = await MemoryLink("closed").open()
        await link.host.close()
        await link.host.close()  # idempotent
        with pytest.raises(LinkClosed):
            link.host.write(b"x")
        with pytest.raises(LinkClosed):
            await link.host.read()
        with pytest.raises(LinkClosed):
            await link.host.drain()
        with pytest.raises(LinkClosed):
            await link.host.open()
        await link.close()

    run_virtual(main())


def test_a_pending_read_wakes_with_link_closed_after_buffered_bytes() -> None:
    async def main() -> tuple[bytes, str]:
        link = await MemoryLink("wake").open()
        link.host.write(b"last")
        await asyncio.sleep(0)
        await asyncio.sleep(0)
        first = await link.device.read()
        reader = asyncio.get_running_loop().create_task(link.device.read())
        await asyncio.sleep(0)
        await link.device.close()
        with pytest.raises(LinkClosed) as info:
            await reader
        await link.close()
        return first, info.value.reason

    first, reason = run_virtual(main())
    assert first == b"last"
    assert reason == "closed locally"


def test_cancelled_read_loses_nothing_and_reads_are_exclusive() -> None:
    async def main() -> bytes:
        link = await MemoryLink("cancel", 1_000_000).open()
        with pytest.raises(TimeoutError):
            await asyncio.wait_for(link.device.read(), 0.001)
        reader = asyncio.get_running_loop().create_task(link.device.read(3))
        await asyncio.sleep(0)
        with pytest.raises(ConcurrentRead):
            await link.device.read()
        link.host.write(b"abcdef")
        got = await reader + await link.device.read()
        await link.close()
        return got

    assert run_virtual(main()) == b"abcdef"


def test_write_refuses_anything_but_bytes() -> None:
    async def main() -> None:
        link = await MemoryLink("types").open()
        with pytest.raises(TypeError, match="bytes"):
            link.host.write(5)  # type: ignore[arg-type]  # bytes(5) would silently send five NULs
        with pytest.raises(TypeError):
            link.host.write("FF FF")  # type: ignore[arg-type]
        link.host.write(bytearray(b"ok"))
        assert await link.device.read() == b"ok"
        await link.close()

    run_virtual(main())


def test_receive_overrun_drops_and_counts() -> None:
    async def main() -> tuple[int, int]:
        link = MemoryLink("overrun", rx_limit=8)
        await link.open()
        link.host.write(b"12345678")
        link.host.write(b"9")
        await asyncio.sleep(0.001)
        got = await link.device.read()
        await link.close()
        return len(got), link.device.counters.rx_overrun_bytes

    assert run_virtual(main()) == (8, 1)


def test_registry_lists_open_endpoints_until_closed() -> None:
    async def main() -> tuple[list[str], list[str]]:
        link = await MemoryLink("reg").open()
        during = [r.name for r in open_links()]
        await link.close()
        return during, [r.name for r in open_links()]

    during, after = run_virtual(main())
    assert during == ["memory:reg/host", "memory:reg/device"]
    assert after == []


def test_an_open_link_name_cannot_be_taken_twice() -> None:
    async def main() -> None:
        first = await MemoryLink("taken").open()
        with pytest.raises(ValueError, match="taken"):
            MemoryLink("taken")
        assert MemoryLink.lookup("taken") is first
        await first.close()
        second = MemoryLink("taken")
        assert MemoryLink.lookup("taken") is second

    run_virtual(main())


def test_link_info_reports_wire_facts() -> None:
    link = MemoryLink("facts", 1_000_000, half_duplex=True)
    info = link.host.info
    assert (info.baud, info.half_duplex, info.bytes_per_second) == (1_000_000, True, 100_000.0)
    assert info.wire_time(26) == pytest.approx(260e-6)
    assert MemoryLink("nobaud").host.info.wire_time(1000) == 0.0
    assert MemoryLink("8n2", 1_000_000, bits_per_byte=11).device.info.wire_time(10) == pytest.approx(110e-6)

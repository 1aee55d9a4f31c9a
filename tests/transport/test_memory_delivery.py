"""MemoryLink delivery: one heap per loop, one timer per instant; write_at; deliver_to. Virtual time only."""

from __future__ import annotations

import asyncio
from typing import Any

import pytest

from aet_rt.runtime import run_virtual
from aet_rt.transport import LinkClosed, MemoryLink
from aet_rt.transport.memory import MemoryEndpoint

BYTE_230K = 10 / 230400


def _timers(loop: asyncio.AbstractEventLoop) -> int:
    # VirtualTimeLoop's heap holds (deadline, sequence, TimerHandle) tuples; asyncio's own holds TimerHandles
    scheduled = loop._scheduled  # type: ignore[attr-defined]
    return sum(1 for due in scheduled if not (due[2] if isinstance(due, tuple) else due).cancelled())


async def _arrivals(endpoint: MemoryEndpoint, n_bytes: int) -> list[tuple[float, bytes]]:
    loop = asyncio.get_running_loop()
    got: list[tuple[float, bytes]] = []
    while sum(len(c) for _, c in got) < n_bytes:
        chunk = await endpoint.read()
        got.append((loop.time(), chunk))
    return got


def test_links_streaming_in_step_share_one_timer_and_keep_wire_time_and_order() -> None:
    """Three IMU links writing the same frames at the same instants: one loop timer per arrival instant, each
    host gets its bytes in write order, each write when its last byte has crossed the wire."""

    async def main() -> tuple[list[list[tuple[float, bytes]]], list[int], float]:
        loop = asyncio.get_running_loop()
        links = [await MemoryLink(f"imu{k}", 230400).open() for k in range(3)]
        t0 = loop.time()
        for k, link in enumerate(links):
            link.device.write(bytes([0x55, 0x51, k]) + bytes(8))
            link.device.write(bytes([0x55, 0x52, k]) + bytes(8))
        timers = [_timers(loop)]
        got = await asyncio.gather(*(_arrivals(link.host, 22) for link in links))
        timers.append(_timers(loop))
        for link in links:
            await link.close()
        return got, timers, t0

    got, timers, t0 = run_virtual(main())
    assert timers == [2, 0]  # two distinct instants for six chunks, then none left behind
    for k, arrivals in enumerate(got):
        assert b"".join(c for _, c in arrivals) == bytes([0x55, 0x51, k]) + bytes(8) + bytes([0x55, 0x52, k]) + bytes(8)
        assert [t for t, _ in arrivals] == pytest.approx([t0 + 11 * BYTE_230K, t0 + 22 * BYTE_230K], abs=1e-12)


def test_echo_and_device_copy_land_at_the_same_instant_in_write_order() -> None:
    async def main() -> tuple[list[tuple[float, bytes]], list[tuple[float, bytes]], int]:
        link = await MemoryLink("bus", 1_000_000, half_duplex=True, echo=True).open()
        link.host.write(b"\xff\xff\x01\x02\x01\xfb")
        link.host.write(b"\xff\xff\x02\x02\x01\xfa")
        timers = _timers(asyncio.get_running_loop())
        echo, device = await asyncio.gather(_arrivals(link.host, 12), _arrivals(link.device, 12))
        await link.close()
        return echo, device, timers

    echo, device, timers = run_virtual(main())
    assert timers == 2  # host echo + device copy of each write share its instant
    assert b"".join(c for _, c in echo) == b"".join(c for _, c in device) == (
        b"\xff\xff\x01\x02\x01\xfb\xff\xff\x02\x02\x01\xfa"
    )
    assert [t for t, _ in device] == pytest.approx([60e-6, 120e-6], abs=1e-12)


def test_write_at_starts_on_the_wire_later_without_a_timer_of_its_own_and_reserves_it() -> None:
    async def main() -> tuple[list[tuple[float, bytes]], int]:
        loop = asyncio.get_running_loop()
        link = await MemoryLink("servo", 1_000_000, half_duplex=True).open()
        t0 = loop.time()
        link.device.write_at(t0 + 500e-6, b"reply-1")  # 7 bytes: on the wire 500..570 µs
        link.device.write_at(t0 + 520e-6, b"reply-2")  # wire busy: starts at 570 µs
        link.device.write(b"now")  # also waits for the reserved wire: 640..670 µs
        link.device.write_at(t0 - 1.0, b"")  # empty: nothing
        timers = _timers(loop)
        got = await _arrivals(link.host, 17)
        await link.close()
        return [(t - t0, c) for t, c in got], timers

    got, timers = run_virtual(main())
    assert timers == 3
    assert [c for _, c in got] == [b"reply-1", b"reply-2", b"now"]
    assert [t for t, _ in got] == pytest.approx([570e-6, 640e-6, 670e-6], abs=1e-12)


def test_write_at_in_the_past_means_now_and_a_closed_endpoint_refuses() -> None:
    async def main() -> float:
        loop = asyncio.get_running_loop()
        link = await MemoryLink("late", 1_000_000).open()
        await asyncio.sleep(0.01)
        t0 = loop.time()
        link.device.write_at(t0 - 0.005, b"x")
        (t, _), = await _arrivals(link.host, 1)
        await link.device.close()
        with pytest.raises(LinkClosed):
            link.device.write_at(t0, b"y")
        with pytest.raises(TypeError):
            link.host.write_at(t0, "text")  # type: ignore[arg-type]
        await link.close()
        return t - t0

    assert run_virtual(main()) == pytest.approx(10e-6, abs=1e-12)


def test_deliver_to_hands_chunks_over_at_their_arrival_instant_buffered_first() -> None:
    async def main() -> list[tuple[float, bytes]]:
        loop = asyncio.get_running_loop()
        link = await MemoryLink("cb", 1_000_000).open()
        link.host.write(b"early")
        await asyncio.sleep(0.001)  # arrived and buffered before anyone listens
        heard: list[tuple[float, bytes]] = []
        t0 = loop.time()
        task = asyncio.create_task(link.device.deliver_to(lambda chunk: heard.append((loop.time() - t0, chunk))))
        await asyncio.sleep(0)
        link.host.write(b"abc")
        link.host.write(b"de")
        await asyncio.sleep(0.001)
        await link.device.close()  # ends the delivery
        await task
        await link.close()
        return heard

    heard = run_virtual(main())
    assert heard == [(0.0, b"early"), pytest.approx((30e-6, b"abc")), pytest.approx((50e-6, b"de"))]


def test_deliver_to_raises_the_receivers_error_and_refuses_a_second_receiver() -> None:
    async def main() -> None:
        link = await MemoryLink("boom", 1_000_000).open()

        def receiver(chunk: bytes) -> None:
            raise ValueError(f"cannot parse {chunk!r}")

        task = asyncio.create_task(link.device.deliver_to(receiver))
        await asyncio.sleep(0)
        with pytest.raises(RuntimeError):
            await link.device.deliver_to(lambda chunk: None)
        link.host.write(b"zz")
        with pytest.raises(ValueError, match="cannot parse"):
            await task
        link.host.write(b"after")  # the endpoint reads normally again
        assert await link.device.read() == b"after"
        await link.close()

    run_virtual(main())


def test_a_reply_written_from_a_delivery_is_delivered_later_never_reentrantly() -> None:
    """On a baud-less link an instant reply still waits for its own callback (as a woken reader task would)."""

    async def main() -> list[str]:
        link = await MemoryLink("ping").open()
        trace: list[str] = []

        def device_hears(chunk: bytes) -> None:
            trace.append(f"device {chunk.decode()}")
            link.device.write(b"pong")
            trace.append("device wrote")

        task = asyncio.create_task(link.device.deliver_to(device_hears))
        await asyncio.sleep(0)
        link.host.write(b"ping")
        trace.append(f"host {(await link.host.read()).decode()}")
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        await link.close()
        return trace

    assert run_virtual(main()) == ["device ping", "device wrote", "host pong"]


def test_bytes_queued_for_an_endpoint_that_closes_count_as_lost_at_once() -> None:
    async def main() -> tuple[int, int]:
        link = await MemoryLink("closing", 9600).open()
        link.host.write(b"12345")
        await link.device.close()
        lost_at_close = link.to_device.lost_bytes
        await asyncio.sleep(0.1)  # the chunk comes due: not counted twice, not delivered
        await link.close()
        return lost_at_close, link.to_device.lost_bytes

    assert run_virtual(main()) == (5, 5)


# --- bursts -------------------------------------------------------------------------------------------------------

_FRAMES = [bytes([0xFF, 0xFF, k, 4, 0, 1, 2, 3]) for k in range(1, 7)]


def _burst_run(mode: str) -> tuple[list[Any], list[float | None], MemoryLink]:
    """Six frames from the device, 150 µs apart on a 1 Mbaud half-duplex bus; the host records what it gets."""

    async def main() -> tuple[list[Any], list[float | None], MemoryLink]:
        loop = asyncio.get_running_loop()
        link = await MemoryLink(f"burst_{mode}", 1_000_000, half_duplex=True).open()
        got: list[Any] = []
        seen: list[float | None] = []
        link.host.listen(lambda chunk: got.append(("chunk", loop.time(), chunk)), lambda reason: None)
        if mode != "plain":
            link.host.listen_bursts(lambda arrivals: got.append(("burst", loop.time(), list(arrivals))))
        if mode == "ber":
            link.to_host.bit_error_rate = 1e-12  # an impaired wire: no bursts
        t0 = loop.time() + 0.001
        timed = [(t0 + 150e-6 * k, f) for k, f in enumerate(_FRAMES)]
        if mode == "write_at":
            for when, frame in timed:
                link.device.write_at(when, frame)
        else:
            link.device.write_burst(timed)
        seen.append(link.host.next_arrival())
        if mode == "unplug":
            await asyncio.sleep(0.0011)
            link.unplug()
        await asyncio.sleep(0.01)
        seen.append(link.host.next_arrival())
        await link.close()
        return got, seen, link

    return run_virtual(main())


def test_a_burst_reaches_a_burst_listener_in_one_callback_with_each_frames_arrival() -> None:
    one_by_one, _, _ = _burst_run("write_at")
    assert [kind for kind, _, _ in one_by_one] == ["chunk"] * 6
    expected = [(t, chunk) for _, t, chunk in one_by_one]
    got, seen, _ = _burst_run("burst")
    assert len(got) == 1
    kind, delivered_at, arrivals = got[0]
    assert kind == "burst" and arrivals == expected  # same bytes, same arrival instants as six writes
    assert delivered_at == expected[-1][0]  # delivered when the last frame has arrived
    assert seen == [expected[0][0], None]  # what is on its way, then nothing


@pytest.mark.parametrize("mode", ["plain", "ber"])
def test_without_a_burst_listener_or_on_an_impaired_wire_each_frame_comes_on_its_own(mode: str) -> None:
    expected, _, _ = _burst_run("write_at")
    got, _, _ = _burst_run(mode)
    assert got == expected


def test_a_burst_lost_on_the_wire_is_reported_empty_and_counted() -> None:
    got, seen, link = _burst_run("unplug")
    assert [(kind, arrivals) for kind, _, arrivals in got] == [("burst", [])]
    assert seen[1] is None
    assert link.to_host.lost_bytes == sum(len(f) for f in _FRAMES)


def test_write_burst_refuses_what_write_at_refuses_and_sends_nothing() -> None:
    async def main() -> None:
        link = await MemoryLink("burst_bad", 1_000_000).open()
        got: list[bytes] = []
        link.host.listen(got.append, lambda reason: None)
        with pytest.raises(TypeError, match="write_burst"):
            link.device.write_burst([(0.0, b"\x01"), (0.0, "text")])  # type: ignore[list-item]
        await asyncio.sleep(0.01)
        assert got == [] and link.device.counters.bytes_tx == 0
        link.device.write_burst([(0.0, bytearray(b"ok"))])  # any bytes-like is taken, as by write_at
        await asyncio.sleep(0.01)
        assert got == [b"ok"]
        await link.device.close()
        with pytest.raises(LinkClosed):
            link.device.write_burst([(0.0, b"late")])
        await link.close()

    run_virtual(main())

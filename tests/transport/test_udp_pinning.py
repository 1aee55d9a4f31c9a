"""A bound UDP link listens to one peer: a second local sender cannot cut in, a restarted peer on a new port is
taken back after ``repin_s`` of silence, and every dropped datagram is counted. Real sockets on 127.0.0.1; the
link's clock is injected, so the re-pin bound is exact and no test waits on the wall clock."""

from __future__ import annotations

import asyncio
from collections.abc import Callable

import pytest

from aet_rt.transport import SpecError, UdpLink, make_link
from aet_rt.transport.pinning import PeerRule, parse_peer

GUARD = 5.0


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


async def _sender(server: UdpLink) -> UdpLink:
    link = UdpLink(remote=server.local_address)
    await link.open()
    return link


async def _exchange(server: UdpLink, *sends: tuple[UdpLink, bytes]) -> list[bytes]:
    """Send each datagram, then a marker from the first sender; what the server read up to the marker."""
    for link, data in sends:
        link.write(data)
    sends[0][0].write(b"end")
    got: list[bytes] = []
    while (chunk := await asyncio.wait_for(server.read(), GUARD)) != b"end":
        got.append(chunk)
    return got


async def _until(done: Callable[[], bool]) -> None:
    """Let the loop take in what the kernel holds until ``done`` (a hang guard, not a timing check)."""
    async with asyncio.timeout(GUARD):
        while not done():
            await asyncio.sleep(0.001)


@pytest.mark.asyncio
async def test_a_second_local_sender_cannot_hijack_and_a_restarted_peer_is_taken_back_after_the_bound() -> None:
    clock = Clock()
    server = UdpLink(local=("127.0.0.1", 0), pin=PeerRule(host="127.0.0.1", repin_s=1.0), now=clock)
    await server.open()
    peer, intruder = await _sender(server), await _sender(server)
    try:
        assert await _exchange(server, (peer, b"a")) == [b"a"]
        clock.t += 0.5
        assert await _exchange(server, (peer, b"b"), (intruder, b"x")) == [b"b"]
        assert server.counters.rx_foreign == 1 and server.peer == peer.local_address
        await peer.close()  # the peer process restarts: a new socket, a new ephemeral port
        restarted = await _sender(server)
        clock.t += 0.999  # silent for less than the bound: still pinned to the old port
        restarted.write(b"too early")
        intruder.write(b"too early")
        await _until(lambda: server.counters.rx_foreign == 3)
        clock.t += 0.002  # past the bound: the first sender now pins
        assert await _exchange(server, (restarted, b"c"), (intruder, b"y")) == [b"c"]
        assert server.peer == restarted.local_address
        assert server.counters.rx_foreign == 4 and server.counters.repins == 1
        await restarted.close()
        await intruder.close()
    finally:
        await peer.close()
        await server.close()


@pytest.mark.asyncio
async def test_an_exact_peer_is_the_only_one_ever_and_is_written_to_before_it_speaks() -> None:
    clock = Clock()
    peer = UdpLink(local=("127.0.0.1", 0))
    await peer.open()
    host, port = peer.local_address
    server = UdpLink(local=("127.0.0.1", 0), pin=parse_peer("t", f"{host}:{port}", None), now=clock)
    await server.open()
    other = await _sender(server)
    try:
        server.write(b"hello")  # the peer is known before it sends
        assert await asyncio.wait_for(peer.read(), GUARD) == b"hello"
        clock.t += 3600
        other.write(b"x")  # however long the peer was silent
        peer.write(b"p")
        assert await asyncio.wait_for(server.read(), GUARD) == b"p"
        assert server.counters.rx_foreign == 1 and server.counters.repins == 0
    finally:
        await other.close()
        await server.close()
        await peer.close()


@pytest.mark.asyncio
async def test_an_admission_check_keeps_an_idle_link_from_whoever_fails_it() -> None:
    server = UdpLink(local=("127.0.0.1", 0), pin=PeerRule(host="127.0.0.1"), now=Clock())
    await server.open()
    server.admit_with(lambda data: data.startswith(b"signed"))
    intruder, peer = await _sender(server), await _sender(server)
    try:
        intruder.write(b"forged")
        peer.write(b"signed 1")
        assert await asyncio.wait_for(server.read(), GUARD) == b"signed 1"
        assert server.counters.rx_unadmitted == 1 and server.peer == peer.local_address
    finally:
        await intruder.close()
        await peer.close()
        await server.close()


def test_peer_options_parse_and_bad_ones_are_refused_by_name() -> None:
    assert parse_peer("t", "127.0.0.1", None) == PeerRule("127.0.0.1", None, 1.0)
    assert parse_peer("t", "127.0.0.1:14555", "2.5") == PeerRule("127.0.0.1", 14555, 2.5)
    assert parse_peer("t", "[::1]:9", None) == PeerRule("::1", 9, 1.0)
    assert parse_peer("t", "::1", None) == PeerRule("::1", None, 1.0)
    link = make_link("udp:127.0.0.1:0?peer=127.0.0.1&repin_s=0.5")
    assert isinstance(link, UdpLink)
    for spec, part in [
        ("udp:127.0.0.1:0?peer=localhost", "localhost"),  # a name could resolve to anyone
        ("udp:127.0.0.1:0?peer=127.0.0.1:0", "0"),
        ("udp:127.0.0.1:0?repin_s=0", "0"),
        ("udp:127.0.0.1:0?repin_s=soon", "soon"),
        ("udp:127.0.0.1:0?peer=", "peer="),
        ("udpout:127.0.0.1:1?peer=127.0.0.1", "peer"),
    ]:
        with pytest.raises(SpecError) as info:
            make_link(spec)
        assert part in str(info.value), (spec, info.value)
    with pytest.raises(ValueError, match="follow_peer"):
        make_link("udp:127.0.0.1:0?follow_peer=1&peer=127.0.0.1")
